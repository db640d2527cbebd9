"""TRPO exactly as the paper's code ran it (protocol §2-3; Ho's ``policyopt/optim.py``).

The pieces are pure functions with exact tests: ``gae``, ``discounted_returns``,
``conjugate_gradient``, ``fisher_vector_product`` and ``line_search``.  ``trust_region_step``
combines them for both the policy (KL trust region) and the value function (the paper fits V by
one trust-region step on the MSE, with the mean squared change of its standardised predictions as
the constraint).  Its curvature products are the closed forms J^T M J of ``nets.py``, which equal
``fisher_vector_product``'s autograd Hessian at the old weights (tested) at a fraction of its
cost.  ``train`` is the one loop behind experts, FEM, GTAL and GAIL; only the cost
learner changes.  It does no I/O: a ``log`` callback receives every iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import torch

from imitate.learn.nets import Policy, ValueNet
from imitate.learn.trpo_math import (
    StepStats,
    conjugate_gradient,
    discounted_returns,
    fisher_vector_product,
    gae,
    line_search,
    trust_region_step,
)
from imitate.registry.config import TRPOConfig
from imitate.sim.rollout import Batch, SamplerProtocol

__all__ = [
    "CostLearner",
    "StepStats",
    "TrainState",
    "advantages_and_targets",
    "bootstrap_values",
    "conjugate_gradient",
    "discounted_returns",
    "fisher_vector_product",
    "fit_value",
    "gae",
    "line_search",
    "train",
    "trpo_step",
    "trust_region_step",
]


def trpo_step(
    policy: Policy, batch: Batch, advantages: np.ndarray, cfg: TRPOConfig, rng: np.random.Generator
) -> dict[str, float]:
    """The policy step: maximise mean(ratio x advantage) s.t. mean KL(old || new) <= max_kl."""
    obs = torch.as_tensor(batch.obs)
    acts = torch.as_tensor(batch.acts, dtype=torch.long if policy.discrete else torch.float32)
    adv = torch.as_tensor(advantages, dtype=torch.float32)
    sub = torch.as_tensor(rng.integers(0, len(obs), max(1, round(cfg.fvp_subsample * len(obs)))))
    at: dict[str, torch.Tensor] = {}  # "old": pi_old's rows, from the first (gradient) forward

    def evaluate() -> tuple[torch.Tensor, torch.Tensor]:
        new = policy.dist_params(obs)
        if "old" not in at:  # the first call is at theta_old: its forward is pi_old's
            at["old"] = new.detach()
            at["old_logp"] = policy.log_prob(at["old"], acts)
        at["current"] = new.detach()
        surrogate = (torch.exp(policy.log_prob(new, acts) - at["old_logp"]) * adv).mean()
        return surrogate, policy.kl(at["old"], new).mean()

    stats = trust_region_step(
        list(policy.parameters()),
        evaluate,
        lambda: policy.fisher_product(obs[sub], at["old"][sub]),
        cfg.max_kl,
        cfg.cg_damping,
        cfg,
    )
    final = at["current"] if stats.step_frac > 0 else at["old"]
    return {
        "kl": stats.constraint,
        "entropy": policy.entropy(final).mean().item(),
        "surr_gain": stats.improvement,
        "step_frac": stats.step_frac,
    }


def fit_value(
    value: ValueNet,
    obs: np.ndarray,
    time_frac: np.ndarray,
    targets: np.ndarray,
    cfg: TRPOConfig,
    rng: np.random.Generator,
) -> dict[str, float]:
    """One trust-region step of V on standardised targets (``rl.py:441-458``)."""
    value.obsnorm.update(obs)
    value.target_norm.update(targets.reshape(-1, 1))
    obs_t = torch.as_tensor(obs)
    tf = torch.as_tensor(time_frac, dtype=torch.float32)
    y = value.target_norm(torch.as_tensor(targets, dtype=torch.float32).reshape(-1, 1)).squeeze(-1)
    sub = torch.as_tensor(rng.integers(0, len(obs), max(1, round(cfg.fvp_subsample * len(obs)))))
    at: dict[str, torch.Tensor] = {}  # "old": predictions before the step (first forward)

    def evaluate() -> tuple[torch.Tensor, torch.Tensor]:
        pred = value(obs_t, tf)
        if "old" not in at:
            at["old"] = pred.detach()
        return -((pred - y) ** 2).mean(), ((pred - at["old"]) ** 2).mean()

    stats = trust_region_step(
        list(value.net.parameters()),
        evaluate,
        lambda: value.change_product(obs_t[sub], tf[sub]),
        cfg.vf_max_kl,
        cfg.vf_cg_damping,
        cfg,
    )
    mse_before = ((at["old"] - y) ** 2).mean().item()
    return {"vf_mse": mse_before, "vf_mse_after": mse_before - stats.improvement}


class CostLearner(Protocol):
    """What ``train`` needs from a cost learner (built in, ``costs``, or a plug-in).

    ``reward`` gives r = -c for every pair of the batch just sampled; after the policy step,
    ``update`` fits to that batch.  The batch has what adversarial methods need: ``obs``,
    ``acts``, ``next_obs`` (the observation after each pair), ``terminated`` per trajectory and,
    when the learner sets ``needs_log_prob = True``, ``policy_logp`` (log pi(a|s) of the policy
    that sampled it, as AIRL's discriminator wants).
    """

    name: str

    def reward(self, batch: Batch) -> np.ndarray:
        """Reward r = -c of every pair of ``batch``: (N,)."""
        ...

    def update(self, batch: Batch, rng: np.random.Generator) -> dict[str, float]:
        """Fit to this batch after the policy step; return figures for ``progress.csv``."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict``."""
        ...


@dataclass
class TrainState:
    """Everything a TRPO run carries from one iteration to the next (checkpointed whole)."""

    policy: Policy
    value: ValueNet
    cost: CostLearner
    iteration: int = 0
    env_steps: int = 0


def bootstrap_values(
    batch: Batch, value: ValueNet, task_horizon: int, cfg: TRPOConfig
) -> tuple[np.ndarray, np.ndarray]:
    """V at every pair (N,) and after each trajectory's last step (K,).

    The value after the last step is 0, as in the paper, unless ``cfg.bootstrap_truncation`` and
    the cap (not the env) ended the trajectory.
    """
    values = value.predict(batch.obs, batch.time / task_horizon)
    last = np.zeros(len(batch.lengths))
    if cfg.bootstrap_truncation:
        cut = ~batch.terminated
        if cut.any():
            last[cut] = value.predict(batch.final_obs[cut], batch.lengths[cut] / task_horizon)
    return values, last


def advantages_and_targets(
    batch: Batch, rewards: np.ndarray, values: np.ndarray, last: np.ndarray, cfg: TRPOConfig
) -> tuple[np.ndarray, np.ndarray]:
    """GAE advantages (N,) and discounted value targets (N,) for every trajectory of ``batch``.

    The same recursions as ``gae`` and ``discounted_returns``, run over all trajectories at
    once (padded to the longest), so the Python loop is over time steps, not pairs.
    """
    lengths, starts = batch.lengths, batch.starts
    t_max = int(lengths.max())
    cols = np.arange(t_max)
    valid = cols[None, :] < lengths[:, None]  # (K, T)
    idx = np.where(valid, starts[:, None] + cols[None, :], 0)
    rew, val = np.where(valid, rewards[idx], 0.0), np.where(valid, values[idx], 0.0)
    next_val = np.where(
        cols[None, :] + 1 < lengths[:, None], np.roll(val, -1, axis=1), last[:, None]
    )
    deltas = rew + cfg.gamma * next_val - val
    adv_pad, ret_pad = np.zeros_like(rew), np.zeros_like(rew)
    acc_a, acc_r, gl = np.zeros(len(lengths)), last.astype(np.float64), cfg.gamma * cfg.lam
    for t in range(t_max - 1, -1, -1):
        v = valid[:, t]
        acc_a = np.where(v, deltas[:, t] + gl * acc_a, 0.0)
        acc_r = np.where(v, rew[:, t] + cfg.gamma * acc_r, last)
        adv_pad[:, t], ret_pad[:, t] = acc_a, acc_r
    return adv_pad[valid], ret_pad[valid]


def train(
    state: TrainState,
    sampler: SamplerProtocol,
    cfg: TRPOConfig,
    seed: int,
    log: Callable[[TrainState, dict[str, float]], None],
    length_hint: float = 0.0,
    time_horizon: int | None = None,
) -> TrainState:
    """Run TRPO iterations ``state.iteration .. cfg.iterations - 1`` (protocol §4 order).

    Each iteration: sample with the stochastic policy; reward from the current cost learner
    (+ causal-entropy bonus); GAE with the current V; TRPO step; update the policy's obs-norm;
    update the cost learner; refit V on the new reward.  Every batch is seeded by
    (seed, iteration), so resuming from a checkpoint reproduces an uninterrupted run.
    ``length_hint``: the previous batch's mean episode length (0: none), which only sizes
    EnvPool's pool; each batch passes its own to the next.  ``time_horizon``: V's time input is
    t / it (``ValueFunc``'s ``time_scale``, the env's limit); default the sampler's episode cap.
    """
    policy, value, cost = state.policy, state.value, state.cost
    horizon = time_horizon or sampler.task.horizon
    if state.iteration == 0 and policy.obsnorm.count.item() == 0:
        # Experts: an extra batch only to initialise the obs-norm (protocol §8).
        init = sampler.sample(policy.actor(), seed=(seed, 0), min_steps=cfg.batch_size)
        policy.update_obsnorm(init.obs)
        state.env_steps += init.num_steps
    while state.iteration < cfg.iterations:
        it = state.iteration
        t0 = time.perf_counter()
        rng = np.random.default_rng([seed, 1, it])
        batch = sampler.sample(policy.actor(), seed=(seed, 2, it), min_steps=cfg.batch_size,
                               length_hint=length_hint or None)  # fmt: skip
        t1 = time.perf_counter()
        if getattr(cost, "needs_log_prob", False):  # only for learners that ask (AIRL-style)
            batch = replace(batch, policy_logp=_log_prob(policy, batch))
        rewards = cost.reward(batch)
        if cfg.causal_entropy > 0:  # bonus -lambda log pi(a|s), pre-update policy (protocol §3)
            rewards = rewards - cfg.causal_entropy * _log_prob(policy, batch)
        values, last = bootstrap_values(batch, value, horizon, cfg)  # V is fixed until its fit
        adv, _ = advantages_and_targets(batch, rewards, values, last, cfg)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)  # standardised (rl.py:340)
        row: dict[str, float] = {"iter": it}
        row.update(trpo_step(policy, batch, adv, cfg, rng))
        policy.update_obsnorm(batch.obs)
        row.update(cost.update(batch, rng))
        new_rewards = cost.reward(batch)  # V's targets omit the entropy bonus (protocol §2)
        _, targets = advantages_and_targets(batch, new_rewards, values, last, cfg)
        row.update(fit_value(value, batch.obs, batch.time / horizon, targets, cfg, rng))
        state.env_steps += batch.num_steps
        state.iteration += 1
        length_hint = float(batch.lengths.mean())
        returns = batch.returns
        row = {
            "iter": it,
            "env_steps": state.env_steps,
            "episodes": len(returns),
            "return_mean": float(returns.mean()),
            "return_std": float(returns.std()),
            "return_min": float(returns.min()),
            "return_max": float(returns.max()),
            "length_mean": float(batch.lengths.mean()),
            "reward_mean": float(rewards.mean()),
            **{k: v for k, v in row.items() if k != "iter"},
        }
        t2 = time.perf_counter()
        log(state, {**row, "sample_s": t1 - t0, "update_s": t2 - t1})
    return state


@torch.no_grad()
def _log_prob(policy: Policy, batch: Batch) -> np.ndarray:
    obs = torch.as_tensor(batch.obs)
    acts = torch.as_tensor(batch.acts, dtype=torch.long if policy.discrete else torch.float32)
    return policy.log_prob(policy.dist_params(obs), acts).double().numpy()
