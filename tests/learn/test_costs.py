"""Cost learners: exact answers for GAIL's reward and loss, FEM's w, GTAL's index, phi's layout."""

import math

import numpy as np
import pytest
import torch

from imitate.learn.costs import (
    GAILCost,
    LinearCost,
    LinearFeatures,
    discriminator_loss,
    fem_weights,
    gail_reward,
    gtal_index,
)
from imitate.sim.rollout import Batch


def _batch(obs, acts):
    n = len(obs)
    return Batch(
        np.asarray(obs, np.float32),
        np.asarray(acts),
        np.zeros(n),
        np.arange(n),
        np.array([n]),
        np.array([True]),
        np.zeros((1, np.shape(obs)[1]), np.float32),
    )


def test_gail_reward_signs_and_values():
    s = torch.tensor([0.0, 2.0, -3.0], dtype=torch.float64)
    # Default: -log(1 - sigmoid(s)) = softplus(s) >= 0; iteration 0 (s = 0) gives log 2.
    np.testing.assert_allclose(gail_reward(s, False), [math.log(2), math.log1p(math.e**2),
                                                       math.log1p(math.e**-3)])  # fmt: skip
    # Success-terminated tasks: log sigmoid(s) <= 0; s = 0 gives -log 2.
    np.testing.assert_allclose(gail_reward(s, True), [-math.log(2), -math.log1p(math.e**-2),
                                                      -math.log1p(math.e**3)])  # fmt: skip
    assert (gail_reward(s, False) > 0).all() and (gail_reward(s, True) < 0).all()
    # More expert-like (higher logit) always means more reward, in both conventions.
    for favor in (False, True):
        r = gail_reward(torch.tensor([-1.0, 0.0, 1.0]), favor)
        assert r[0] < r[1] < r[2]


def test_discriminator_loss_by_hand():
    # Zero logits: each BCE is log 2, each Bernoulli entropy is log 2.
    z = torch.zeros(4)
    assert discriminator_loss(z, z, 0.001).item() == pytest.approx(2 * (1 - 0.001) * math.log(2))
    # A confident correct discriminator has a small loss; a wrong one a large loss.
    good = discriminator_loss(torch.full((3,), -8.0), torch.full((3,), 8.0), 0.0).item()
    bad = discriminator_loss(torch.full((3,), 8.0), torch.full((3,), -8.0), 0.0).item()
    assert good < 1e-3 and bad > 15


@pytest.mark.parametrize("discrete", [False, True])
def test_discriminator_loss_falls_on_fixed_batches(discrete):
    rng = np.random.default_rng(0)
    ex_obs = rng.standard_normal((200, 3)) + 1.0
    pol_obs = rng.standard_normal((200, 3)) - 1.0
    acts = rng.integers(0, 2, 200) if discrete else rng.standard_normal((200, 2))
    torch.manual_seed(0)
    cost = GAILCost(ex_obs, acts, 3, 2, discrete, False)
    batch = _batch(pol_obs, acts)
    losses = [cost.update(batch, np.random.default_rng(i))["disc_loss"] for i in range(20)]
    assert losses[-1] < 0.5 * losses[0]
    assert cost.reward(_batch(ex_obs, acts)).mean() > cost.reward(batch).mean()


def test_fem_weights_and_gtal_index_by_hand():
    mu_e, mu_pi = np.array([1.0, 2.0, 0.0]), np.array([4.0, -2.0, 0.0])
    np.testing.assert_allclose(fem_weights(mu_e, mu_pi), np.array([-3.0, 4.0, 0.0]) / 5.0)
    # mu_pi - mu_E = [3, -4, 0]: the basis feature whose policy mean falls most short is 1.
    assert gtal_index(mu_e, mu_pi) == 1


def test_feature_layout_continuous():
    ex_obs = np.array([[0.0, 2.0], [2.0, 4.0]])  # mean (1, 3), std (1, 1)
    ex_act = np.array([[1.0], [3.0]])  # mean 2, std 1
    feats = LinearFeatures(ex_obs, ex_act, discrete=False, n_actions=1)
    phi = feats(np.array([[3.0, 3.0]]), np.array([[0.0]]))
    z = np.array([2.0, 0.0, -2.0]) / (1 + 1e-6)
    np.testing.assert_allclose(phi[0], [*z, *(0.01 * z) ** 2, 1.0])  # 2 (Do + Da) + 1 = 7
    gtal = LinearFeatures(ex_obs, ex_act, discrete=False, n_actions=1, negated=True)
    np.testing.assert_allclose(gtal(np.array([[3.0, 3.0]]), np.array([[0.0]]))[0],
                               [*phi[0], *-phi[0]])  # fmt: skip


def test_feature_layout_discrete():
    ex_obs = np.array([[0.0, 2.0], [2.0, 4.0]])
    feats = LinearFeatures(ex_obs, np.array([0, 1]), discrete=True, n_actions=3)
    phi = feats(np.array([[3.0, 3.0], [1.0, 3.0]]), np.array([1, 2]))
    assert phi.shape == (2, 3 * 2 * 2 + 1)
    z = np.array([2.0, 0.0]) / (1 + 1e-6)
    block = [*z, *(0.01 * z) ** 2]
    np.testing.assert_allclose(phi[0], [0, 0, 0, 0, *block, 0, 0, 0, 0, 1.0])
    np.testing.assert_allclose(phi[1], [0] * 8 + [0, 0, 0, 0] + [1.0])  # s^ = 0 in block 2


@pytest.mark.parametrize("favor_zero", [False, True])
def test_linear_cost_rewards_are_one_signed_and_refit(favor_zero):
    rng = np.random.default_rng(0)
    ex_obs, ex_act = rng.standard_normal((50, 2)), rng.standard_normal((50, 1))
    for kind in ("fem", "gtal"):
        cost = LinearCost(kind, ex_obs, ex_act, False, 1, favor_zero, seed=0)
        batch = _batch(rng.standard_normal((40, 2)) + 2.0, rng.standard_normal((40, 1)))
        figures = cost.update(batch, rng)
        r = cost.reward(batch)
        assert (r <= 0).all() if favor_zero else (r >= 0).all()
        mu_pi = cost.features(batch.obs, batch.acts).mean(0)
        if kind == "fem":
            np.testing.assert_allclose(cost.w, fem_weights(cost.mu_expert, mu_pi))
            assert figures["fem_l2"] == pytest.approx(np.linalg.norm(cost.mu_expert - mu_pi))
        else:
            assert cost.widx == gtal_index(cost.mu_expert, mu_pi) and cost.dim == 14


def test_cost_state_round_trip():
    rng = np.random.default_rng(0)
    ex_obs, ex_act = rng.standard_normal((50, 2)), rng.integers(0, 2, 50)
    torch.manual_seed(0)
    a = GAILCost(ex_obs, ex_act, 2, 2, True, True)
    batch = _batch(rng.standard_normal((30, 2)), rng.integers(0, 2, 30))
    a.update(batch, np.random.default_rng(1))
    b = GAILCost(ex_obs, ex_act, 2, 2, True, True)
    b.load_state_dict(a.state_dict())
    np.testing.assert_array_equal(a.reward(batch), b.reward(batch))
    assert a.update(batch, np.random.default_rng(2)) == b.update(batch, np.random.default_rng(2))


@pytest.mark.parametrize("discrete", [False, True])
def test_discriminator_input_norm_starts_from_the_expert_pairs(discrete):
    rng = np.random.default_rng(0)
    ex_obs = rng.standard_normal((50, 3)) * 2 + 5
    ex_acts = rng.integers(0, 2, 50) if discrete else rng.standard_normal((50, 2)) - 3
    cost = GAILCost(ex_obs, ex_acts, 3, 2, discrete, False)
    x = ex_obs if discrete else np.concatenate([ex_obs, ex_acts], axis=1)
    assert cost.inputnorm.count.item() == 50  # protocol §4, imitate_mj.py:221
    np.testing.assert_allclose(cost.inputnorm.mean.numpy(), x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(cost.inputnorm.std.numpy(), x.std(0), rtol=1e-9)
