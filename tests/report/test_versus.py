"""Our runs of a cell against the authors' own runs: Welch, Mann-Whitney, and their reading."""

import numpy as np
import pandas as pd
import pytest

from imitate.report.versus import versus_authors, versus_text


def test_versus_authors_gives_each_cell_welch_and_mann_whitney():
    ref = pd.DataFrame({"task": "cartpole", "trajectories": 1, "algo": "bc", "causal_entropy": 0.0,
                        "mean_return": [10.0, 11.0, 12.0, 13.0]})  # fmt: skip
    ours = ref.assign(mean_return=[20.0, 21.0, 22.0, 23.0])
    paper = pd.DataFrame({"task": ["cartpole"], "trajectories": [1], "algo": ["bc"],
                          "causal_entropy": [0.0], "band": [5.0]})  # fmt: skip
    row = versus_authors(ours, ref, paper).iloc[0]
    assert row["ours"] == 21.5 and row["authors"] == 11.5 and not row["in band"]
    # all 4 of ours above all 4 of theirs: the exact two-sided U p is 2 / C(8, 4) = 1/35
    assert row["p (Mann-Whitney)"] == pytest.approx(2 / 70)
    # equal variances 5/3, difference 10: t = 10 / sqrt(2 * (5/3) / 4), 6 degrees of freedom
    from scipy import stats

    t = 10 / np.sqrt(2 * (5 / 3) / 4)
    assert row["p (Welch)"] == pytest.approx(2 * stats.t.sf(t, 6))
    assert row["verdict"] == "differ (p < .05)"
    same = versus_authors(ref, ref.assign(mean_return=[200.0] * 4).iloc[:0], paper)
    assert same.empty  # no runs of theirs: no row


def test_identical_constant_cells_are_no_evidence_of_a_difference():
    ref = pd.DataFrame({"task": "cartpole", "trajectories": 1, "algo": "fem", "causal_entropy": 0.0,
                        "mean_return": [200.0] * 7})  # fmt: skip
    paper = pd.DataFrame({"task": ["cartpole"], "trajectories": [1], "algo": ["fem"],
                          "causal_entropy": [0.0], "band": [10.0]})  # fmt: skip
    row = versus_authors(ref.iloc[:3], ref, paper).iloc[0]
    assert row["p (Mann-Whitney)"] == 1.0 and np.isnan(row["p (Welch)"]) and row["in band"]


def test_a_diagnosis_tests_a_cells_runs_against_the_authors_own():
    # the authors' 7 CartPole GAIL k=1 runs all score 200 (ho2016 classic_results.h5); six of
    # ours at 200 and one collapsed: ranks tied but for one, no evidence of a difference
    text = versus_text([200.0] * 6 + [30.96], "cartpole", "gail", 1, 0.0)
    assert text.startswith("against the authors' own 7 runs of the cell (their raw results; "
                           "their mean 200.00): Mann-Whitney p = 0.")  # fmt: skip
    assert text.endswith(": no evidence of a difference")
    # their Acrobot BC k=7 averages -96.92 (Table 3); five runs of ours far above all of theirs
    far = versus_text([-70.0, -71.0, -72.0, -73.0, -74.0], "acrobot", "bc", 7, 0.0)
    assert "their mean -96.92" in far and far.endswith(": differ (p < .05)")
    # the exact two-sided U p of 5 runs all above 7 (no ties): 2 / C(12, 5)
    assert "Mann-Whitney p = 0.003," in far and round(2 / 792, 3) == 0.003
    assert versus_text([3500.0], "hopper", "gail", 4, 0.0) is None  # no raw results for Hopper
    assert versus_text([], "cartpole", "gail", 1, 0.0) is None
