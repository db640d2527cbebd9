"""Table 3's one scale: (return - our random) / (paper expert - paper random), everywhere."""

import numpy as np
import pandas as pd
import pytest

from imitate.registry.paper import (
    budget_bounds,
    paper_cells,
    paper_scale,
    table3_scale,
    to_table3,
    with_scaled,
)

# our random policy scored on Hopper (19.24) and CartPole, not on the others
T1 = pd.DataFrame({"task": ["hopper", "cartpole", "ant"], "random_mean": [19.24, 20.0, np.nan]})


def test_the_scale_by_hand():
    scale = table3_scale(T1)
    # Hopper in the paper's Table 1: random 14.47, expert 3571.38
    assert scale["hopper"] == (19.24, 3571.38 - 14.47)
    assert scale["cartpole"][0] == 20.0
    # unscored: the paper's random is the zero
    assert scale["ant"][0] == paper_scale("ant")[0]
    assert scale["walker"] == paper_scale("walker")
    assert to_table3(19.24, scale["hopper"]) == 0.0
    assert to_table3(19.24 + 3556.91, scale["hopper"]) == pytest.approx(1.0)
    assert to_table3([0.0, 1.0], (0.0, 4.0)).tolist() == [0.0, 0.25]


def test_budget_bounds_keep_the_scored_mujoco_tasks_only():
    assert budget_bounds(T1) == {"hopper": table3_scale(T1)["hopper"]}


def test_every_table3_cell_is_scaled_by_the_same_rule():
    cells = paper_cells()
    t3 = cells.assign(mean=cells["mean"] + 10.0, paper_mean=cells["mean"])
    out = with_scaled(t3, T1)
    scale = table3_scale(T1)
    for r in out.itertuples():
        assert r.scaled == to_table3(r.mean, scale[r.task])
        assert r.paper_scaled == to_table3(r.paper_mean, paper_scale(r.task))
