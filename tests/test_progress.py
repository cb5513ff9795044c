"""The progress bar: counts, the estimate of the time left, and how often it writes."""

import io

from theograph.progress import Bar, Progress, counting


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_bar_counts_and_estimates_time_left():
    clock = FakeClock()
    lines = []
    bar = Bar(10, "trials", lambda line, final: lines.append((line, final)), in_place=False, clock=clock)
    clock.t = 4.0
    bar.advance(2)
    assert "2/10" in lines[-1][0]
    # 2 steps in 4 s: 8 more take 16 s
    assert "0:04 elapsed, 0:16 left" in lines[-1][0]
    clock.t = 20.0
    bar.advance(8)
    bar.close()
    assert lines[-1][1] is True and "10/10  0:20 elapsed" in lines[-1][0]


def test_log_mode_writes_a_line_per_tenth_not_per_step():
    clock = FakeClock()
    lines = []
    bar = Bar(1000, "epochs", lambda line, final: lines.append(line), in_place=False, clock=clock)
    for _ in range(1000):
        bar.advance()
    bar.close()
    assert 9 <= len(lines) <= 12
    assert lines[-1].startswith("epochs [" + "#" * 24 + "] 1000/1000")


def test_log_mode_writes_at_least_every_few_seconds():
    clock = FakeClock()
    lines = []
    bar = Bar(1000, "frames", lambda line, final: lines.append(line), in_place=False, clock=clock)
    bar.advance()  # first tenth boundary (0) is written once
    n = len(lines)
    clock.t = 6.0
    bar.advance()
    assert len(lines) == n + 1


def test_progress_bar_on_a_file_and_quiet():
    out = io.StringIO()
    p = Progress(stream=out)
    with p.bar(3, "levels") as bar:
        for _ in range(3):
            bar.advance(detail="0.3 px")
    text = out.getvalue()
    assert "levels [" in text and "3/3" in text and "0.3 px" in text and "\r" not in text
    quiet = io.StringIO()
    with Progress(quiet=True, stream=quiet).bar(3, "levels") as bar:
        bar.advance()
    assert quiet.getvalue() == ""


def test_counting_works_with_any_callable_and_none():
    got = []
    with counting(got.append, 2, "steps") as bar:
        bar.advance()
        bar.advance()
    assert got and "2/2" in got[-1]
    with counting(None, 2, "steps") as bar:
        bar.advance()
