"""Exact answers for the maths of TRPO (protocol §3)."""

import math

import numpy as np
import pytest
import torch

from imitate.learn.nets import (
    CategoricalPolicy,
    GaussianPolicy,
    Standardizer,
    ValueNet,
    make_policy,
)
from imitate.learn.trpo import (
    advantages_and_targets,
    bootstrap_values,
    conjugate_gradient,
    discounted_returns,
    fisher_vector_product,
    gae,
    line_search,
    trpo_step,
)
from imitate.registry.config import TRPOConfig
from imitate.sim.rollout import Batch


def test_cg_solves_spd_system_exactly():
    rng = np.random.default_rng(1)
    m = rng.standard_normal((6, 6))
    a = torch.tensor(m @ m.T + 6 * np.eye(6))
    b = torch.tensor(rng.standard_normal(6))
    x = conjugate_gradient(lambda v: a @ v, b, iters=10)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(a.numpy(), b.numpy()), rtol=1e-9)


def test_cg_respects_iteration_cap():
    # One CG iteration from 0 is the steepest-descent step alpha b, alpha = b.b / b.A.b.
    a = torch.diag(torch.tensor([1.0, 10.0], dtype=torch.float64))
    b = torch.tensor([1.0, 1.0], dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=1)
    np.testing.assert_allclose(x.numpy(), [2 / 11, 2 / 11])


def _gaussian_with_params(rng):
    pol = GaussianPolicy(obs_dim=2, act_dim=1, hidden=()).double()
    with torch.no_grad():
        pol.net[0].weight.copy_(torch.tensor(rng.standard_normal((1, 2))))
        pol.net[0].bias.copy_(torch.tensor(rng.standard_normal(1)))
        pol.log_std.fill_(0.3)
    return pol


def test_fisher_vector_product_equals_explicit_gaussian_fisher(rng):
    pol = _gaussian_with_params(rng)
    obs = torch.tensor(rng.standard_normal((7, 2)))
    with torch.no_grad():
        old = pol.dist_params(obs)
    params = list(pol.parameters())  # own parameter first: [log_std (1), W (1x2), b (1)]
    fvp = fisher_vector_product(pol.kl(old, pol.dist_params(obs)).mean(), params)
    # Explicit Fisher of N(w.x + b, sigma^2) in (w1, w2, b, log_std): E[z z^T] / sigma^2 with
    # z = [x, 1] for the mean block, 2 for the log-std (per action dimension), no cross terms.
    z = torch.cat([obs, torch.ones(7, 1, dtype=torch.float64)], dim=1)
    fisher = torch.zeros(4, 4, dtype=torch.float64)
    fisher[0, 0] = 2.0
    fisher[1:, 1:] = z.T @ z / 7 / math.exp(0.6)
    for _ in range(3):
        v = torch.tensor(rng.standard_normal(4))
        np.testing.assert_allclose(fvp(v).numpy(), (fisher @ v).numpy(), rtol=1e-10)


def test_fisher_vector_product_equals_explicit_categorical_fisher(rng):
    pol = CategoricalPolicy(obs_dim=2, n_actions=3, hidden=()).double()
    with torch.no_grad():
        pol.net[0].weight.copy_(torch.tensor(rng.standard_normal((3, 2))))
        pol.net[0].bias.copy_(torch.tensor(rng.standard_normal(3)))
    obs = torch.tensor(rng.standard_normal((5, 2)))
    with torch.no_grad():
        old = pol.dist_params(obs)
    params = list(pol.parameters())  # W (3x2) row-major, then b (3)
    fvp = fisher_vector_product(pol.kl(old, pol.dist_params(obs)).mean(), params)
    fisher = torch.zeros(9, 9, dtype=torch.float64)
    for x, logp in zip(obs, old, strict=True):
        p = logp.exp()
        cov = torch.diag(p) - torch.outer(p, p)  # d^2 KL / d logits^2
        jac = torch.zeros(3, 9, dtype=torch.float64)  # d logits / d params
        for k in range(3):
            jac[k, 2 * k : 2 * k + 2] = x
            jac[k, 6 + k] = 1.0
        fisher += jac.T @ cov @ jac / len(obs)
    v = torch.tensor(rng.standard_normal(9))
    np.testing.assert_allclose(fvp(v).numpy(), (fisher @ v).numpy(), rtol=1e-10)


def test_gae_terminated_episode_by_hand():
    r = np.array([1.0, 1.0, 1.0])
    v = np.array([0.5, 0.4, 0.3])
    # deltas 0.86, 0.87, 0.70; gamma lam = 0.72
    np.testing.assert_allclose(gae(r, v, 0.0, 0.9, 0.8), [1.84928, 1.374, 0.7])


def test_gae_truncated_episode_bootstraps_by_hand():
    r = np.array([1.0, 1.0, 1.0])
    v = np.array([0.5, 0.4, 0.3])
    # last delta 1 + 0.9 * 0.2 - 0.3 = 0.88
    np.testing.assert_allclose(gae(r, v, 0.2, 0.9, 0.8), [1.942592, 1.5036, 0.88])


def test_discounted_returns_by_hand():
    np.testing.assert_allclose(
        discounted_returns(np.array([1.0, 2.0, 3.0]), 0.0, 0.5), [2.75, 3.5, 3]
    )
    np.testing.assert_allclose(discounted_returns(np.array([1.0]), 4.0, 0.5), [3.0])


def _two_traj_batch():
    return Batch(
        obs=np.zeros((5, 1), np.float32),
        acts=np.zeros((5, 1)),
        rewards=np.ones(5),
        time=np.array([0, 1, 0, 1, 2]),
        lengths=np.array([2, 3]),
        terminated=np.array([True, False]),
        final_obs=np.zeros((2, 1), np.float32),
    )


def test_cap_is_terminal_by_default_and_bootstraps_when_asked():
    batch = _two_traj_batch()
    value = ValueNet(1, hidden=())
    with torch.no_grad():
        value.net[0].bias.fill_(2.0)  # V = 2 everywhere (target norm is the identity)
    cfg = TRPOConfig(gamma=0.5, lam=1.0)
    values, last = bootstrap_values(batch, value, 10, cfg)
    np.testing.assert_allclose(last, [0.0, 0.0])
    _, targets = advantages_and_targets(batch, batch.rewards, values, last, cfg)
    np.testing.assert_allclose(targets, [1.5, 1.0, 1.75, 1.5, 1.0], rtol=1e-5)
    cfg_boot = TRPOConfig(gamma=0.5, lam=1.0, bootstrap_truncation=True)
    values, last = bootstrap_values(batch, value, 10, cfg_boot)
    np.testing.assert_allclose(last, [0.0, 2.0], rtol=1e-5)  # only the truncated one
    _, targets = advantages_and_targets(batch, batch.rewards, values, last, cfg_boot)
    # Terminated trajectory unchanged; truncated one gets 0.5^(3-t) x V(final) = 2 x 0.5^(3-t).
    np.testing.assert_allclose(targets, [1.5, 1.0, 2.0, 2.0, 2.0], rtol=1e-5)


def test_batched_recursions_equal_the_per_trajectory_functions(rng):
    lengths = np.array([7, 1, 12, 4])
    n = lengths.sum()
    batch = Batch(np.zeros((n, 1), np.float32), np.zeros((n, 1)), rng.standard_normal(n),
                  np.concatenate([np.arange(k) for k in lengths]), lengths,
                  np.array([True, False, False, True]), np.zeros((4, 1), np.float32))  # fmt: skip
    values, last = rng.standard_normal(n), np.array([0.0, 0.7, -1.2, 0.0])
    cfg = TRPOConfig(gamma=0.9, lam=0.8)
    adv, ret = advantages_and_targets(batch, batch.rewards, values, last, cfg)
    for s, k, lv in zip(batch.starts, lengths, last, strict=True):
        sl = slice(s, s + k)
        np.testing.assert_array_equal(adv[sl], gae(batch.rewards[sl], values[sl], lv, 0.9, 0.8))
        np.testing.assert_array_equal(ret[sl], discounted_returns(batch.rewards[sl], lv, 0.9))


def test_line_search_backtracks_to_armijo_point():
    f = lambda x: -float((x - 1.0) ** 2)  # noqa: E731
    x0 = torch.tensor(0.0)
    # g = 2 at 0; full step 4 -> predicted improvement 8.  t=1: x=4 (-8), t=.5: x=2 (0 < .4),
    # t=.25: x=1 (+1 >= .2) accepted.
    x, t = line_search(f, x0, f(x0), torch.tensor(4.0), 8.0)
    assert t == 0.25 and float(x) == 1.0


def test_line_search_refuses_steps_beyond_the_kl_wall():
    def f(x):  # the objective counts as -inf beyond the wall at x = 0.5
        return -math.inf if float(x) > 0.5 else -float((x - 1.0) ** 2)

    x, t = line_search(f, torch.tensor(0.0), -1.0, torch.tensor(4.0), 8.0)
    assert t == 0.125 and float(x) == 0.5
    x, t = line_search(lambda x: -math.inf, torch.tensor(0.0), -1.0, torch.tensor(4.0), 8.0)
    assert t == 0.0 and float(x) == 0.0


def test_trpo_step_stays_inside_trust_region(rng):
    pol = GaussianPolicy(3, 2, hidden=(8,))
    obs = rng.standard_normal((400, 3)).astype(np.float32)
    acts = rng.standard_normal((400, 2))
    batch = Batch(
        obs,
        acts,
        np.zeros(400),
        np.arange(400),
        np.array([400]),
        np.array([True]),
        np.zeros((1, 3), np.float32),
    )
    adv = (acts[:, 0] > 0).astype(float) * 100.0  # a huge signal: the raw step would overshoot
    cfg = TRPOConfig(max_kl=0.01)
    stats = trpo_step(pol, batch, (adv - adv.mean()) / adv.std(), cfg, rng)
    assert 0 < stats["kl"] <= 2 * cfg.max_kl
    assert stats["surr_gain"] > 0 and stats["step_frac"] > 0


def test_standardizer_matches_numpy(rng):
    a, b = rng.standard_normal((50, 3)) * 3 + 1, rng.standard_normal((20, 3)) - 2
    norm = Standardizer(3)
    norm.update(a)
    norm.update(b)
    both = np.concatenate([a, b])
    np.testing.assert_allclose(norm.mean.numpy(), both.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.std.numpy(), both.std(0), rtol=1e-10)
    out = norm(torch.tensor(both, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(out, (both - both.mean(0)) / (both.std(0) + 1e-6), atol=1e-5)


@pytest.mark.parametrize("discrete", [False, True])
def test_numpy_actor_matches_torch_forward(rng, discrete):
    pol = CategoricalPolicy(4, 3) if discrete else GaussianPolicy(4, 3)
    for p in pol.net.parameters():
        torch.nn.init.normal_(p)
    pol.obsnorm.update(rng.standard_normal((30, 4)))
    obs = rng.standard_normal((9, 4)).astype(np.float32)
    out = pol.actor(deterministic=True)(obs, rng)
    with torch.no_grad():
        params = pol.dist_params(torch.tensor(obs)).numpy()
    if discrete:
        np.testing.assert_array_equal(out, params.argmax(-1))
    else:
        np.testing.assert_allclose(out, params[:, :3], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("nonlin", ["tanh", "lrelu"])
@pytest.mark.parametrize("discrete", [False, True])
def test_closed_form_fisher_product_equals_autograd_hessian(rng, discrete, nonlin):
    torch.manual_seed(0)
    pol = make_policy(3, 2, discrete, hidden=(5, 4), nonlin=nonlin).double()
    with torch.no_grad():  # non-trivial output layer, log-std and obs-norm
        for p in pol.parameters():
            p.copy_(torch.tensor(rng.standard_normal(p.shape)))
    pol.obsnorm.update(rng.standard_normal((20, 3)) * 3 + 1)
    obs = torch.tensor(rng.standard_normal((11, 3)))
    with torch.no_grad():
        old = pol.dist_params(obs)
    params = list(pol.parameters())
    reference = fisher_vector_product(pol.kl(old, pol.dist_params(obs)).mean(), params)
    closed = pol.fisher_product(obs, old)
    for _ in range(3):
        v = torch.tensor(rng.standard_normal(sum(p.numel() for p in params)))
        np.testing.assert_allclose(closed(v).numpy(), reference(v).numpy(), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("nonlin", ["tanh", "lrelu"])
def test_closed_form_value_change_product_equals_autograd_hessian(rng, nonlin):
    torch.manual_seed(0)
    value = ValueNet(3, hidden=(6, 5), nonlin=nonlin).double()
    with torch.no_grad():
        for p in value.net.parameters():
            p.copy_(torch.tensor(rng.standard_normal(p.shape)))
    obs = torch.tensor(rng.standard_normal((9, 3)))
    tf = torch.tensor(rng.uniform(0, 1, 9))
    with torch.no_grad():
        now = value(obs, tf)
    params = list(value.net.parameters())
    reference = fisher_vector_product(((value(obs, tf) - now) ** 2).mean(), params)
    closed = value.change_product(obs, tf)
    for _ in range(3):
        v = torch.tensor(rng.standard_normal(sum(p.numel() for p in params)))
        np.testing.assert_allclose(closed(v).numpy(), reference(v).numpy(), rtol=1e-9, atol=1e-12)


def test_closed_form_fisher_matches_the_explicit_gaussian_fisher(rng):
    pol = _gaussian_with_params(rng)
    obs = torch.tensor(rng.standard_normal((7, 2)))
    with torch.no_grad():
        old = pol.dist_params(obs)
    z = torch.cat([obs, torch.ones(7, 1, dtype=torch.float64)], dim=1)
    fisher = torch.zeros(4, 4, dtype=torch.float64)
    fisher[0, 0] = 2.0
    fisher[1:, 1:] = z.T @ z / 7 / math.exp(0.6)
    v = torch.tensor(rng.standard_normal(4))
    np.testing.assert_allclose(
        pol.fisher_product(obs, old)(v).numpy(), (fisher @ v).numpy(), rtol=1e-10
    )
