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


def scalers(t1: pd.DataFrame, paper: pd.DataFrame) -> dict[str, dict[str, tuple[float, float]]]:
    """Per task: (random, expert) means, ours and the paper's, for Figure 1's scaling."""
    p = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    out: dict[str, dict[str, tuple[float, float]]] = {"ours": {}, "paper": {}}
    for r in t1.itertuples():
        out["paper"][r.task] = (float(p[(r.task, "random")]), float(p[(r.task, "expert")]))
        if not np.isnan(r.random_mean):
            out["ours"][r.task] = (float(r.random_mean), float(r.expert_mean))
    return out


def budget_bounds(t1: pd.DataFrame) -> dict[str, tuple[float, float, float]]:
    """MuJoCo task -> (our random, paper random, paper expert), for the budget curves."""
    p = paper_results()
    p = p[p.source == "Table 1"].set_index(["task", "algo"])["mean"]
    return {r.task: (float(r.random_mean), float(p[(r.task, "random")]),
                     float(p[(r.task, "expert")]))
            for r in t1.itertuples()
            if TASKS[r.task].is_mujoco and not np.isnan(r.random_mean)}  # fmt: skip


def with_scaled(t3: pd.DataFrame, t1: pd.DataFrame) -> pd.DataFrame:
    """``t3`` with ``scaled`` and ``paper_scaled``: each mean on the paper's Table 1 scale.

    ``scaled`` is the band rule's score, (ours - our random) / (paper expert - paper
    random), the budget curves' scale; ``paper_scaled`` is the paper's cell, (paper - paper
    random) / the same span.  A task whose random policy we have not scored is scaled from the
    paper's random.
    """
    paper = paper_results()
    paper = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    ours_random = t1.set_index("task")["random_mean"]
    p_random = t3.task.map(lambda t: paper[(t, "random")])
    span = t3.task.map(lambda t: paper[(t, "expert")]) - p_random
    r = t3.task.map(ours_random).fillna(p_random)
    return t3.assign(scaled=(t3["mean"] - r) / span, paper_scaled=(t3.paper_mean - p_random) / span)
