"""How typical is each dataset: where it lies among other draws of its expert (no torch).

Reads the ``draws.json`` that ``imitate draws`` writes beside a dataset (``results/data/TASK``,
and the other expert sources' trees).  For the whole dataset and for the first k trajectories
of each dataset size (what a cell's algorithm sees), the draws' median and middle 95%, and the
dataset's mean return with the share of draws at or below it.  On the authors' experts the
paper's own dataset is set among the same draws, since their expert made it too: its
trajectories' returns in stored order where the authors' raw results hold them (classic
control, Reacher), Table 1's mean of the whole dataset elsewhere.  A share near 0 or 1 says
that a dataset is an unusual draw of its expert under the paper's rule; an env that changed
since 2016 would put the paper's dataset there too.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.tasks import TASKS, Task
from imitate.report.tables import write_table

SOURCES = (("ours", ""), ("authors' experts", "authors"), ("paper recipe", "paper-recipe"))
"""The expert sources (report name, tree under ``results``) whose datasets may have draws."""


def share_at_or_below(values: Any, x: float) -> float:
    """The share of ``values`` at or below ``x``: where ``x`` lies among the draws (0 to 1)."""
    v = np.asarray(values, np.float64)
    if not len(v):
        raise ValueError("no draws")
    return float(np.mean(v <= x))


def pct(share: float) -> str:
    """A share of draws as a percentage, to a tenth (200 draws: steps of 0.5%)."""
    return f"{100 * share:.1f}%"


def first_k_shares(
    task: Task, rec: dict[str, Any], paper: np.ndarray | None = None,
    paper_mean: float | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Per k, the draws' first-k mean returns against the dataset's and the paper dataset's.

    k: every dataset size below the stored count, then all stored trajectories.  ``paper``:
    the paper's trajectory returns in stored order; ``paper_mean``: its whole dataset's mean
    alone (Table 1), for the last row.
    """
    draws = [np.asarray(r, np.float64) for r in rec["returns"]]
    if not draws:
        raise ValueError("no draws")
    ours = np.asarray(rec["dataset"]["returns"], np.float64)
    stored = min(len(ours), *(len(d) for d in draws))
    ks = [k for k in task.dataset_sizes if k < stored] + [stored]
    rows = []
    for k in ks:
        means = np.array([d[:k].mean() for d in draws])
        row = {"k": k, "median": float(np.median(means)), "low": float(np.quantile(means, 0.025)),
               "high": float(np.quantile(means, 0.975)), "dataset": float(ours[:k].mean()),
               "share": share_at_or_below(means, ours[:k].mean())}  # fmt: skip
        whole = paper_mean if k == stored else None
        theirs = float(paper[:k].mean()) if paper is not None and k <= len(paper) else whole
        if theirs is not None:
            row.update(paper=theirs, paper_share=share_at_or_below(means, theirs))
        rows.append(row)
    return rows


def draws_table(results: Path) -> pd.DataFrame:
    """One row per source, task and k with draws: the draws beside the dataset and the paper's."""
    from imitate.registry.paper import paper_results
    from imitate.report.reference import paper_datasets

    t1 = paper_results()
    t1 = t1[(t1.source == "Table 1") & (t1.algo == "expert")].set_index("task")["mean"]
    rows = []
    for label, tree in SOURCES:
        for name, task in TASKS.items():
            d = (results / tree if tree else results) / "data" / name
            try:
                rec = json.loads((d / "draws.json").read_text())  # ``imitate draws`` writes it
                meta = json.loads((d / "meta.json").read_text())
                shares = first_k_shares(
                    task, rec, paper_datasets().get(name) if tree == "authors" else None,
                    float(t1[name]) if tree == "authors" and name in t1 else None,
                )  # fmt: skip
            except (OSError, ValueError, KeyError, TypeError):
                continue
            earlier = rec["dataset"].get("demos_sha256") != meta.get("demos_sha256")
            for r in shares:
                rows.append({
                    "experts": label + (" (draws of an earlier dataset)" if earlier else ""),
                    "task": name, "first k": r["k"], "draws": len(rec["returns"]),
                    "draws' median": round(r["median"], 2),
                    "95% of draws": f"{r['low']:.2f} to {r['high']:.2f}",
                    "dataset": round(r["dataset"], 2),
                    "dataset: share of draws at or below": pct(r["share"]),
                    "paper's dataset": round(r["paper"], 2) if "paper" in r else "—",
                    "paper's: share at or below":
                        pct(r["paper_share"]) if "paper" in r else "—",
                })  # fmt: skip
    return pd.DataFrame(rows)


def bc_draws_table(results: Path) -> pd.DataFrame:
    """The BC cell from draw to draw, beside the cell on the dataset itself and the paper's.

    One row per source, task and k with BC runs on draws (``imitate draws --bc``).
    """
    from imitate.registry.paper import paper_cells
    from imitate.report.tables import collect

    paper = paper_cells()
    paper = paper[(paper.algo == "bc") & (paper.causal_entropy.astype(float) == 0)]
    rows = []
    for label, tree in SOURCES:
        root = results / tree if tree else results
        runs = None
        for name in TASKS:
            try:
                rec = json.loads((root / "data" / name / "draws.json").read_text())
                cells, seeds = rec["bc"]["cells"], int(rec["bc"]["seeds"])
            except (OSError, ValueError, KeyError, TypeError):
                continue
            if runs is None:
                got = collect(root).runs
                runs = got[(got.algo == "bc") & (got.stale == "")]
            for k, per_draw in sorted(cells.items(), key=lambda kv: int(kv[0])):
                means = np.array([np.mean(m) for m in per_draw], np.float64)
                if not len(means):
                    continue
                row = {"experts": label, "task": name, "k": int(k), "draws": len(means),
                       "BC runs a draw": seeds, "draws' median": round(float(np.median(means)), 2),
                       "95% of draws": f"{np.quantile(means, 0.025):.2f} to "
                                       f"{np.quantile(means, 0.975):.2f}"}  # fmt: skip
                own = runs[(runs.task == name) & (runs.trajectories == int(k))].mean_return
                row["on the dataset (Table 3)"] = round(float(own.mean()), 2) if len(own) else "—"
                row["its share at or below"] = (
                    pct(share_at_or_below(means, float(own.mean()))) if len(own) else "—"
                )
                p = paper[(paper.task == name) & (paper.trajectories == int(k))]
                row["paper"] = round(float(p["mean"].iloc[0]), 2) if len(p) else "—"
                row["paper's share at or below"] = (
                    pct(share_at_or_below(means, float(p["mean"].iloc[0]))) if len(p) else "—"
                )
                rows.append(row)
    return pd.DataFrame(rows)


def bc_draws_lines(
    results: Path, task: str, k: int, table: pd.DataFrame | None = None
) -> list[str]:
    """A BC cell's diagnosis lines from ``bc_draws_table`` (``table``, built when not given)."""
    table = bc_draws_table(results) if table is None else table
    if not len(table):
        return []
    lines = []
    for r in table[(table.task == task) & (table.k == k)].to_dict("records"):
        median, paper_share = r["draws' median"], r["paper's share at or below"]
        lines.append(f"- BC from draw to draw on {r['experts']} (`imitate draws --bc`): "
                     f"{r['draws']} draws of {r['BC runs a draw']} runs, median cell "
                     f"{median:.2f}, 95% of draws within {r['95% of draws']}; the cell on the "
                     f"dataset itself ({r['on the dataset (Table 3)']}) at or above "
                     f"{r['its share at or below']} of them, the paper's ({r['paper']}) at or "
                     f"above {paper_share}")  # fmt: skip
    return lines


def draws_sections(results: Path, out: Path) -> list[str]:
    """The report's section on dataset draws (none without a ``draws.json``)."""
    table = draws_table(results)
    if not len(table):
        return []
    bc = bc_draws_table(results)
    bc_lines = [
        "BC from draw to draw (`imitate draws TASK --bc SIZES`): each draw's BC cell is the mean "
        "of its runs (the run `imitate run bc` makes on that dataset, seeds 0 to N-1), beside "
        "the cell on the dataset itself (Table 3's runs) and the paper's. A paper's cell inside "
        "the draws' 95% is one the draw of the dataset can explain:",
        "",
        write_table(out, "bc_draws", bc),
        "",
    ] if len(bc) else []  # fmt: skip
    return [
        "## How typical is each dataset: other draws of its expert by the same rule",
        "",
        "`imitate draws TASK` samples the dataset again under other seeds (each what "
        "`sample-data --seed S` would write: the stochastic expert, the paper's pool). Per "
        "first k trajectories (what a cell of size k sees; the last row, all stored), the "
        "draws' mean returns against the dataset's and, on the authors' experts, the paper's "
        "own dataset's (its trajectories from the authors' raw results; Table 1's mean of the "
        "whole dataset elsewhere). A share near 0 or 1 marks an unusual draw (ties count as at "
        "or below: where every draw scores CartPole's 200, each share is 100%):",
        "",
        write_table(out, "draws", table),
        "",
        *bc_lines,
    ]
