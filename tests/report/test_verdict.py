"""The verdict table: the paper's headline per task, generated, and the README's copy of it."""

from pathlib import Path

import pandas as pd
import pytest

from imitate.report.verdict import END, START, verdict_summary, verdict_table, write_readme_block
from imitate.store.runs import ImitateError

REPO = Path(__file__).resolve().parents[2]


def _t3():
    rows = []
    for k, algo, runs, mean, inside in [
        (1, "bc", 7, 150.0, False),
        (1, "gail", 7, 200.0, True),
        (10, "bc", 0, float("nan"), False),
        (10, "gail", 7, 199.0, True),
        (4, "gail", 7, 200.0, True),
    ]:
        rows.append({"task": "cartpole", "trajectories": k, "algo": algo, "causal_entropy": 0.0,
                     "runs": runs, "mean": mean, "std": 1.0, "paper_mean": 200.0,
                     "paper_std": 0.0, "within_band": inside, "scaled": mean / 200,
                     "paper_scaled": 1.0})  # fmt: skip
    return pd.DataFrame(rows)


def test_verdict_is_gail_and_bc_at_the_end_sizes():
    v = verdict_table(_t3())
    assert list(zip(v.k, v.algo, strict=True)) == [(1, "GAIL"), (1, "BC"), (10, "GAIL"), (10, "BC")]
    first = v.iloc[1]
    assert first["ours"] == "150.00 ± 1.00 [7]" and first["in band"] == "**no**"
    assert first["scaled (ours / paper)"] == "0.75 / 1.00"
    assert v.iloc[3]["ours"] == "not run" and v.iloc[3]["in band"] == "—"
    assert verdict_summary(_t3()) == ("4 of the paper's 5 Table 3 cells have runs; 3 of them "
                                      "(75%) lie in the paper's band.")  # fmt: skip


def test_the_readme_block_is_replaced_between_its_markers(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{START}\nold\n{END}\n\nrest\n")
    write_readme_block(readme, "new table")
    assert readme.read_text() == f"# x\n\n{START}\nnew table\n{END}\n\nrest\n"
    (tmp_path / "bare.md").write_text("no markers\n")
    with pytest.raises(ImitateError, match="no verdict markers"):
        write_readme_block(tmp_path / "bare.md", "x")


def test_the_readmes_verdict_is_the_committed_reports():
    text = (REPO / "README.md").read_text()
    block = text.split(START, 1)[1].split(END, 1)[0].strip()
    committed = REPO / "results/report/verdict.md"
    if not committed.exists():
        pytest.skip("no committed report")
    assert block.startswith(committed.read_text().strip())


def test_band_counts_per_block_and_algorithm():
    from imitate.report.verdict import band_counts

    counts = band_counts(_t3()).set_index("block")
    assert counts.loc["classic control", "BC"] == "0 / 1 / 2"  # one run, outside; one not run
    assert counts.loc["classic control", "GAIL"] == "3 / 3 / 3"
    assert counts.loc["Humanoid", "GAIL"] == "—"


def test_each_cell_is_set_beside_its_run_on_the_authors_experts():
    ours = _t3()
    theirs = _t3().assign(runs=[7, 1, 0, 0, 0], mean=[80.0, 196.0, float("nan"), float("nan"),
                                                      float("nan")],
                          within_band=[True, True, False, False, False])  # fmt: skip
    humanoid = ours.iloc[:1].assign(task="humanoid", trajectories=80)
    v = verdict_table(pd.concat([ours, humanoid], ignore_index=True), theirs)
    assert (v.task == "humanoid").sum() == 1  # one size: its smallest and largest, one row
    col = v.set_index(["task", "k", "algo"])["on the authors' experts"]
    assert col[("cartpole", 1, "BC")] == "80.00 ± 1.00 [7], in band"
    assert col[("cartpole", 1, "GAIL")] == "196.00 ± 1.00 [1], in band"
    assert col[("cartpole", 10, "GAIL")] == "not run"
    assert col[("humanoid", 80, "BC")] == "—"  # the authors published no Humanoid expert
    assert "on the authors' experts" not in verdict_table(ours).columns
    outside = theirs.assign(within_band=False)
    assert verdict_table(ours, outside).iloc[1]["on the authors' experts"].endswith("**outside**")
    assert verdict_summary(ours, theirs).endswith(
        "On the authors' experts' data (their published snapshots, datasets sampled by the "
        "paper's rule), 2 cells have runs; 2 of them (100%) lie in the band."
    )


def test_a_cell_with_no_finished_run_says_what_of_it_is_in_flight():
    flights = {("cartpole", "bc", 10): "in flight: 3 of 10 iterations"}
    theirs = _t3().assign(runs=0, within_band=False)
    v = verdict_table(
        _t3(),
        theirs,
        flights,
        {("cartpole", "gail", 10): "2 in flight, the furthest 5 of 300 iterations"},
    )
    cell = v.set_index(["k", "algo"])
    assert cell.loc[(10, "BC"), "ours"] == "not run; in flight: 3 of 10 iterations"
    assert cell.loc[(10, "BC"), "in band"] == "—"  # in flight is never a value of Table 3
    assert cell.loc[(1, "BC"), "ours"] == "150.00 ± 1.00 [7]"  # ran: what flies is not said
    their = cell["on the authors' experts"]
    assert their[(10, "GAIL")] == "not run; 2 in flight, the furthest 5 of 300 iterations"
    assert their[(10, "BC")] == "not run"
