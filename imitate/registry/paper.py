"""The paper's numbers in one place: Tables 1 and 3 of the appendix, cell bands, scalings.

Transcribed from the camera-ready appendix into ``imitate/registry/paper_results.csv``
(package data).
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pandas as pd

from imitate.registry.tasks import TASKS

CLASSIC = ("cartpole", "acrobot", "mountaincar")


LOCOMOTION = ("halfcheetah", "hopper", "walker", "ant", "humanoid")


def paper_results() -> pd.DataFrame:
    """The paper's Tables 1 and 3, transcribed from the camera-ready appendix."""
    with resources.files("imitate.registry").joinpath("paper_results.csv").open() as f:
        return pd.read_csv(f, dtype={"trajectories": "Int64"})


def paper_cells() -> pd.DataFrame:
    """The paper's Table 3 cells, each with the band a reproduction should land in.

    The band: the paper's mean +/- 2 std, or +/- 5% of the paper's expert-minus-random range
    (Table 1), whichever is wider.
    """
    paper = paper_results()
    t1 = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    paper = paper[paper.source == "Table 3"].copy()
    paper["band"] = [max(2 * (p.std if pd.notna(p.std) else 0.0),
                         0.05 * abs(t1[(p.task, "expert")] - t1[(p.task, "random")]))
                     for p in paper.itertuples()]  # fmt: skip
    return paper


def table3_scale(t1: pd.DataFrame) -> dict[str, tuple[float, float]]:
    """Task -> (zero, span) of Table 3's scale: (return - zero) / span (protocol §7).

    ``zero`` is our random policy's mean (``t1``'s ``random_mean``), or the paper's where we
    have not scored one; ``span`` is the paper's expert minus the paper's random (Table 1).  The
    band rule, Figure 1, the budget curves and the aggregates all scale with this one rule.
    """
    p = paper_results()
    p = p[p.source == "Table 1"].set_index(["task", "algo"])["mean"]
    ours = t1.set_index("task")["random_mean"]
    out = {}
    for task in TASKS:
        if (task, "random") not in p.index:
            continue
        p_random = float(p[(task, "random")])
        zero = float(ours[task]) if task in ours.index and not np.isnan(ours[task]) else p_random
        out[task] = (zero, float(p[(task, "expert")]) - p_random)
    return out


def paper_scale(task: str) -> tuple[float, float]:
    """(zero, span) that puts the paper's own numbers on Table 3's scale: its random at 0."""
    p = paper_results()
    p = p[p.source == "Table 1"].set_index(["task", "algo"])["mean"]
    p_random = float(p[(task, "random")])
    return p_random, float(p[(task, "expert")]) - p_random


def to_table3(x: np.ndarray | float, scale: tuple[float, float]) -> np.ndarray:
    """Returns on Table 3's scale: (x - zero) / span."""
    zero, span = scale
    return (np.asarray(x, dtype=float) - zero) / span


def budget_bounds(t1: pd.DataFrame) -> dict[str, tuple[float, float]]:
    """MuJoCo task -> Table 3's (zero, span), for the tasks whose random policy we scored."""
    scored = set(t1.task[~t1.random_mean.isna()])
    return {t: s for t, s in table3_scale(t1).items() if TASKS[t].is_mujoco and t in scored}


def with_scaled(t3: pd.DataFrame, t1: pd.DataFrame) -> pd.DataFrame:
    """``t3`` with ``scaled`` and ``paper_scaled``: each mean on Table 3's scale.

    ``scaled`` is the band rule's score, ``to_table3`` of our mean (``table3_scale``);
    ``paper_scaled`` is the paper's cell on the same span, from the paper's random.
    """
    scale = table3_scale(t1)
    zero = t3.task.map(lambda t: scale[t][0])
    span = t3.task.map(lambda t: scale[t][1])
    p_random = t3.task.map({t: paper_scale(t)[0] for t in set(t3.task)})
    paper_scaled = (t3.paper_mean - p_random) / span
    return t3.assign(scaled=(t3["mean"] - zero) / span, paper_scaled=paper_scaled)
