"""The pure pieces of the paper's TRPO (protocol §2-3; Ho's ``policyopt/optim.py``).

``gae``, ``discounted_returns``, ``conjugate_gradient``, ``fisher_vector_product`` and
``line_search`` have exact tests; ``trust_region_step`` combines them for the policy (KL trust
region) and for the value function (one trust-region step on the MSE, the mean squared change of
its standardised predictions as the constraint).  No state, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from imitate.registry.config import TRPOConfig


def gae(
    rewards: np.ndarray, values: np.ndarray, last_value: float, gamma: float, lam: float
) -> np.ndarray:
    """Generalised advantage estimates of one trajectory (Schulman et al. 2016).

    Args:
        rewards: (T,) rewards r_0..r_{T-1}.
        values: (T,) V(s_0)..V(s_{T-1}).
        last_value: V(s_T) after the last step: 0 when the episode terminated (and, in the
            paper, also when the cap truncated it); V(s_T) to bootstrap a truncation.
        gamma: discount.
        lam: GAE lambda.

    Returns:
        (T,) advantages A_t = sum_k (gamma lam)^k delta_{t+k}.
    """
    next_values = np.append(values[1:], last_value)
    deltas = rewards + gamma * next_values - values
    return discounted_returns(deltas, 0.0, gamma * lam)


def discounted_returns(rewards: np.ndarray, last_value: float, gamma: float) -> np.ndarray:
    """(T,) returns-to-go sum_k gamma^k r_{t+k} + gamma^(T-t) last_value."""
    out = np.empty(len(rewards), np.float64)
    acc = float(last_value)
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def conjugate_gradient(
    avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve A x = b for symmetric positive-definite A, given x -> A x.

    ``iters`` iterations from x = 0 (Ho: scipy's CG with ``maxiter=10``).
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = r @ r
    for _ in range(iters):
        if rr <= residual_tol:
            break
        ap = avp(p)
        alpha = rr / (p @ ap)
        x += alpha * p
        r -= alpha * ap
        rr_new = r @ r
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def fisher_vector_product(
    kl: torch.Tensor, params: list[torch.nn.Parameter]
) -> Callable[[torch.Tensor], torch.Tensor]:
    """V -> H v, with H the Hessian of ``kl`` (a scalar built from ``params``) at ``params``.

    For kl = mean KL(pi_old || pi_theta) evaluated at theta = theta_old this is the Fisher
    information matrix.  The first derivative is built once and reused for every product.
    """
    grads = torch.autograd.grad(kl, params, create_graph=True)
    flat = torch.cat([g.reshape(-1) for g in grads])

    def product(v: torch.Tensor) -> torch.Tensor:
        hv = torch.autograd.grad(flat @ v, params, retain_graph=True)
        return torch.cat([h.reshape(-1) for h in hv]).detach()

    return product


def line_search(
    f: Callable[[torch.Tensor], float],
    x0: torch.Tensor,
    f0: float,
    full_step: torch.Tensor,
    expected_improve: float,
    accept_ratio: float = 0.1,
    shrink: float = 0.5,
    max_backtracks: int = 10,
) -> tuple[torch.Tensor, float]:
    """Backtracking line search maximising ``f`` (Ho's ``btlinesearch``, ``optim.py:18-45``).

    Tries x0 + t full_step for t = 1, shrink, shrink^2, ... (``max_backtracks`` tries) and takes
    the first with f(x) - f0 >= accept_ratio t expected_improve.  ``f`` returns -inf beyond the
    KL wall, so such steps are never accepted.

    Returns:
        The accepted point and its t, or (x0, 0.0) if no try was accepted.
    """
    t = 1.0
    for _ in range(max_backtracks):
        x = x0 + t * full_step
        fx = f(x)
        if math.isfinite(fx) and fx - f0 >= accept_ratio * t * expected_improve:
            return x, t
        t *= shrink
    return x0, 0.0


@dataclass(frozen=True, slots=True)
class StepStats:
    """What one trust-region step did."""

    improvement: float
    """Objective after minus before."""
    constraint: float
    """The constraint (mean KL, or mean squared prediction change) after the step."""
    step_frac: float
    """The accepted line-search fraction t (0: rejected or skipped)."""


def trust_region_step(
    params: list[torch.nn.Parameter],
    evaluate: Callable[[], tuple[torch.Tensor, torch.Tensor]],
    constraint_product: Callable[[], Callable[[torch.Tensor], torch.Tensor]],
    max_kl: float,
    damping: float,
    cfg: TRPOConfig,
) -> StepStats:
    """One natural-gradient step on ``params`` maximising an objective (protocol §3).

    ``evaluate`` returns (objective, constraint) at the current ``params`` from one forward pass.
    Solves (H + damping I) x = g by CG with H the Hessian of the constraint on a random
    subsample (``constraint_product()`` builds v -> H v at the current ``params``), scales the
    step to 1/2 s^T (H + damping I) s = max_kl, then line searches with the objective counted
    -inf where the constraint > kl_wall x max_kl.
    """
    obj0, _ = evaluate()
    g = torch.cat([x.reshape(-1) for x in torch.autograd.grad(obj0, params)])
    f0 = obj0.item()
    if g.abs().max().item() < 1e-6:  # Ho skips tiny gradients (optim.py)
        return StepStats(0.0, 0.0, 0.0)
    hvp = constraint_product()

    def avp(v: torch.Tensor) -> torch.Tensor:
        return hvp(v) + damping * v

    x = conjugate_gradient(avp, g, cfg.cg_iters)
    shs = 0.5 * (x @ avp(x)).item()
    if not shs > 0:
        return StepStats(0.0, 0.0, 0.0)
    full_step = x * math.sqrt(max_kl / shs)
    expected = (g @ full_step).item()
    x0 = parameters_to_vector(params).detach()
    wall = cfg.kl_wall * max_kl
    last = [f0, 0.0]  # objective and constraint at the last point tried

    @torch.no_grad()
    def f(xnew: torch.Tensor) -> float:
        vector_to_parameters(xnew, params)
        obj, con = evaluate()
        last[:] = obj.item(), con.item()
        return last[0] if last[1] <= wall else -math.inf

    xnew, t = line_search(
        f, x0, f0, full_step, expected, cfg.ls_accept_ratio, cfg.ls_shrink, cfg.ls_max_backtracks
    )
    vector_to_parameters(xnew, params)
    if t == 0.0:  # rejected: back at x0, where the constraint is 0
        return StepStats(0.0, 0.0, 0.0)
    return StepStats(last[0] - f0, last[1], t)  # the line search stops at the accepted point
