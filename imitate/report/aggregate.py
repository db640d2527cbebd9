"""Reliable aggregates over tasks with ``rliable`` (Agarwal et al., NeurIPS 2021).

A run's score is its mean return on Table 3's scale: (return - our random) / (paper expert -
paper random), so 0 is the random policy and 1 the paper's expert.  Per block (classic control;
MuJoCo), algorithm and dataset-size level (the smallest, 2nd, 3rd and largest size of each
task; a task with three sizes has no 3rd), the scores form a runs x tasks matrix, and
``rliable`` gives the mean, median, IQM and optimality gap with stratified-bootstrap 95%
intervals, and the probability that GAIL improves on each other algorithm.  A matrix of one run
per task gets point estimates only: a bootstrap over one run would give a fake interval.
``rliable`` is optional (``pip install 'imitate[stats]'``); without it this module says so.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np
import pandas as pd

BLOCKS = {"classic control": ("cartpole", "acrobot", "mountaincar"),
          "MuJoCo": ("reacher", "halfcheetah", "hopper", "walker", "ant", "humanoid")}  # fmt: skip
LEVELS = ("smallest", "2nd", "3rd", "largest")
METRICS = ("mean", "median", "IQM", "optimality gap")
# arch 7.2 warns that rliable passes ``random_state``; the pinned pair works (docs/scale.md)
warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
REPS = 2000
"""Bootstrap resamples (rliable's examples use 2,000 for probability of improvement)."""
REPS_ENV = "IMITATE_BOOTSTRAP_REPS"
"""Set to a positive integer for fewer (a quick draft report; the tests use 200) or more."""


def reps() -> int:
    """The bootstrap resamples of every interval: ``REPS``, or ``$IMITATE_BOOTSTRAP_REPS``."""
    text = os.environ.get(REPS_ENV, "").strip()
    if not text:
        return REPS
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{REPS_ENV}={text!r}: expected a positive whole number of resamples")
    return n


def level(sizes: tuple[int, ...], k: int) -> str:
    """The size level of dataset size ``k`` among a task's ``sizes``."""
    i = sizes.index(k)
    return LEVELS[-1] if i == len(sizes) - 1 else LEVELS[i]


def scores(runs: pd.DataFrame, bounds: dict[str, tuple[float, float]],
           sizes: dict[str, tuple[int, ...]]) -> pd.DataFrame:  # fmt: skip
    """Per run: block, level and scaled score.  ``bounds``: task -> Table 3's (zero, span).

    Table 3's variants only: Reacher's GAIL enters at lambda = 0.
    """
    rows = []
    for r in runs[runs.causal_entropy.astype(float) == 0.0].itertuples():
        block = next((b for b, ts in BLOCKS.items() if r.task in ts), None)
        if block is None or r.task not in bounds or r.trajectories not in sizes[r.task]:
            continue
        zero, span = bounds[r.task]
        rows.append({"block": block, "task": r.task, "algo": r.algo, "seed": r.seed,
                     "level": level(sizes[r.task], r.trajectories),
                     "score": (r.mean_return - zero) / span})  # fmt: skip
    return pd.DataFrame(rows, columns=["block", "task", "algo", "seed", "level", "score"])


def matrix(sc: pd.DataFrame, tasks: list[str] | None = None) -> tuple[np.ndarray, list[str]]:
    """(runs x tasks) scores of one block, algorithm and level, and the tasks used.

    The first n seeds of each task, n the fewest any task has, over ``tasks`` (default: every
    task with a run).
    """
    tasks = tasks or sorted(sc.task.unique())
    cols = [sc[sc.task == t].sort_values("seed").score.to_numpy() for t in tasks]
    n = min((len(c) for c in cols), default=0)
    return (np.stack([c[:n] for c in cols], axis=1) if n else np.zeros((0, 0))), tasks


def _intervals(score_dict: dict[str, Any], func: Any, seed: int) -> tuple[dict, dict]:
    """``rly.get_interval_estimates`` made reproducible: the same seed, the same intervals.

    rliable's bootstraps (``StratifiedBootstrap.update_indices``, ``StratifiedIndependent
    Bootstrap._get_indices``) draw from numpy's global RNG and ignore ``random_state``, so the
    intervals changed from one report to the next.  The global RNG is seeded for the call and
    restored after it.
    """
    from rliable import library as rly

    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        return rly.get_interval_estimates(score_dict, func, reps=reps(),
                                          random_state=np.random.RandomState(seed))  # fmt: skip
    finally:
        np.random.set_state(saved)


def iqm(scores: np.ndarray) -> np.float64:
    """The IQM as rliable's ``aggregate_iqm``, bit for bit: a 25% ``trim_mean`` of every score.

    The same ``np.partition`` and ``np.mean`` on the same raveled array, without the per-call
    wrappers of ``scipy.stats`` (argument checks, NaN policy, signature inspection), which took
    most of a report's time in its 2,000-resample bootstraps (tests/report/test_aggregate.py
    checks it equals rliable's exactly).
    """
    a = np.ravel(scores)
    cut = int(0.25 * len(a))
    return np.mean(np.partition(a, (cut, len(a) - cut - 1))[cut : len(a) - cut], axis=0)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.float64:
    """P(X > Y) averaged over tasks as rliable computes it, bit for bit, without scipy.

    Per task it is the Mann-Whitney U of ``x`` over its nx * ny pairs, U counting every pair
    with x > y once and every tie half (rliable computes U from mid-ranks, equal in float64
    since both are sums of halves); a task whose two columns are equal counts 0.5, as in
    rliable.  Only the statistic is computed, not scipy's p-value nobody reads.
    """
    nx, ny = x.shape[0], y.shape[0]
    a, b = x[:, None, :], y[None, :, :]
    u = np.count_nonzero(a > b, axis=(0, 1)) + 0.5 * np.count_nonzero(a == b, axis=(0, 1))
    p = u / (nx * ny)
    if nx == ny:
        p[(x == y).all(axis=0)] = 0.5
    return np.mean(p)


def _aggregate(x: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_mean(x), metrics.aggregate_median(x),
                     iqm(x), metrics.aggregate_optimality_gap(x)])  # fmt: skip


def aggregate_table(sc: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Per block, algorithm and level: run and task counts, each metric with its 95% CI."""
    rows = []
    for (block, algo, lev), g in sc.groupby(["block", "algo", "level"], sort=False):
        x, tasks = matrix(g)
        row: dict[str, Any] = {"block": block, "level": lev, "algo": algo,
                               "tasks": len(tasks), "runs_per_task": len(x)}  # fmt: skip
        if len(x) >= 2:
            point, ci = _intervals({algo: x}, _aggregate, seed)
            for i, m in enumerate(METRICS):
                row[m] = float(point[algo][i])
                row[f"{m} CI"] = f"[{ci[algo][0, i]:.3f}, {ci[algo][1, i]:.3f}]"
        elif len(x) == 1:
            for i, m in enumerate(METRICS):
                row[m] = float(_aggregate(x)[i])
                row[f"{m} CI"] = "one run per task: no interval"
        rows.append(row)
    return _ordered(pd.DataFrame(rows), "algo")


def _ordered(df: pd.DataFrame, last: str) -> pd.DataFrame:
    """Rows by block, then ``last``, then size level smallest -> largest."""
    if not len(df):
        return df
    rank = {b: i for i, b in enumerate(BLOCKS)}
    keys = df.assign(_b=df.block.map(rank), _l=df.level.map(LEVELS.index))
    return keys.sort_values(["_b", last, "_l"]).drop(columns=["_b", "_l"]).reset_index(drop=True)


def improvement_table(sc: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """P(GAIL > X) with its 95% CI, per block, level and other algorithm, on shared tasks."""
    rows = []
    for (block, lev), g in sc.groupby(["block", "level"], sort=False):
        for other in (a for a in sorted(g.algo.unique()) if a != "gail"):
            tasks = sorted(set(g[g.algo == "gail"].task) & set(g[g.algo == other].task))
            if not tasks:
                continue
            x, _ = matrix(g[g.algo == "gail"], tasks)
            y, _ = matrix(g[g.algo == other], tasks)
            n = min(len(x), len(y))
            row = {"block": block, "level": lev, "pair": f"GAIL > {other.upper()}",
                   "tasks": len(tasks), "runs_per_task": n}  # fmt: skip
            if n >= 2:
                pair = {"p": (x[:n], y[:n])}
                point, ci = _intervals(pair, probability_of_improvement, seed)
                lo, hi = np.ravel(ci["p"])[:2]
                row["P(improvement)"] = float(np.ravel(point["p"])[0])
                row["CI"] = f"[{lo:.3f}, {hi:.3f}]"
            elif n == 1:
                row["P(improvement)"] = float(probability_of_improvement(x[:1], y[:1]))
                row["CI"] = "one run per task: no interval"
            rows.append(row)
    return _ordered(pd.DataFrame(rows), "pair")


def aggregate_figure(sc: pd.DataFrame, plt: Any, seed: int = 0) -> Any | None:
    """rliable-style interval plots of IQM per level, and performance profiles, per block."""
    blocks = [b for b in BLOCKS if (sc.block == b).any()]
    if not blocks:
        return None
    fig, axes = plt.subplots(len(blocks), 2, figsize=(10, 3.2 * len(blocks)), squeeze=False)
    colors = {"bc": "tab:blue", "fem": "tab:orange", "gtal": "tab:green", "gail": "tab:red"}
    tau = np.linspace(-0.2, 1.2, 57)
    for row, block in zip(axes, blocks, strict=True):
        g = sc[sc.block == block]
        ax = row[0]
        levels = [lv for lv in LEVELS if (g.level == lv).any()]
        for j, algo in enumerate(a for a in colors if (g.algo == a).any()):
            for i, lev in enumerate(levels):
                x, _ = matrix(g[(g.algo == algo) & (g.level == lev)])
                if not len(x):
                    continue
                yv = i + 0.15 * (j - 1.5)
                est = float(_aggregate(x)[2])
                if len(x) >= 2:
                    _, ci = _intervals({algo: x}, lambda s: np.array([_aggregate(s)[2]]), seed)
                    ax.plot(ci[algo][:, 0], [yv, yv], color=colors[algo], lw=4, alpha=0.6)
                ax.plot([est], [yv], "|", color=colors[algo], ms=10,
                        label=algo.upper() if i == 0 else None)  # fmt: skip
        ax.set(yticks=range(len(levels)), yticklabels=levels, xlabel="IQM of scaled score",
               title=f"{block}: IQM with 95% CI (a tick alone: one run per task)")  # fmt: skip
        ax.legend(fontsize=7)
        ax = row[1]
        for algo, c in colors.items():
            sel = g[g.algo == algo]
            if not len(sel):
                continue
            ax.plot(
                tau, performance_profile(sel.score.to_numpy(), tau), color=c, label=algo.upper()
            )
        ax.set(xlabel="scaled score τ", ylabel="fraction of runs > τ",
               title=f"{block}: performance profile (all sizes)")  # fmt: skip
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def performance_profile(scores: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Fraction of ``scores`` above each threshold of ``tau``: rliable's score distribution.

    ``rly.create_performance_profile`` returns the same point estimates, but first runs a
    2,000-resample bootstrap of their intervals, which the figure does not draw: a third of
    a small report's time (tests/test_aggregate.py checks the two agree exactly).
    """
    return np.array([np.mean(scores > t) for t in tau])


def available() -> bool:
    """Whether ``rliable`` can be imported."""
    try:
        import rliable  # noqa: F401
    except ImportError:
        return False
    return True
