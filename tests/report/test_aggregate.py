"""rliable aggregates over tasks (mean, median, IQM, optimality gap, P(improvement))."""

import numpy as np
import pandas as pd
import pytest

from imitate.registry.tasks import TASKS
from imitate.report import aggregate

SIZES = {n: t.dataset_sizes for n, t in TASKS.items()}
# Table 3's (zero, span): our random policy's mean, the paper's expert minus its random
BOUNDS = {"cartpole": (20.0, 180.0), "acrobot": (-200.0, 124.75), "hopper": (19.24, 3552.14)}


def _runs(rows):
    return pd.DataFrame(rows, columns=["task", "algo", "trajectories", "seed", "causal_entropy",
                                       "mean_return"])  # fmt: skip


def test_scores_levels_and_matrix_by_hand():
    runs = _runs([("cartpole", "gail", 1, 0, 0.0, 200.0), ("cartpole", "gail", 1, 1, 0.0, 110.0),
                  ("acrobot", "gail", 1, 0, 0.0, -75.25), ("hopper", "bc", 25, 0, 0.0, 19.24),
                  ("cartpole", "gail", 7, 0, 0.0, 200.0)])  # fmt: skip
    sc = aggregate.scores(runs, BOUNDS, SIZES)
    assert sc.score.tolist() == [1.0, 0.5, 1.0, 0.0, 1.0]
    assert sc.level.tolist() == ["smallest", "smallest", "smallest", "largest", "3rd"]
    assert sc.block.tolist()[3] == "MuJoCo"
    x, tasks = aggregate.matrix(sc[(sc.algo == "gail") & (sc.level == "smallest")])
    assert tasks == ["acrobot", "cartpole"] and x.tolist() == [[1.0, 1.0]]  # 1 run: the fewest
    assert aggregate.level((80, 160, 240), 160) == "2nd"
    assert aggregate.level((80, 160, 240), 240) == "largest"


def test_intervals_from_rliable_and_single_runs_get_none():
    pytest.importorskip("rliable")
    rng = np.random.default_rng(0)
    rows = [
        (t, a, 1, s, 0.0, float(v))
        for t in ("cartpole", "acrobot")
        for s in range(7)
        for a, v in (("gail", sum(BOUNDS[t])), ("bc", BOUNDS[t][0] + rng.uniform(0, 1)))
    ]
    rows += [("hopper", "gail", 4, 0, 0.0, 3571.38), ("hopper", "bc", 4, 0, 0.0, 19.24)]
    sc = aggregate.scores(_runs(rows), BOUNDS, SIZES)
    table = aggregate.aggregate_table(sc).set_index(["block", "algo"])
    gail = table.loc[("classic control", "gail")]
    assert (gail.tasks, gail.runs_per_task) == (2, 7)
    assert gail["mean"] == gail["IQM"] == gail["median"] == 1.0  # every GAIL run at the expert
    assert gail["optimality gap"] == 0.0 and gail["mean CI"] == "[1.000, 1.000]"
    bc = table.loc[("classic control", "bc")]
    lo, hi = (float(v) for v in bc["IQM CI"].strip("[]").split(","))
    assert lo <= bc["IQM"] <= hi and lo < hi
    assert table.loc[("MuJoCo", "gail")]["mean CI"] == "one run per task: no interval"
    better = aggregate.improvement_table(sc).set_index(["block", "pair"])
    assert better.loc[("classic control", "GAIL > BC")]["P(improvement)"] == 1.0
    assert better.loc[("MuJoCo", "GAIL > BC")]["CI"] == "one run per task: no interval"


def test_intervals_are_the_same_whatever_numpys_global_rng_holds():
    # rliable's bootstraps draw from np.random, not random_state: the report's intervals
    # changed between two reports of the same runs until the global RNG was seeded per call.
    pytest.importorskip("rliable")
    rng = np.random.default_rng(1)
    rows = [
        (t, a, 1, s, 0.0, float(BOUNDS[t][0] + rng.uniform(0, 1) * BOUNDS[t][1]))
        for t in ("cartpole", "acrobot")
        for s in range(7)
        for a in ("gail", "bc")
    ]
    sc = aggregate.scores(_runs(rows), BOUNDS, SIZES)
    np.random.seed(123)
    first = (aggregate.aggregate_table(sc), aggregate.improvement_table(sc))
    after_first = np.random.get_state()[1].copy()
    np.random.seed(456)
    second = (aggregate.aggregate_table(sc), aggregate.improvement_table(sc))
    pd.testing.assert_frame_equal(first[0], second[0])
    pd.testing.assert_frame_equal(first[1], second[1])
    np.random.seed(123)
    assert (np.random.get_state()[1] == after_first).all()  # the caller's RNG state is kept
    other = aggregate.aggregate_table(sc, seed=1).set_index(["block", "algo"])
    assert (
        other.loc[("classic control", "bc")]["IQM CI"]
        != (first[0].set_index(["block", "algo"]).loc[("classic control", "bc")]["IQM CI"])
    )


def test_performance_profile_equals_rlibles_point_estimates_exactly():
    rly = pytest.importorskip("rliable.library")
    scores = np.random.default_rng(3).uniform(-0.3, 1.3, size=23)
    scores[:4] = [0.0, 1.0, 1.0, -0.2]  # ties with thresholds: '>' not '>='
    tau = np.linspace(-0.2, 1.2, 57)
    dist, _ = rly.create_performance_profile({"a": scores[:, None]}, tau, reps=5)
    got = aggregate.performance_profile(scores, tau)
    assert got.dtype == dist["a"].dtype and np.array_equal(got, dist["a"])
    by_hand = aggregate.performance_profile(np.array([-0.2, 0.0, 0.5, 1.0, 1.2]),
                                            np.array([-0.2, 0.5, 1.2]))  # fmt: skip
    assert by_hand.tolist() == [4 / 5, 2 / 5, 0.0]


def test_iqm_and_improvement_equal_rliables_bit_for_bit():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(5)
    for trial in range(120):
        n, m, ny = rng.integers(1, 9), rng.integers(1, 6), rng.integers(1, 9)
        x, y = rng.normal(size=(n, m)), rng.normal(size=(ny if trial % 2 else n, m))
        if trial % 3 == 0:  # ties within and across the two samples
            x, y = np.round(x, 1), np.round(y, 1)
        if trial % 5 == 0 and len(y) == n:
            y[:, 0] = x[:, 0]  # an equal column counts 0.5
        boot = x[rng.integers(0, n, size=n)]  # a bootstrap resample's fancy-indexed copy
        for a in (x, boot, np.asfortranarray(x)):
            assert aggregate.iqm(a).tobytes() == metrics.aggregate_iqm(a).tobytes()
        want = np.float64(metrics.probability_of_improvement(x, y))
        assert aggregate.probability_of_improvement(x, y).tobytes() == want.tobytes()
    # by hand: pairs (1 > 0) (1 = 1) (2 > 0) (2 > 1), (0.5 + 3) / 4 on task 0; task 1 equal
    x, y = np.array([[1.0, 3.0], [2.0, 4.0]]), np.array([[0.0, 3.0], [1.0, 4.0]])
    assert aggregate.probability_of_improvement(x, y) == (3.5 / 4 + 0.5) / 2
    assert aggregate.iqm(np.arange(8.0)) == np.mean([2.0, 3.0, 4.0, 5.0])


def test_bootstrap_resamples_default_and_environment(monkeypatch):
    monkeypatch.delenv(aggregate.REPS_ENV, raising=False)
    assert aggregate.reps() == aggregate.REPS == 2000
    monkeypatch.setenv(aggregate.REPS_ENV, " 50 ")
    assert aggregate.reps() == 50
    for bad in ("0", "-3", "2.5", "many"):
        monkeypatch.setenv(aggregate.REPS_ENV, bad)
        with pytest.raises(ValueError, match=f"IMITATE_BOOTSTRAP_REPS='{bad}': expected a pos"):
            aggregate.reps()
