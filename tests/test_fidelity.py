"""the four places where we differed from the code that made the paper's numbers."""

import csv
import json

import numpy as np
import pytest
import torch

from imitate.learn.bc import split
from imitate.learn.costs import LinearCost
from imitate.registry.tasks import ALGO_VERSIONS, TASKS
from imitate.sim.rollout import Batch, sample_as_pool
from imitate.stages import imitation

CARTPOLE = TASKS["cartpole"]


class ScriptedEnv:
    """An env whose episodes last the next length of a shared script, in reset order."""

    def __init__(self, script: list[int]):
        self.script, self.t, self.length, self.id = script, 0, 0, -1

    def reset(self, seed=None):
        self.id, self.length = self.script.pop(0)
        self.t = 0
        return np.full(4, self.id, np.float32), {}

    def step(self, action):
        self.t += 1
        # reward = episode id, so the test can tell which episode each stored trajectory is
        return np.full(4, self.id, np.float32), float(self.id), self.t >= self.length, False, {}


def _pool(lengths, n, workers, order):
    script = list(enumerate(lengths))

    def actor(obs, rng):
        return np.zeros(len(obs), np.int64)

    return sample_as_pool(CARTPOLE, actor, 0, n, workers, order, lambda task: ScriptedEnv(script))


def _ids(batch: Batch) -> list[int]:
    return [int(batch.rewards[s]) for s in batch.starts]


def test_pool_stores_n_plus_w_minus_1_in_finishing_order():
    # GIVEN W = 3 and episodes (in start order) of lengths 5, 2, 4, 1, 3, 6 and a quota n = 4:
    # episodes 0-2 start together; 1 ends at step 2 and 3 starts, ends at 3, 4 starts; 2 ends at
    # 4 and 5 starts; 0 ends at 5, the 4th finish, so nothing more starts; 4 ends at 6, 5 at 10.
    batch = _pool([5, 2, 4, 1, 3, 6, 99], n=4, workers=3, order="finish")
    assert _ids(batch) == [1, 3, 2, 0, 4, 5]  # n + W - 1 = 6, as they finished
    assert batch.lengths.tolist() == [2, 1, 4, 5, 3, 6]


def test_pool_ties_are_broken_by_start_order():
    # Episodes 1 and 0 both end at step 3 (0 started first); then 2 and 3 end at step 4.
    batch = _pool([3, 3, 1, 1, 9], n=3, workers=2, order="finish")
    assert _ids(batch) == [0, 1, 2, 3]


def test_order_start_keeps_exactly_n_in_start_order():
    # THEN trajectory i is the i-th episode started, whatever its length.
    batch = _pool([5, 2, 4, 1, 3, 6, 99], n=4, workers=3, order="start")
    assert _ids(batch) == [0, 1, 2, 3]
    assert batch.lengths.tolist() == [5, 2, 4, 1]


def test_pool_bad_options():
    with pytest.raises(ValueError, match="unknown order"):
        _pool([1], 1, 1, "random")
    with pytest.raises(ValueError, match="positive"):
        _pool([1], 0, 1, "finish")


def _batch(obs, acts):
    n = len(obs)
    return Batch(obs, acts, np.zeros(n), np.arange(n), np.array([n]), np.array([True]),
                 obs[-1:].astype(np.float32))  # fmt: skip


@pytest.mark.parametrize("favor_zero", [False, True])
def test_linear_cost_bound_starts_at_zero(favor_zero):
    rng = np.random.default_rng(0)
    ex_obs, ex_act = rng.standard_normal((50, 2)), rng.standard_normal((50, 1))
    cost = LinearCost("fem", ex_obs, ex_act, False, 1, favor_zero, seed=0)
    batch = _batch(rng.standard_normal((40, 2)), rng.standard_normal((40, 1)))
    # GIVEN w on the constant feature alone, the raw reward of every pair is +-1 / D_phi:
    # one-signed on the side that Ho's bound (0) leaves unshifted.
    sign = -1.0 if favor_zero else 1.0
    cost.w = np.zeros(cost.dim)
    cost.w[-1] = sign
    r = cost.reward(batch)
    np.testing.assert_array_equal(r, np.full(40, sign / cost.dim))  # unshifted: bound is 0
    assert cost.bound == 0.0
    # WHEN a batch crosses zero, THEN the bound follows it: min(0, r.min()) / max(0, r.max()).
    cost.w[-1] = -sign
    r = cost.reward(batch)
    assert cost.bound == pytest.approx(-sign / cost.dim)
    np.testing.assert_allclose(r, 0.0, atol=1e-15)


def test_linear_cost_resumes_an_old_checkpoint_without_bound():
    rng = np.random.default_rng(0)
    cost = LinearCost("gtal", rng.standard_normal((9, 2)), rng.standard_normal((9, 1)), False, 1,
                      False, seed=0)  # fmt: skip
    cost.load_state_dict({"w": torch.zeros(cost.dim), "widx": 3, "bound": None})
    assert cost.bound == 0.0 and cost.widx == 3


@pytest.mark.parametrize("n, train", [(14, 9), (20, 14), (200, 140)])
def test_bc_split_is_hos_floor(n, train):
    # Ho: num_train = int(0.7 * n); rounding gave 10 for n = 14.
    tr, va = split(n, 0.7, np.random.default_rng(0))
    assert (len(tr), len(va)) == (train, n - train)
    assert sorted(np.concatenate([tr, va]).tolist()) == list(range(n))


def test_value_obsnorm_starts_from_the_expert_pairs(cartpole_results, monkeypatch):
    # GIVEN a GAIL run on 4 trajectories, WHEN its TRPO loop starts, THEN the value net's
    # obs-norm already holds every expert pair (Ho's vf.update_obsnorm), as the policy's does.
    seen = {}

    def capture(state, sampler, cfg, seed, log, length_hint=0.0, time_horizon=None):
        seen["value"] = state.value.obsnorm.count.item()
        seen["policy"] = state.policy.obsnorm.count.item()
        return state

    monkeypatch.setattr("imitate.stages.harness.train", capture)
    imitation.run(CARTPOLE, "gail", 4, 0, cartpole_results, iterations=1, batch_size=200)
    pairs = len(imitation.load_demos(cartpole_results, CARTPOLE, 4).obs)
    assert seen == {"value": pairs, "policy": pairs}


def test_runs_record_their_algorithm_version(cartpole_results):
    imitation.run(CARTPOLE, "fem", 1, 0, cartpole_results, iterations=1, batch_size=200)
    imitation.run(CARTPOLE, "bc", 1, 0, cartpole_results, iterations=5)
    for algo in ("fem", "bc"):
        out = imitation.run_dir(cartpole_results, "cartpole", algo, 1, 0, 0.0)
        assert json.loads((out / "config.json").read_text())["algo_version"] == ALGO_VERSIONS[algo]
        assert list(csv.DictReader((out / "progress.csv").open()))
