"""Studies beyond the paper, built from the same run files as the report (no torch).

The ordering study: the paper's datasets store trajectories in the order they
finished, so its first k favour episodes that ended early (protocol §1.2).  Acrobot and
MountainCar, BC and GAIL at k = 1 and 4, on our default (finishing-order) datasets and on
``sample-data --order start`` datasets under ``results/ordering/``, side by side.

The causal-entropy test: the paper's own test of its Reacher study (docs/protocol.md
section 4, paper section 6), a one-sided Wilcoxon rank-sum test of whether GAIL at a
causal-entropy weight λ > 0 scores higher than at λ = 0, per dataset size, over the runs' means.
"""

from __future__ import annotations

import math
from itertools import combinations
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
    try:
        with np.load(path, allow_pickle=False) as z:
            lengths, rewards = z["lengths"], z["rewards"]
    except Exception:  # a corrupt dataset leaves this cell blank; `imitate diagnose` names it
        return float("nan")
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


EXACT_LIMIT = 200_000
"""Up to this many splits of the pooled runs the rank-sum p-value is exact (7 + 7: 3,432)."""


def rank_sum_greater(x: list[float], y: list[float]) -> tuple[float, float]:
    """One-sided Wilcoxon rank-sum test that ``x`` tends to exceed ``y``: (W, p-value).

    W is the sum of ``x``'s ranks in the pooled sample (ties get their mean rank).  p is the
    share of the equally likely assignments of the pooled ranks to ``x`` whose rank sum is at
    least W: exact (ties included) up to ``EXACT_LIMIT`` assignments, else the normal
    approximation with the tie correction.
    """
    if not x or not y:
        raise ValueError("the rank-sum test needs at least one value in each sample")
    pooled = np.asarray([*x, *y], dtype=float)
    if not np.isfinite(pooled).all():
        raise ValueError("the rank-sum test needs finite values")
    ranks = pd.Series(pooled).rank(method="average").to_numpy()
    n, total = len(x), len(pooled)
    w = float(ranks[:n].sum())
    if math.comb(total, n) <= EXACT_LIMIT:
        sums = np.array([ranks[list(c)].sum() for c in combinations(range(total), n)])
        return w, float(np.mean(sums >= w - 1e-9))
    m = total - n
    _, counts = np.unique(ranks, return_counts=True)
    var = n * m / 12 * (total + 1 - (counts**3 - counts).sum() / (total * (total - 1)))
    z = (w - n * (total + 1) / 2 - 0.5) / math.sqrt(var) if var > 0 else 0.0
    return w, 0.5 * math.erfc(z / math.sqrt(2))


def entropy_test(runs: pd.DataFrame, task: str = "reacher") -> pd.DataFrame:
    """Per dataset size and λ > 0: does GAIL at λ beat GAIL at λ = 0 (one-sided rank-sum)?

    One row per (size, λ) with runs at both weights; empty when there are none.  The paper
    reports this test once: λ = 1e-3 beat λ = 0 at 4 trajectories, p < .05 (protocol §4).
    """
    sel = runs[(runs.task == task) & (runs.algo == "gail")]
    lam = sel.causal_entropy.astype(float)
    rows = []
    for k in sorted(sel.trajectories.unique()):
        base = sel[(sel.trajectories == k) & (lam == 0.0)].mean_return.astype(float).tolist()
        for weight in sorted(lam[(sel.trajectories == k) & (lam > 0)].unique()):
            cell = sel[(sel.trajectories == k) & (lam == weight)]
            got = cell.mean_return.astype(float).tolist()
            if not base or not got:
                continue
            w, p = rank_sum_greater(got, base)
            rows.append({
                "dataset size": int(k), "λ": f"{weight:g}", "runs (λ)": len(got),
                "runs (λ=0)": len(base),
                "median (λ)": f"{np.median(got):.2f}", "median (λ=0)": f"{np.median(base):.2f}",
                "rank sum W": f"{w:g}", "p (λ beats λ=0)": f"{p:.3f}",
                # the paper reports only this one cell's test (protocol §4)
                "paper": "p < .05" if (k, weight) == (4, 1e-3) else "not reported",
            })  # fmt: skip
    return pd.DataFrame(rows)
