"""The Monte-Carlo runner: seeded trials give the same results in-process, on a local process pool, on a
concurrent.futures executor and on a Dask LocalCluster."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from theograph.errors import ConvergenceError, InputError
from theograph.experiments.runner import (
    Levels,
    Trial,
    attempt,
    example_trial,
    failure_counts,
    group_by_level,
    not_converged,
    parse_levels,
    plan_trials,
    run_trials,
    spread_levels,
    trial_seed,
)


def strip(results):
    return [{k: v for k, v in r.items() if k != "pid"} for r in results]


def test_seeds_are_reproducible_and_distinct():
    assert trial_seed(0, 0.5, 2) == trial_seed(0, 0.5, 2)
    seeds = {trial_seed(s, lv, t) for s in (0, 1) for lv in (0.0, 0.1, 0.3, 1.0, 20.0) for t in range(20)}
    assert len(seeds) == 200
    assert all(0 <= s < 2**63 for s in seeds)
    assert trial_seed(0, -0.0, 1) == trial_seed(0, 0.0, 1)
    with pytest.raises(InputError, match=">= 0"):
        trial_seed(-1, 0.0, 0)
    with pytest.raises(InputError, match="finite"):
        trial_seed(0, float("nan"), 0)


def test_a_level_draws_the_same_numbers_whatever_the_other_levels():
    """The seed comes from the level's value, not its position: 0.3 alone, among others, or reached as a
    converted value (0.1 + 0.2) gives the same trials."""
    alone = run_trials(example_trial, plan_trials([0.3], 3, seed=7, payload=8), workers=1)
    among = run_trials(example_trial, plan_trials([0.0, 0.1, 0.3, 1.0], 3, seed=7, payload=8), workers=1)
    assert strip(alone) == strip(among[6:9])
    assert [trial_seed(7, 0.1 + 0.2, t) for t in range(3)] == [r["seed"] for r in alone]
    assert strip(alone) != strip(run_trials(example_trial, plan_trials([0.3], 3, seed=8, payload=8), workers=1))


def test_plan_and_grouping():
    plan = plan_trials([0.0, 0.5, 1.0], 4, seed=7, payload=[8, 16, 32])
    assert len(plan) == 12 and plan[5] == Trial(1, 0.5, 1, trial_seed(7, 0.5, 1), 16)
    # A trial's seed does not depend on the other levels of the study, nor on the level's position.
    assert plan_trials([0.5], 4, seed=7)[0].seed == plan[4].seed
    assert plan_trials([9.0, 0.5], 4, seed=7)[4].seed == plan[4].seed
    assert plan_trials([0.6], 4, seed=7)[0].seed != plan[4].seed
    res = run_trials(example_trial, plan, workers=1)
    groups = group_by_level(plan, res)
    assert [len(g) for g in groups] == [4, 4, 4] and groups[2][3]["trial"] == 3
    with pytest.raises(InputError, match="payload"):
        plan_trials([1.0, 2.0], 2, payload=[1, 2, 3])
    with pytest.raises(InputError, match="at least one trial"):
        plan_trials([1.0], 0)
    with pytest.raises(InputError, match="results"):
        group_by_level(plan, res[:-1])


def test_results_do_not_depend_on_the_executor():
    plan = plan_trials([1.0, 2.0, 3.0], 6, seed=11, payload=64)
    serial = run_trials(example_trial, plan, workers=1)
    # Independent truth: the trial's draws from its own seed.
    t = plan[7]
    assert serial[7]["mean"] == pytest.approx(t.level * np.random.default_rng(t.seed).standard_normal(64).mean())
    seen = []
    pooled = run_trials(example_trial, plan, workers=2, progress=lambda d, n: seen.append((d, n)))
    assert strip(pooled) == strip(serial)
    assert len({r["pid"] for r in pooled}) >= 1 and all(r["pid"] != serial[0]["pid"] for r in pooled)
    assert seen[-1] == (18, 18)
    with ThreadPoolExecutor(3) as ex:
        assert strip(run_trials(example_trial, plan, client=ex)) == strip(serial)
    assert run_trials(example_trial, [], workers=2) == []
    with pytest.raises(InputError, match="client must be"):
        run_trials(example_trial, plan, client=object())
    with pytest.raises(InputError, match="start method"):
        run_trials(example_trial, plan, workers=2, start_method="teleport")


def test_dask_local_cluster_gives_the_same_results():
    distributed = pytest.importorskip("distributed")
    plan = plan_trials([0.5, 1.5], 5, seed=3, payload=32)
    serial = run_trials(example_trial, plan, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        got = run_trials(example_trial, plan, client=client)
        seen = []
        got2 = run_trials(example_trial, plan, client=client, progress=lambda d, n: seen.append(d))
    assert strip(got) == strip(serial) and strip(got2) == strip(serial)
    assert seen == list(range(1, 11))


def test_attempt_records_failures_and_lets_mistakes_through():
    assert attempt(divmod, 7, 2) == ((3, 1), "")

    def fails(exc):
        raise exc

    assert attempt(fails, ConvergenceError("no minimum\nsecond line")) == (None, "ConvergenceError: no minimum")
    assert attempt(fails, RuntimeError("Indeterminant linear system"))[1] == "RuntimeError: Indeterminant linear system"
    assert attempt(fails, np.linalg.LinAlgError("Singular matrix"))[1] == "LinAlgError: Singular matrix"
    for mistake in (TypeError("x"), NotImplementedError("y"), KeyError("z")):
        with pytest.raises(type(mistake)):
            attempt(fails, mistake)
    rows = [{"m_failure": ""}, {"m_failure": not_converged("100 iterations")}, {"m_failure": "RuntimeError: a"}, {}]
    assert failure_counts(rows, "m") == {"m_failed": 2, "m_errors": 1}


def test_levels_are_a_count_or_values_with_units():
    assert parse_levels("3") == Levels(count=3)
    assert parse_levels("3").resolve((0.0, 5.0, 10.0, 15.0, 20.0), "mm", "object-noise") == (0.0, 10.0, 20.0)
    assert spread_levels((0.0, 1.0, 2.0), 5) == (0.0, 1.0, 2.0)
    v = parse_levels("0.1,0.3, 1")
    assert v.resolve((0.0, 2.0), "px", "noise") == (0.1, 0.3, 1.0)
    assert parse_levels("0.3,").resolve((0.0, 2.0), "px", "noise") == (0.3,)
    assert parse_levels("5mm,1cm,0.002m").resolve((0.0,), "mm", "object-noise") == (5.0, 10.0, 2.0)
    assert parse_levels("20arcsec,1arcmin").resolve((0.0,), "arcsec", "encoder-noise") == (20.0, 60.0)
    with pytest.raises(InputError, match="in mm"):
        parse_levels("5arcsec").resolve((0.0,), "mm", "object-noise")
    with pytest.raises(InputError, match="in px"):
        parse_levels("5mm").resolve((0.0,), "px", "image-noise")
    for bad, match in (("1", ">= 2"), ("0", ">= 2"), ("a,b", "cannot read"), ("5furlong", "unknown unit"),
                       (",", "give a count")):
        with pytest.raises(InputError, match=match):
            parse_levels(bad)


def test_rows_with_failure_fields_are_written_with_every_column(tmp_path):
    import csv

    from theograph.experiments.runner import failure_note, write_rows_csv

    rows = [{"level": 0.1, "a_err": 1.5, "a_failure": ""},
            {"level": 0.1, "a_err": float("nan"), "a_ok": 0.0, "a_failure": "GeometryError: no star"},
            {"level": 0.3, "b": 2}]
    path = write_rows_csv(rows, tmp_path / "t.csv")
    with open(path, newline="") as fh:
        back = list(csv.DictReader(fh))
    assert list(back[0]) == ["level", "a_err", "a_failure", "a_ok", "b"]
    assert back[1]["a_ok"] == "0" and back[0]["a_ok"] == "" and back[2]["b"] == "2"
    assert failure_note(rows[:2], "a") == "1 of 2 trials failed: GeometryError: no star"
    assert failure_note(rows[:1], "a") == ""
    two = [{"a_failure": "x"}, {"a_failure": "y"}, {"a_failure": "x"}]
    assert failure_note(two, "a") == "3 of 3 trials failed: x; also 1 other reason"
