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
    clock.t = 6.0
    bar.advance(3)
    assert "3/10" in lines[-1][0]
    # 3 steps in 6 s: 7 more take 14 s
    assert "0:06 elapsed, 0:14 left" in lines[-1][0]
    clock.t = 20.0
    bar.advance(8)
    bar.close()
    assert lines[-1][1] is True and "10/10  0:20 elapsed" in lines[-1][0]


def test_log_mode_writes_only_the_final_line_of_short_work():
    clock = FakeClock()
    lines = []
    bar = Bar(1000, "epochs", lambda line, final: lines.append((line, final)), in_place=False, clock=clock)
    for _ in range(1000):
        clock.t += 0.004  # 4 s in all: less than LINE_INTERVAL_S
        bar.advance()
    bar.close()
    assert len(lines) == 1 and lines[0][1] is True
    assert lines[0][0].startswith("epochs [" + "#" * 24 + "] 1000/1000")


def test_log_mode_writes_a_few_lines_of_long_work_and_never_goes_quiet_long():
    """Ten minutes of work: a line at each quarter and after each minute without one, and the final line."""
    clock = FakeClock()
    times = []
    bar = Bar(1000, "frames", lambda line, final: times.append(clock.t), in_place=False, clock=clock)
    for _ in range(1000):
        clock.t += 0.6
        bar.advance()
    bar.close()
    gaps = [b - a for a, b in zip([0.0] + times, times)]
    assert 4 <= len(times) <= 1 + 4 + 600 / 60 and max(gaps) <= 60.0 + 0.6


def test_log_mode_writes_a_line_after_a_quiet_minute():
    clock = FakeClock()
    lines = []
    bar = Bar(1000, "frames", lambda line, final: lines.append(line), in_place=False, clock=clock)
    bar.advance()
    clock.t = 30.0
    bar.advance()  # no new quarter: nothing yet
    assert lines == []
    clock.t = 61.0
    bar.advance()
    assert len(lines) == 1 and "3/1000" in lines[0]


def test_view_writes_the_bar_of_its_images_once_into_a_log(tmp_path, capsys, monkeypatch):
    """``theograph view`` with stderr a file or a pipe (here captured): the bar of the recording's 400 images
    is one line, its final state, not a frame per tenth.  (The line of slow work is switched off, so that the
    count does not depend on the machine's speed.)"""
    import theograph.progress
    from theograph.cli import main

    monkeypatch.setattr(theograph.progress, "LINE_INTERVAL_S", 1e9)
    assert main(["demo", "--out", str(tmp_path / "demo"), "-q", "--no-extras"]) == 0
    capsys.readouterr()
    assert main(["view", str(tmp_path / "demo" / "calibration.json"), "--rrd", str(tmp_path / "v.rrd")]) == 0
    err = capsys.readouterr().err
    bar = [line for line in err.splitlines() if "images (frusta, points, residuals)" in line]
    assert len(bar) == 1 and "400/400" in bar[0] and "\r" not in err


def test_progress_bar_on_a_file_and_quiet():
    out = io.StringIO()
    p = Progress(stream=out)
    with p.bar(3, "levels") as bar:
        for _ in range(3):
            bar.advance(detail="0.3 px")
    text = out.getvalue()
    assert "levels [" in text and "3/3" in text and "0.3 px" in text and "\r" not in text
    assert text.count("\n") == 1  # a log gets the final state of short work only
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
