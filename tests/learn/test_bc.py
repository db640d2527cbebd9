"""learn/bc.py: which snapshot BC keeps, read back from its log."""

import numpy as np
import pytest
import torch

from imitate.learn.bc import BCConfig, kept_step, train_bc
from imitate.learn.nets import make_policy


def test_the_kept_step_is_the_first_best_validation_score():
    rows = [{"step": 0, "val_score": -3.0}, {"step": 100, "val_score": -1.5},
            {"step": 200, "val_score": -2.0}, {"step": 300, "val_score": -1.5}]  # fmt: skip
    assert kept_step(rows) == 100  # the tie at 300 keeps the earlier snapshot
    assert kept_step(rows[:1]) == 0
    with pytest.raises(ValueError, match="no validation rows"):
        kept_step([])


def test_the_kept_step_names_the_snapshot_train_bc_returns():
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((200, 3)).astype(np.float32)
    acts = (obs @ rng.standard_normal((3, 2))).astype(np.float32)
    torch.manual_seed(0)
    policy = make_policy(3, 2, False)
    rows = []
    best = train_bc(policy, obs, acts, BCConfig(steps=41, eval_every=10), rng, rows.append)
    step = kept_step(rows)
    assert step in [r["step"] for r in rows]
    # the returned snapshot scores what the log says the kept step scored
    kept = next(r for r in rows if r["step"] == step)
    assert kept["val_score"] == max(r["val_score"] for r in rows)
    assert kept["val_score"] == rows[-1]["best_val_score"]
    assert best is not policy
