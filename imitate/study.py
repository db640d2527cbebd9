"""Studies beyond the paper, built from the same run files as the report (no torch).

The ordering study (issue 13): the paper's datasets store trajectories in the order they
finished, so its first k favour episodes that ended early (SPEC.md section 1.2).  Acrobot and
MountainCar, BC and GAIL at k = 1 and 4, on our default (finishing-order) datasets and on
``sample-data --order start`` datasets under ``results/ordering/``, side by side.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

ORDERING_ROOT = "ordering"
"""Results tree of the ordering study: ``results/ordering/{data,runs}``."""
ORDERING_CELLS = {"tasks": ("acrobot", "mountaincar"), "algos": ("bc", "gail"), "sizes": (1, 4)}


def first_k_return(results: Path, task: str, k: int) -> float:
    """Mean true return of the first ``k`` trajectories of ``results/data/TASK/demos.npz``."""
    path = results / "data" / task / "demos.npz"
    if not path.exists():
        return float("nan")
    with np.load(path, allow_pickle=False) as z:
        lengths, rewards = z["lengths"], z["rewards"]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return float(np.add.reduceat(rewards, starts)[:k].mean())


def _cell(runs: pd.DataFrame, task: str, algo: str, k: int) -> tuple[int, float, float]:
    sel = runs[(runs.task == task) & (runs.algo == algo) & (runs.trajectories == k)
               & (runs.causal_entropy.astype(float) == 0.0)]  # fmt: skip
    m = sel.mean_return.to_numpy(dtype=float)
    return len(m), (float(m.mean()) if len(m) else np.nan), (float(m.std()) if len(m) else np.nan)


def ordering_study(
    results: Path, finish_runs: pd.DataFrame, start_runs: pd.DataFrame, t3: pd.DataFrame
) -> pd.DataFrame:
    """One row per cell: the paper, ours on finishing-order data, ours on start-order data.

    ``finish_runs`` and ``start_runs`` are the report's current runs of ``results`` and of
    ``results/ordering``; ``t3`` gives the paper's cell.  Empty when the study has no run.
    """
    if not len(start_runs):
        return pd.DataFrame()
    rows = []
    for task in ORDERING_CELLS["tasks"]:
        for algo in ORDERING_CELLS["algos"]:
            for k in ORDERING_CELLS["sizes"]:
                paper = t3[(t3.task == task) & (t3.algo == algo) & (t3.trajectories == k)]
                row = {"task": task, "algo": algo, "trajectories": k,
                       "paper": _pm(paper.paper_mean.iloc[0], paper.paper_std.iloc[0])
                       if len(paper) else "—"}  # fmt: skip
                sources = (("finish", finish_runs, results),
                           ("start", start_runs, results / ORDERING_ROOT))  # fmt: skip
                for name, runs, root in sources:
                    n, mean, std = _cell(runs, task, algo, k)
                    row[f"{name} (runs)"] = f"{_pm(mean, std)} [{n}]" if n else "not run"
                    row[f"{name}: first-k return"] = f"{first_k_return(root, task, k):.2f}"
                rows.append(row)
    return pd.DataFrame(rows)


def _pm(mean: float, std: float) -> str:
    if pd.isna(mean):
        return "not run"
    return f"{mean:.2f}" if pd.isna(std) else f"{mean:.2f} ± {std:.2f}"
