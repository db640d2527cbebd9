"""The authors' raw results as a reference: one row per training run of theirs (no torch).

``ho2016/results/{classic,entreg,humanoid}_results.h5`` hold, per run, all 53 evaluation
returns (``ho2016/README.md``); the mean of the per-run means and their population std are the
appendix's Table 3 to the printed digits, which ``reference_check`` shows; ``versus`` tests our
runs of a cell against theirs.
"""

from __future__ import annotations

import io
import pickle
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.authors import ho2016_file
from imitate.report.components import LOCOMOTION
from imitate.report.versus import KEYS, fmt_pvalues, versus_authors

RESULT_FILES = ("classic", "entreg", "humanoid")
# The authors' algorithm names (ho2016/README.md) -> ours and the causal-entropy weight.
ALGS = {"bclone": ("bc", 0.0), "fem": ("fem", 0.0), "simplex": ("gtal", 0.0), "ga": ("gail", 0.0),
        "ga_entreg0": ("gail", 0.0), "ga_entreg-3": ("gail", 1e-3), "ga_entreg-2": ("gail", 1e-2),
        "ga_entreg-1": ("gail", 1e-1)}  # fmt: skip
# What a Python 2 pandas pickle of numpy arrays needs, and nothing else: the file is data.
_ALLOWED = {("numpy.core.multiarray", "_reconstruct"), ("numpy", "ndarray"), ("numpy", "dtype"),
            ("numpy.core.multiarray", "scalar")}  # fmt: skip


class _ArraysOnly(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in _ALLOWED:
            raise pickle.UnpicklingError(f"{module}.{name} is not allowed in a results file")
        return super().find_class(module, name)


def _records(name: str) -> tuple[dict[str, np.ndarray], dict[str, int], list]:
    """One results file's integer columns, its object columns' positions, and its rows."""
    import h5py

    path = ho2016_file("results", f"{name}_results.h5")
    with h5py.File(path, "r") as f:
        g = f["results"]
        ints = dict(zip([x.decode() for x in g["block0_items"][...]], g["block0_values"][...].T,
                        strict=True))  # fmt: skip
        items = [x.decode() for x in g["block1_items"][...]]
        blob = bytes(g["block1_values"][0])
    objs = _ArraysOnly(io.BytesIO(blob), encoding="latin1").load()
    return ints, {c: i for i, c in enumerate(items)}, objs


def read_results(name: str) -> pd.DataFrame:
    """One results file, one row per run: task, algo, causal_entropy, trajectories, run, returns."""
    ints, col, objs = _records(name)
    rows = []
    for i, r in enumerate(objs):
        algo, lam = ALGS[r[col["alg"]]]
        returns = np.asarray(r[col["alg_traj_returns"]], dtype=np.float64)
        rows.append({"task": r[col["task"]], "algo": algo, "causal_entropy": lam,
                     "trajectories": int(ints["num_trajs"][i]), "run": int(ints["run"][i]),
                     "episodes": len(returns), "mean_return": float(returns.mean()),
                     "returns": returns})  # fmt: skip
    return pd.DataFrame(rows)


@cache
def paper_datasets() -> dict[str, np.ndarray]:
    """Per task, the returns of the paper's own dataset trajectories in stored order.

    Every run's row repeats its task's (``ex_traj_returns``): 16 classic, 21 Reacher, 243
    Humanoid trajectories, whose mean and population std are Table 1's expert column.
    """
    out: dict[str, np.ndarray] = {}
    for name in RESULT_FILES:
        _, col, objs = _records(name)
        for r in objs:
            out.setdefault(r[col["task"]], np.asarray(r[col["ex_traj_returns"]], np.float64))
    return out


@cache
def authors_runs() -> pd.DataFrame:
    """Every run of the three files (336 classic, 105 Reacher, 12 Humanoid)."""
    return pd.concat([read_results(n) for n in RESULT_FILES], ignore_index=True)


def reference_cells(ref: pd.DataFrame) -> pd.DataFrame:
    """Per cell: runs, and the mean and population std of the per-run means (Table 3's rule)."""
    g = ref.groupby(KEYS).mean_return
    return pd.DataFrame({"runs": g.size(), "mean": g.mean(), "std": g.std(ddof=0)}).reset_index()


def reference_check(ref: pd.DataFrame, paper: pd.DataFrame) -> pd.DataFrame:
    """The authors' cells beside the appendix's Table 3, and whether they agree to 2 decimals.

    Only the cells the paper prints (not Reacher's λ = 0.1); Humanoid's one-run cells have no
    printed std, so their means alone are compared.
    """
    cells = reference_cells(ref).merge(paper[[*KEYS, "mean", "std"]], on=KEYS, how="left",
                                       suffixes=("", "_paper"))  # fmt: skip
    cells = cells[cells.mean_paper.notna()].reset_index(drop=True)  # λ = 0.1 is not in the paper
    same_std = cells["std_paper"].isna() | (cells["std"].round(2) == cells["std_paper"].round(2))
    cells["equal"] = (cells["mean"].round(2) == cells["mean_paper"].round(2)) & same_std
    return cells


def expert_verdict(theirs_in: bool | None, ours_in: bool | None) -> str:
    """The decision rule for a cell run on two experts' data (None: not run on that one).

    ``data``: the other data bring the cell into the band and ours do not, so the expert is
    the cause; ``algorithm``: neither does, so the cause lies in our code or env versions;
    ``open``: not run on both; otherwise there is nothing to attribute.
    """
    if theirs_in is None or ours_in is None:
        return "open"
    if theirs_in:
        return "both in band" if ours_in else "data"
    return "ours only in band" if ours_in else "algorithm"


def authors_experts_table(
    t3_authors: pd.DataFrame, t3_ours: pd.DataFrame, source: str = "authors' experts",
    every_gail: bool = True,
) -> pd.DataFrame:  # fmt: skip
    """Table 3 on the authors' experts, beside ours on our experts and the paper, cell by cell.

    Both inputs are ``with_scaled(table3(...))`` frames: the cells run on the other experts'
    data, and with ``every_gail`` every locomotion GAIL cell (the decision rule's 16; ``open``
    until run).  ``source`` names the first frame's experts in the column heads.
    """
    from imitate.report.tables import pm

    mine = t3_ours.set_index(KEYS)
    rows = []
    gail = (t3_authors.algo == "gail") & t3_authors.task.isin(LOCOMOTION) & every_gail
    for r in t3_authors[(t3_authors.runs > 0) | gail].itertuples():
        key = (r.task, r.trajectories, r.algo, r.causal_entropy)
        o = mine.loc[key] if key in mine.index else None
        ours_in = None if o is None or not o.runs else abs(o["mean"] - r.paper_mean) <= r.band
        theirs_in = abs(r.mean - r.paper_mean) <= r.band if r.runs else None
        rows.append({
            "task": r.task, "k": r.trajectories, "algo": r.algo,
            f"on the {source}": f"{pm(r.mean, r.std)} [{r.runs}]" if r.runs else "not run",
            "on ours": "not run" if o is None or not o.runs else f"{pm(o['mean'], o['std'])} "
                       f"[{o.runs}]",
            "paper": pm(r.paper_mean, r.paper_std), "band": f"± {r.band:,.1f}",
            f"in band ({source})": "—" if theirs_in is None else ("yes" if theirs_in else "NO"),
            "in band (ours)": "—" if ours_in is None else ("yes" if ours_in else "NO"),
            "verdict": expert_verdict(theirs_in, ours_in),
        })  # fmt: skip
    return pd.DataFrame(rows)


def favoured_source(table: pd.DataFrame, source: str = "authors' experts") -> str:
    """Which experts' data FEM and GTAL at k=11 and 18 run on, by the decision rule's count.

    ``table`` is ``authors_experts_table``'s.  The rule: the authors' experts if their data
    bring more of the 16 locomotion GAIL cells into the paper's band than ours do, ours
    otherwise (a tie keeps ours).  It is decided once the cells still to run cannot change
    the winner; until then the leader on the cells run on both is named, as provisional (a
    count over unequal sets of cells would favour the source with more runs).
    """
    g = table[(table.algo == "gail") & table.task.isin(LOCOMOTION)]
    theirs, ours = g[f"in band ({source})"] == "yes", g["in band (ours)"] == "yes"
    t_open, o_open = g[f"in band ({source})"] == "—", g["in band (ours)"] == "—"
    both = ~t_open & ~o_open
    t_in, o_in, t_both, o_both = (int(x.sum()) for x in
                                  (theirs, ours, theirs & both, ours & both))  # fmt: skip
    text = (
        f"Of the {len(g)} locomotion GAIL cells, the data of the {source} bring {t_in} of the "
        f"{int((~t_open).sum())} run into the paper's band, ours {o_in} of "
        f"{int((~o_open).sum())}; on the {int(both.sum())} cells run on both, {t_both} "
        f"against {o_both}."
    )
    if t_in > o_in + int(o_open.sum()):
        verdict = f"the {source}, decided"
    elif t_in + int(t_open.sum()) <= o_in:
        verdict = "ours, decided"
    else:
        leader = f"the {source}" if t_both > o_both else "ours"
        verdict = (f"provisionally {leader}, until the {int((t_open | o_open).sum())} cells "
                   "still to run on one source have run")  # fmt: skip
    return f"{text} FEM and GTAL at k=11 and 18 run on the source with more: {verdict}."


def source_tables(results: Path, trees: dict[str, pd.DataFrame], tree: str
                  ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame] | None:  # fmt: skip
    """One other expert source's current runs (stale ones left out), Table 1 and scaled Table 3.

    ``trees``: each source's runs as ``collect`` read them, by folder name; None if ``tree``
    has no current run.
    """
    from imitate.registry.paper import with_scaled
    from imitate.report.tables import table1, table3

    got = trees.get(tree)
    runs = got[got.stale == ""].reset_index(drop=True) if got is not None else None
    if runs is None or not len(runs):
        return None
    t1 = table1(results / tree)
    return runs, t1, with_scaled(table3(runs), t1)


def authors_sections(results: Path, t3_ours: pd.DataFrame, ours_runs: pd.DataFrame, out: Path,
                     trees: dict[str, pd.DataFrame]) -> list[str]:  # fmt: skip
    """The report's Markdown on the authors' experts and raw results (files beside it).

    ``trees``: the runs of each other expert source read (``collect``), by its folder name.
    """
    from imitate.registry.paper import paper_cells
    from imitate.report.figures import source_figure1
    from imitate.report.study import entropy_test
    from imitate.report.tables import write_table

    lines: list[str] = []
    theirs_data = pd.DataFrame()  # our runs on the authors' experts, for the reference below
    sources = (
        ("authors", "authors' experts", "table3_authors_experts", "Table 3 on the authors' experts",
         "The same algorithms, budgets and evaluation, on datasets sampled by our pool (the "
         "paper's rule) from the authors' own expert snapshots (`imitate import-expert`, "
         "`run-all --experts authors`, `results/authors/`), beside our runs on our experts and "
         "the paper. [n] is the number of runs. The verdict (docs/differences.md): *data* where "
         "their data bring a cell into the band and ours do not (the expert is the cause), "
         "*algorithm* where neither does, *open* until both have run; every locomotion GAIL "
         "cell is listed."),
        ("paper-recipe", "paper-recipe experts", "table3_paper_recipe",
         "Table 3 on our experts at the authors' recipe",
         "The same grid on datasets of our experts trained the authors' way (`--experts "
         "paper-recipe`, `results/paper-recipe/`; docs/protocol.md §8), beside our runs on the "
         "registry's experts and the paper. [n] is the number of runs."),
    )  # fmt: skip
    for tree, source, name, heading, text in sources:
        got = source_tables(results, trees, tree)
        if got is not None:
            runs, t1, t3 = got
            table = authors_experts_table(t3, t3_ours, source, every_gail=tree == "authors")
            md = write_table(out, name, table)
            figs = source_figure1(runs, t1, t3, out, f"figure1_{tree.replace('-', '_')}_",
                                  f"on the {source}")  # fmt: skip
            pngs = [f"![{p.stem}]({p.name})" for p in figs if p.suffix == ".png"]
            lines += [f"## {heading}", "", text, "", md, "", *pngs, ""]
            if tree == "authors":
                lines += [favoured_source(table, source), ""]
                theirs_data = runs
    ref = authors_runs()
    paper = paper_cells()
    check = reference_check(ref, paper)
    versus = versus_authors(ours_runs, ref, paper)
    md_vs = (
        write_table(out, "versus_authors", fmt_pvalues(versus)) if len(versus) else "No cell run."
    )
    same = versus_authors(theirs_data, ref, paper) if len(theirs_data) else pd.DataFrame()
    md_same = (
        write_table(out, "versus_authors_same_experts", fmt_pvalues(same)) if len(same) else ""
    )
    ent = entropy_test(ref)
    md_ent = write_table(out, "reacher_entropy_test_authors", ent) if len(ent) else ""
    lines += [
        "## The authors' raw results (reference)",
        "",
        f"The authors published every run behind Table 3's classic, Reacher and Humanoid rows "
        f"({len(ref)} runs, each with its {ref.episodes.min()} to {ref.episodes.max()} "
        "evaluation returns; "
        f"`imitate/registry/ho2016/`). Their per-cell mean of per-run means and population std "
        f"equal the appendix's Table 3 in {int(check.equal.sum())} of the {len(check)} cells it "
        "prints. "
        "Our runs (on our experts) against theirs, run by run: the verdict is the two-sided "
        "Mann-Whitney U test of the per-run means (bounded, often tied returns; a t-test's "
        "normality does not hold there); Welch's t-test is shown beside it. With few runs "
        "the test is weak, so the band stays the first test.",
        "",
        md_vs,
        "",
        *(["The same test for our runs on the authors' own experts: the same expert snapshots "
           "behind both sides, our datasets sampled from them today by the paper's rule, so "
           "that what differs is our algorithms, today's envs and the draw of the dataset "
           "(`imitate draws`). Where a cell differs above and not here, the expert explains the "
           "difference; where it differs in both, something else does.", "", md_same, ""]
          if md_same else []),
        *(["The paper's causal-entropy test reproduced on the authors' own Reacher runs "
           "(one-sided rank-sum, GAIL at λ against λ = 0):", "", md_ent, ""] if md_ent else []),
    ]  # fmt: skip
    return lines
