"""The authors' raw results: they are Table 3, and our runs are tested against theirs."""

import math
import warnings

import numpy as np
import pandas as pd

from imitate.registry.paper import paper_cells
from imitate.report.reference import (
    authors_runs,
    reference_cells,
    reference_check,
)
from imitate.report.study import entropy_test


def test_the_authors_runs_are_the_appendixs_table3():
    ref = authors_runs()
    assert len(ref) == 336 + 105 + 12
    assert ref.episodes.max() == 53 and ref.episodes.min() >= 50  # a few runs kept 51 or 52
    check = reference_check(ref, paper_cells())
    assert (
        len(check) == 48 + 12 + 12 and check.equal.all()
    )  # every printed cell, to the printed digits
    cells = reference_cells(ref)
    acrobot = cells[(cells.task == "acrobot") & (cells.trajectories == 1) & (cells.algo == "bc")]
    assert acrobot["mean"].round(2).item() == -130.60 and acrobot["std"].round(2).item() == 36.10


def test_the_papers_causal_entropy_test_reproduces_on_the_authors_runs():
    ent = entropy_test(authors_runs()).set_index(["dataset size", "λ"])
    assert float(ent.loc[(4, "0.001"), "p (λ beats λ=0)"]) < 0.05  # the paper's section 6


def test_table3_on_the_authors_experts_lists_every_locomotion_gail_cell_with_a_verdict():
    from imitate.report.reference import authors_experts_table

    paper = paper_cells()
    cells = paper[paper.task.isin(["hopper", "ant", "cartpole"])].reset_index(drop=True)

    def frame(values):  # runs and means per (task, k, algo); every other cell not run
        rows = []
        for c in cells.itertuples():
            runs, mean = values.get((c.task, int(c.trajectories), c.algo), (0, np.nan))
            rows.append({"task": c.task, "trajectories": int(c.trajectories), "algo": c.algo,
                         "causal_entropy": float(c.causal_entropy), "runs": runs, "mean": mean,
                         "std": 1.0, "paper_mean": float(c.mean), "paper_std": c.std,
                         "band": c.band})  # fmt: skip
        return pd.DataFrame(rows)

    theirs = frame({("ant", 4, "gail"): (1, 3426.32), ("hopper", 4, "bc"): (5, 376.43),
                    ("cartpole", 1, "bc"): (7, 146.54)})  # fmt: skip
    ours = frame(
        {
            ("ant", 4, "gail"): (5, 2168.82),
            ("hopper", 4, "bc"): (5, 110.24),
            ("cartpole", 1, "bc"): (7, 164.74),
            ("hopper", 11, "gail"): (5, 3560.0),
        }
    )
    table = authors_experts_table(theirs, ours).set_index(["task", "k", "algo"])
    # the run cells, and every GAIL cell of the two locomotion tasks (8), run or not
    assert len(table) == 3 + 8 - 1
    assert table.loc[("ant", 4, "gail"), "verdict"] == "data"
    assert table.loc[("hopper", 4, "bc"), "verdict"] == "data"
    assert table.loc[("cartpole", 1, "bc"), "verdict"] == "algorithm"  # both outside the band
    open_cell = table.loc[("hopper", 11, "gail")]
    assert (open_cell["on the authors' experts"], open_cell["verdict"]) == ("not run", "open")
    assert (table.loc[("ant", 25, "gail"), "on ours"], table.loc[("ant", 25, "gail"), "verdict"]
            ) == ("not run", "open")  # fmt: skip
    recipe = authors_experts_table(theirs, ours, "paper-recipe experts", every_gail=False)
    assert len(recipe) == 3 and "in band (paper-recipe experts)" in recipe.columns


def test_the_favoured_source_by_the_decision_rules_count():
    from imitate.report.reference import favoured_source

    def table(marks):  # (theirs, ours) per locomotion GAIL cell: "yes", "NO" or "—" (not run)
        cells = [
            (t, k) for t in ("halfcheetah", "hopper", "walker", "ant") for k in (4, 11, 18, 25)
        ]
        pairs = zip(cells, marks, strict=True)
        rows = [{"task": t, "k": k, "algo": "gail", "in band (authors' experts)": a,
                 "in band (ours)": o} for (t, k), (a, o) in pairs]  # fmt: skip
        rows.append({"task": "cartpole", "k": 1, "algo": "gail",  # not a locomotion cell
                     "in band (authors' experts)": "yes", "in band (ours)": "NO"})  # fmt: skip
        return pd.DataFrame(rows)

    # 5 run on theirs, all in band; ours 7 of 16, 2 of those 5: the leader on shared cells
    marks = [("yes", "yes"), ("yes", "NO"), ("yes", "NO"), ("yes", "yes"), ("yes", "NO")]
    marks += [("—", "yes")] * 5 + [("—", "NO")] * 6
    line = favoured_source(table(marks))
    assert "bring 5 of the 5 run into the paper's band, ours 7 of 16" in line
    assert "on the 5 cells run on both, 5 against 2" in line
    assert line.endswith("provisionally the authors' experts, until the 11 cells still to run "
                         "on one source have run.")  # fmt: skip
    # theirs 8 in band with ours at 7 and everything run: decided for theirs
    done = [("yes", "yes")] * 7 + [("yes", "NO")] + [("NO", "NO")] * 8
    assert favoured_source(table(done)).endswith("the authors' experts, decided.")
    # a tie keeps ours; so does a lead theirs can no longer overtake
    tie = [("yes", "yes")] * 7 + [("NO", "NO")] * 9
    assert favoured_source(table(tie)).endswith("ours, decided.")
    behind = [("NO", "yes")] * 8 + [("—", "NO")] * 8
    assert favoured_source(table(behind)).endswith("ours, decided.")


def _runs(results, task, algo, k, means):
    """Finished runs of ``algo`` at ``k`` under ``results``, one per mean (one return each)."""
    import json

    for seed, mean in enumerate(means):
        d = results / "runs" / task / algo / f"trajs-{k}" / f"seed-{seed}"
        d.mkdir(parents=True)
        cfg = {"task": task, "algo": algo, "trajectories": k, "seed": seed,
               "causal_entropy": 0.0, "algo_version": 2,
               "trpo": {"iterations": 301, "batch_size": 5000}}  # fmt: skip
        (d / "config.json").write_text(json.dumps(cfg))
        (d / "eval.json").write_text(json.dumps({"returns": [mean]}))


def test_runs_on_the_authors_experts_are_tested_against_the_authors_runs_too(tmp_path):
    from imitate.report.reference import authors_sections
    from imitate.report.tables import collect, table3

    # The authors' 7 CartPole k=1 GAIL runs all score 200. Ours on our expert fall short in
    # every run; ours on their expert reach it in every run.
    _runs(tmp_path, "cartpole", "gail", 1, [150.0, 160.0, 170.0])
    _runs(tmp_path / "authors", "cartpole", "gail", 1, [200.0, 200.0, 200.0])
    ours = collect(tmp_path).runs
    trees = {"authors": collect(tmp_path / "authors").runs}
    out = tmp_path / "report"
    out.mkdir()
    with warnings.catch_warnings():  # a one-valued sample (all 200) is no cause for a warning
        warnings.simplefilter("error", RuntimeWarning)
        text = "\n".join(authors_sections(tmp_path, table3(ours), ours, out, trees))
    key = ["task", "trajectories", "algo"]
    above = pd.read_csv(out / "versus_authors.csv").set_index(key).loc[("cartpole", 1, "gail")]
    same = pd.read_csv(out / "versus_authors_same_experts.csv").set_index(key)
    here = same.loc[("cartpole", 1, "gail")]
    assert (above["runs (ours)"], above["runs (authors)"], above["ours"]) == (3, 7, 160.0)
    # complete separation of 3 against 7 tied: scipy's tie-corrected normal approximation
    z = (3 * 7 / 2 - 0.5) / np.sqrt(3 * 7 / 12 * (11 - (7**3 - 7) / (10 * 9)))
    assert above["p (Mann-Whitney)"] == round(2 * (1 - 0.5 * (1 + math.erf(z / np.sqrt(2)))), 3)
    assert above["verdict"] == "differ (p < .05)"
    assert (here["runs (ours)"], here["ours"], here["p (Mann-Whitney)"]) == (3, 200.0, 1.0)
    assert here["verdict"] == "no evidence of a difference"  # so the expert explains it
    assert "The same test for our runs on the authors' own experts" in text
    # Figure 1 of the runs on their experts, under its table (CartPole: the classic part)
    assert (out / "figure1_authors_a.png").is_file() and not (
        out / "figure1_authors_b.png"
    ).exists()
    assert "![figure1_authors_a](figure1_authors_a.png)" in text
    # no runs on their experts: no such table
    for f in out.glob("versus_authors_same_experts.*"):
        f.unlink()
    text = "\n".join(authors_sections(tmp_path, table3(ours), ours, out, {}))
    assert "own experts" not in text and not (out / "versus_authors_same_experts.csv").exists()
