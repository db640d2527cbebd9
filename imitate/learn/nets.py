"""Policies, the value network and the running standardiser (protocol §2).

Both policy kinds are ``obs -> Standardizer -> fc100-tanh-fc100-tanh -> zero-initialised
linear``: a Gaussian with a state-independent log-std starting at 0, or a softmax.  A policy's
distribution is one tensor per row (``dist_params``), so TRPO can treat both kinds alike:
Gaussian rows are ``[mean, log_std]``, categorical rows are log-probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from imitate.learn.layers import (
    OBS_MAPS,
    ObsMap,
    Standardizer,
    mlp,
    mlp_products,
    numpy_mlp,
)
from imitate.sim.actor import Actor

__all__ = [
    "Actor",
    "CategoricalPolicy",
    "GaussianPolicy",
    "Policy",
    "Standardizer",
    "ValueNet",
    "make_policy",
    "mlp",
    "policy_spec",
]


class _Trunk(nn.Module):
    """What both policy kinds share: [obs map ->] Standardizer -> MLP to ``act_dim`` outputs."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...] = (100, 100),
        nonlin: str = "tanh",
        obs_map: str | None = None,
    ):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.nonlin, self.obs_map = nonlin, _obs_map(obs_map, obs_dim)
        net_in = self.obs_map.out_dim if self.obs_map is not None else obs_dim
        self.obsnorm = Standardizer(net_in)
        self.net = mlp(net_in, self.hidden, act_dim, nonlin)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """The MLP's input: the (mapped) observation, standardised."""
        return self.obsnorm(obs if self.obs_map is None else self.obs_map(obs))

    def update_obsnorm(self, obs: np.ndarray) -> None:
        """Fold observations ``(B, obs_dim)`` into the standardiser, mapped as ``features`` maps.

        Without an ``obs_map`` this is ``obsnorm.update(obs)``; with one, the standardiser
        sees what the net sees (an imported Acrobot expert's angles, not today's cos and sin).
        """
        if self.obs_map is not None:
            obs = self.obs_map.numpy(np.asarray(obs, np.float32))
        self.obsnorm.update(obs)


class GaussianPolicy(_Trunk):
    """Diagonal Gaussian; mean from the MLP, state-independent log-std (``rl.py:104-166``)."""

    discrete = False

    def __init__(self, obs_dim: int, act_dim: int, *args: Any, **kwargs: Any):
        super().__init__(obs_dim, act_dim, *args, **kwargs)
        self.log_std = nn.Parameter(torch.zeros(act_dim))

    def dist_params(self, obs: torch.Tensor) -> torch.Tensor:
        """Rows ``[mean, log_std]``: (B, 2 act_dim)."""
        mean = self.net(self.features(obs))
        return torch.cat([mean, self.log_std.expand_as(mean)], dim=-1)

    def log_prob(self, params: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Log pi(a|s) per row: (B,)."""
        mean, log_std = params.chunk(2, dim=-1)
        z = (act - mean) * torch.exp(-log_std)
        return -0.5 * (z**2).sum(-1) - log_std.sum(-1) - 0.5 * self.act_dim * math.log(2 * math.pi)

    def kl(self, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """KL(old || new) per row: (B,) (``thutil.py:15-32``)."""
        m0, s0 = old.chunk(2, dim=-1)
        m1, s1 = new.chunk(2, dim=-1)
        return (s1 - s0 + (torch.exp(2 * s0) + (m0 - m1) ** 2) / (2 * torch.exp(2 * s1)) - 0.5).sum(
            -1
        )

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """Differential entropy per row: (B,)."""
        _, log_std = params.chunk(2, dim=-1)
        return log_std.sum(-1) + 0.5 * self.act_dim * math.log(2 * math.pi * math.e)

    def fisher_product(
        self, obs: torch.Tensor, old: torch.Tensor
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """V -> F v, F the Hessian of mean KL(old || pi) over ``obs`` at the current weights.

        At the weights that gave ``old`` this is J^T M J: M = diag(1 / sigma^2) for the mean
        and 2 for each log-std (their cross terms vanish there), so no second derivatives.
        Flat vectors are in ``parameters()`` order: log_std first, then the net.
        """
        jvp, vjp = mlp_products(self.net, self.features(obs))
        inv_var = torch.exp(-2 * old[:, self.act_dim :]) / len(obs)
        k = self.act_dim

        def product(v: torch.Tensor) -> torch.Tensor:
            return torch.cat([2 * v[:k], vjp(jvp(v[k:]) * inv_var)])

        return product

    def actor(self, deterministic: bool = False) -> Actor:
        """Numpy sampler from the current weights: the mean, or mean + std * N(0, 1)."""
        forward = numpy_mlp(self.net, self.obsnorm, self.obs_map)
        std = np.exp(self.log_std.detach().numpy().astype(np.float64))

        def act(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            mean = forward(obs).astype(np.float64)
            if deterministic:
                return mean
            # mean + std * noise, in place (IEEE products and sums commute exactly)
            noise = rng.standard_normal(mean.shape)
            noise *= std
            noise += mean
            return noise

        return act


class CategoricalPolicy(_Trunk):
    """Softmax over discrete actions (Ho's ``GibbsPolicy``, ``rl.py:169-209``)."""

    discrete = True

    def __init__(self, obs_dim: int, n_actions: int, *args: Any, **kwargs: Any):
        super().__init__(obs_dim, n_actions, *args, **kwargs)

    def dist_params(self, obs: torch.Tensor) -> torch.Tensor:
        """Log-probabilities: (B, n_actions)."""
        return torch.log_softmax(self.net(self.features(obs)), dim=-1)

    def log_prob(self, params: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Log pi(a|s) per row for integer actions ``act: (B,)``."""
        return params.gather(-1, act.long().reshape(-1, 1)).squeeze(-1)

    def kl(self, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """KL(old || new) per row: (B,)."""
        return (torch.exp(old) * (old - new)).sum(-1)

    def entropy(self, params: torch.Tensor) -> torch.Tensor:
        """Entropy per row: (B,)."""
        return -(torch.exp(params) * params).sum(-1)

    def fisher_product(
        self, obs: torch.Tensor, old: torch.Tensor
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """V -> F v, F the Hessian of mean KL(old || pi) over ``obs`` at the current weights.

        At the weights that gave ``old`` this is J^T M J with M = diag(p) - p p^T per row, the
        Hessian of the KL in the logits, so no second derivatives are needed.
        """
        jvp, vjp = mlp_products(self.net, self.features(obs))
        p = torch.exp(old)

        def product(v: torch.Tensor) -> torch.Tensor:
            u = jvp(v)
            pu = p * u
            return vjp((pu - p * pu.sum(-1, keepdim=True)) / len(obs))

        return product

    def actor(self, deterministic: bool = False) -> Actor:
        """Numpy sampler: the argmax, or a Gumbel-max draw from the softmax."""
        forward = numpy_mlp(self.net, self.obsnorm, self.obs_map)

        def act(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            logits = forward(obs).astype(np.float64)
            if not deterministic:
                logits = logits + rng.gumbel(size=logits.shape)
            return logits.argmax(-1)

        return act


Policy = GaussianPolicy | CategoricalPolicy


def make_policy(
    obs_dim: int,
    act_dim: int,
    discrete: bool,
    hidden: tuple[int, ...] = (100, 100),
    nonlin: str = "tanh",
    obs_map: str | None = None,
) -> Policy:
    """A fresh policy of the right kind."""
    cls = CategoricalPolicy if discrete else GaussianPolicy
    return cls(obs_dim, act_dim, tuple(hidden), nonlin, obs_map)


def policy_spec(policy: Policy) -> dict:
    """What ``make_policy`` needs to rebuild ``policy``.

    ``nonlin`` and ``obs_map`` appear only where they are not the defaults (an imported
    expert), so the policy files of trained nets keep their bytes.
    """
    spec: dict = {
        "obs_dim": policy.obs_dim,
        "act_dim": policy.act_dim,
        "discrete": policy.discrete,
        "hidden": list(policy.hidden),
    }
    if policy.nonlin != "tanh":
        spec["nonlin"] = policy.nonlin
    if policy.obs_map is not None:
        spec["obs_map"] = policy.obs_map.name
    return spec


def _obs_map(name: str | None, obs_dim: int) -> ObsMap | None:
    if name is None:
        return None
    if name not in OBS_MAPS:
        raise ValueError(f"unknown observation map {name!r} (one of {', '.join(OBS_MAPS)})")
    m = OBS_MAPS[name]()
    if m.in_dim != obs_dim:
        raise ValueError(f"observation map {name!r} takes {m.in_dim} values, not {obs_dim}")
    return m


class ValueNet(nn.Module):
    """V(s, t): standardised obs and t / horizon in, standardised target out (``rl.py:383``)."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (100, 100), nonlin: str = "tanh"):
        super().__init__()
        self.obsnorm = Standardizer(obs_dim)
        self.net = mlp(obs_dim + 1, tuple(hidden), 1, nonlin)
        self.target_norm = Standardizer(1)

    def forward(self, obs: torch.Tensor, time_frac: torch.Tensor) -> torch.Tensor:
        """Standardised prediction: (B,)."""
        x = torch.cat([self.obsnorm(obs), time_frac.reshape(-1, 1)], dim=-1)
        return self.net(x).squeeze(-1)

    def change_product(
        self, obs: torch.Tensor, time_frac: torch.Tensor
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """V -> H v, H the Hessian of mean (V - V_now)^2 over the rows: 2 J^T J / B."""
        x = torch.cat([self.obsnorm(obs), time_frac.reshape(-1, 1)], dim=-1)
        jvp, vjp = mlp_products(self.net, x)
        scale = 2.0 / len(obs)

        def product(v: torch.Tensor) -> torch.Tensor:
            return vjp(jvp(v) * scale)

        return product

    @torch.no_grad()
    def predict(self, obs: np.ndarray, time_frac: np.ndarray) -> np.ndarray:
        """V in reward units: (B,) float64."""
        z = self(torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(time_frac).float())
        std = self.target_norm.std.item() if self.target_norm.count > 0 else 1.0
        return z.double().numpy() * (std + 1e-6) + self.target_norm.mean.item()
