"""Budget curves: what a user with less compute can expect, from ``progress.csv``.

Every 25 iterations a TRPO imitation run scores its deterministic policy on 10 episodes
(``expert.budget_eval``).  Here those rows become a long table, a summary of the scaled score
at 20%, 50% and 100% of the budget, and a figure of scaled return against env steps.  Scaled
means (return - our random) / (paper expert - paper random), Table 1's figures.  No torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.paper import to_table3

FRACTIONS = (0.2, 0.5, 1.0)
"""Shares of the budget the summary reports."""
COLUMNS = ["task", "algo", "causal_entropy", "trajectories", "seed", "iteration", "env_steps",
           "eval_mean"]  # fmt: skip


def budget_curves(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per budget evaluation of every TRPO run in ``runs`` (the report's run table)."""
    rows = []
    for r in runs[runs.algo != "bc"].itertuples():
        try:
            p = pd.read_csv(Path(r.path) / "progress.csv")
        except (OSError, ValueError, pd.errors.ParserError):
            continue
        if not {"budget_eval_mean", "iter", "env_steps"} <= set(p.columns):
            continue  # a run made before budget curves (or a progress.csv missing a column)
        p = p[p.budget_eval_mean.notna()]
        for q in p.itertuples():
            rows.append({"task": r.task, "algo": r.algo, "causal_entropy": r.causal_entropy,
                         "trajectories": r.trajectories, "seed": r.seed,
                         "iteration": int(q.iter) + 1, "env_steps": int(q.env_steps),
                         "eval_mean": float(q.budget_eval_mean)})  # fmt: skip
    return pd.DataFrame(rows, columns=COLUMNS)


def budget_table(curves: pd.DataFrame, bounds: dict[str, tuple[float, float]]) -> pd.DataFrame:
    """Per task, algorithm and weight: mean scaled score at 20%, 50% and 100% of the budget.

    ``bounds``: task -> Table 3's (zero, span) (``budget_bounds``).  A run contributes its last
    evaluation at or before each share of its iterations; the cell is the mean over its runs.
    """
    rows = []
    keys = ["task", "algo", "causal_entropy"]
    for (task, algo, lam), g in curves[curves.task.isin(list(bounds))].groupby(keys):
        # λ as written (1e-3 is "0.001", not a 2-decimal "0.00")
        row: dict[str, Any] = {"task": task, "algo": algo, "causal_entropy": f"{lam:g}",
                               "runs": g.groupby(["trajectories", "seed"]).ngroups}  # fmt: skip
        for f in FRACTIONS:
            picks = []
            for _, run in g.groupby(["trajectories", "seed"]):
                last = run.iteration.max()
                at = run[run.iteration <= f * last + 1e-9]
                if len(at):
                    picks.append(at.sort_values("iteration").eval_mean.iloc[-1])
            row[f"scaled at {f:.0%}"] = (round(float(np.mean(to_table3(picks, bounds[task]))), 3)
                                         if picks else "not run")  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def budget_figure(
    curves: pd.DataFrame, bounds: dict[str, tuple[float, float]], plt: Any
) -> Any | None:
    """Scaled return against env steps, a panel per task, a line per algorithm (None: no data)."""
    tasks = [t for t in bounds if (curves.task == t).any()]
    if not tasks:
        return None
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.4 * len(tasks), 3), squeeze=False)
    from imitate.registry.algorithms import color, display

    styles = ("-", "--", ":", "-.")
    for ax, task in zip(axes[0], tasks, strict=True):
        sel = curves[curves.task == task]
        low = -0.2
        for (algo, lam), g in sel.groupby(["algo", "causal_entropy"]):
            m = g.groupby("iteration").agg(env=("env_steps", "mean"), mean=("eval_mean", "mean"))
            n = g.groupby(["trajectories", "seed"]).ngroups
            lams = sorted(sel[sel.algo == algo].causal_entropy.unique())
            # an algorithm keeps Figure 1's colour; its λ variants differ by line style
            label = display(algo) + (f" λ={lam:g}" if len(lams) > 1 else "") + f" ({n} runs)"
            y = to_table3(m["mean"], bounds[task])
            ax.plot(m.env, y, styles[lams.index(lam) % len(styles)], lw=1, label=label,
                    color=color(algo))  # fmt: skip
            low = float(np.nanmin([low, *np.asarray(y, dtype=float).tolist()]))
        ax.axhline(1.0, color="grey", lw=0.5, ls="--")
        ax.set(title=task, xlabel="env steps", ylim=(min(-0.2, low - 0.1), 1.3))
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("scaled as Table 3 (0 random, 1 the paper's expert)")
    return fig
