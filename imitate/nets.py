"""Policies, the value network and the running standardiser (SPEC.md section 2).

Both policy kinds are ``obs -> Standardizer -> fc100-tanh-fc100-tanh -> zero-initialised
linear``: a Gaussian with a state-independent log-std starting at 0, or a softmax.  A policy's
distribution is one tensor per row (``dist_params``), so TRPO can treat both kinds alike:
Gaussian rows are ``[mean, log_std]``, categorical rows are log-probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

Actor = Callable[[np.ndarray, np.random.Generator], np.ndarray]
"""A numpy function ``obs (N, obs_dim) -> actions`` for the sampler's hot loop."""


class Standardizer(nn.Module):
    """Running count-weighted mean and mean-square; x -> (x - mean) / (std + 1e-6).

    Ho's ``nn.Standardizer`` (SPEC.md section 2); until the first update it is the identity.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("meansq", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("shift", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @property
    def std(self) -> torch.Tensor:
        """sqrt(relu(E[x^2] - E[x]^2)), float64."""
        return torch.sqrt(torch.clamp(self.meansq - self.mean**2, min=0.0))

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Fold a batch ``x: (B, dim)`` into the running statistics."""
        x = torch.as_tensor(np.asarray(x, dtype=np.float64)).reshape(-1, self.dim)
        n = x.shape[0]
        if n == 0:
            return
        total = self.count + n
        self.mean.copy_((self.count * self.mean + x.sum(0)) / total)
        self.meansq.copy_((self.count * self.meansq + (x**2).sum(0)) / total)
        self.count.fill_(total)
        self.shift.copy_(self.mean.float())
        self.scale.copy_((1.0 / (self.std + 1e-6)).float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise ``x: (B, dim)``."""
        return (x - self.shift) * self.scale


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    """Tanh MLP with Glorot-uniform hidden layers and a zero-initialised output layer."""
    layers: list[nn.Module] = []
    for h in hidden:
        lin = nn.Linear(in_dim, h)
        nn.init.xavier_uniform_(lin.weight)
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.Tanh()]
        in_dim = h
    out = nn.Linear(in_dim, out_dim)
    nn.init.zeros_(out.weight)
    nn.init.zeros_(out.bias)
    layers.append(out)
    return nn.Sequential(*layers)


def _numpy_mlp(net: nn.Sequential, norm: Standardizer) -> Callable[[np.ndarray], np.ndarray]:
    """A snapshot of ``norm`` then ``net`` as numpy float32 maths (no autograd bookkeeping)."""
    shift = norm.shift.numpy().copy()
    scale = norm.scale.numpy().copy()
    lins = [m for m in net if isinstance(m, nn.Linear)]
    weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lins]

    def forward(obs: np.ndarray) -> np.ndarray:
        h = (obs.astype(np.float32) - shift) * scale
        for w, b in weights[:-1]:
            h = np.tanh(h @ w + b)
        w, b = weights[-1]
        return h @ w + b

    return forward


def mlp_products(
    net: nn.Sequential, x: torch.Tensor
) -> tuple[Callable[[torch.Tensor], torch.Tensor], Callable[[torch.Tensor], torch.Tensor]]:
    """J v and J^T u for the Jacobian J of ``net(x)`` with respect to ``net``'s parameters.

    ``net`` is an ``mlp`` (Linear and Tanh layers); parameter vectors are flat in
    ``net.parameters()`` order.  Written out by hand (forward-mode tangents, then backprop)
    because the Fisher products of TRPO's conjugate gradient are this sandwich J^T M J, and
    autograd's double backward costs several times these few matrix products (benchmarks/).
    """
    lins = [m for m in net if isinstance(m, nn.Linear)]
    if len(lins) != sum(1 for m in net if not isinstance(m, nn.Tanh)):
        raise TypeError("mlp_products needs a Linear/Tanh network")
    with torch.no_grad():
        ins = [x]  # the input of every linear layer
        for lin in lins[:-1]:
            ins.append(torch.tanh(torch.addmm(lin.bias, ins[-1], lin.weight.T)))
        slopes = [1 - h * h for h in ins[1:]]  # tanh' at each hidden layer
    sizes = [(lin.weight.numel(), lin.bias.numel()) for lin in lins]

    @torch.no_grad()
    def jvp(v: torch.Tensor) -> torch.Tensor:
        off, dh = 0, None
        for i, lin in enumerate(lins):
            nw, nb = sizes[i]
            dw, db = v[off : off + nw].view_as(lin.weight), v[off + nw : off + nw + nb]
            off += nw + nb
            dz = torch.addmm(db, ins[i], dw.T)
            if dh is not None:
                dz = dz.addmm_(dh, lin.weight.T)
            if i < len(slopes):
                dh = dz * slopes[i]
        return dz

    @torch.no_grad()
    def vjp(u: torch.Tensor) -> torch.Tensor:
        grads: list[torch.Tensor] = []
        for i in range(len(lins) - 1, -1, -1):
            grads += [u.sum(0), (u.T @ ins[i]).reshape(-1)]
            if i > 0:
                u = (u @ lins[i].weight) * slopes[i - 1]
        return torch.cat(grads[::-1])

    return jvp, vjp


class GaussianPolicy(nn.Module):
    """Diagonal Gaussian; mean from the MLP, state-independent log-std (``rl.py:104-166``)."""

    discrete = False

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (100, 100)):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.obsnorm = Standardizer(obs_dim)
        self.net = mlp(obs_dim, self.hidden, act_dim)
        self.log_std = nn.Parameter(torch.zeros(act_dim))

    def dist_params(self, obs: torch.Tensor) -> torch.Tensor:
        """Rows ``[mean, log_std]``: (B, 2 act_dim)."""
        mean = self.net(self.obsnorm(obs))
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
        jvp, vjp = mlp_products(self.net, self.obsnorm(obs))
        inv_var = torch.exp(-2 * old[:, self.act_dim :]) / len(obs)
        k = self.act_dim

        def product(v: torch.Tensor) -> torch.Tensor:
            return torch.cat([2 * v[:k], vjp(jvp(v[k:]) * inv_var)])

        return product

    def actor(self, deterministic: bool = False) -> Actor:
        """Numpy sampler from the current weights: the mean, or mean + std * N(0, 1)."""
        forward = _numpy_mlp(self.net, self.obsnorm)
        std = np.exp(self.log_std.detach().numpy().astype(np.float64))

        def act(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            mean = forward(obs).astype(np.float64)
            if deterministic:
                return mean
            return mean + std * rng.standard_normal(mean.shape)

        return act


class CategoricalPolicy(nn.Module):
    """Softmax over discrete actions (Ho's ``GibbsPolicy``, ``rl.py:169-209``)."""

    discrete = True

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...] = (100, 100)):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, n_actions, tuple(hidden)
        self.obsnorm = Standardizer(obs_dim)
        self.net = mlp(obs_dim, self.hidden, n_actions)

    def dist_params(self, obs: torch.Tensor) -> torch.Tensor:
        """Log-probabilities: (B, n_actions)."""
        return torch.log_softmax(self.net(self.obsnorm(obs)), dim=-1)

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
        jvp, vjp = mlp_products(self.net, self.obsnorm(obs))
        p = torch.exp(old)

        def product(v: torch.Tensor) -> torch.Tensor:
            u = jvp(v)
            pu = p * u
            return vjp((pu - p * pu.sum(-1, keepdim=True)) / len(obs))

        return product

    def actor(self, deterministic: bool = False) -> Actor:
        """Numpy sampler: the argmax, or a Gumbel-max draw from the softmax."""
        forward = _numpy_mlp(self.net, self.obsnorm)

        def act(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            logits = forward(obs).astype(np.float64)
            if not deterministic:
                logits = logits + rng.gumbel(size=logits.shape)
            return logits.argmax(-1)

        return act


Policy = GaussianPolicy | CategoricalPolicy


def make_policy(
    obs_dim: int, act_dim: int, discrete: bool, hidden: tuple[int, ...] = (100, 100)
) -> Policy:
    """A fresh policy of the right kind."""
    cls = CategoricalPolicy if discrete else GaussianPolicy
    return cls(obs_dim, act_dim, tuple(hidden))


def policy_spec(policy: Policy) -> dict:
    """What ``make_policy`` needs to rebuild ``policy``."""
    return {
        "obs_dim": policy.obs_dim,
        "act_dim": policy.act_dim,
        "discrete": policy.discrete,
        "hidden": list(policy.hidden),
    }


class ValueNet(nn.Module):
    """V(s, t): standardised obs and t / horizon in, standardised target out (``rl.py:383``)."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (100, 100)):
        super().__init__()
        self.obsnorm = Standardizer(obs_dim)
        self.net = mlp(obs_dim + 1, tuple(hidden), 1)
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
