"""Behavioural cloning exactly as the paper ran it (protocol §6; Ho's ``imitation.py:9-67``).

Negative log-likelihood of the expert actions under the policy (with its learned log-std for
Gaussian policies), Adam at lr 1e-3, minibatches of 128 drawn with replacement from a random 70%
training split, the policy's obs-norm fitted once to the expert observations.  The validation
score is computed every ``eval_every`` steps and the best-scoring snapshot is kept: continuous,
-mean ||mean action - expert action||^2; discrete, -validation NLL.  No I/O: a ``log`` callback.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from imitate.learn.nets import Policy


@dataclass(frozen=True, slots=True)
class BCConfig:
    """BC hyperparameters (protocol §6)."""

    steps: int = 1001
    """Minibatch steps (classic 1001, Reacher 10001, MuJoCo 20001)."""
    eval_every: int = 100
    """Validation and snapshot interval (classic 100, Reacher 500, MuJoCo 1000)."""
    lr: float = 1e-3
    """Adam learning rate (``--bclone_lr``)."""
    batch_size: int = 128
    """Minibatch size (``--bclone_batch_size``; paper section 6)."""
    train_frac: float = 0.7
    """Training share of the random split (``--bclone_train_frac``)."""

    def __post_init__(self) -> None:
        if self.steps <= 0 or self.eval_every <= 0 or self.batch_size <= 0:
            raise ValueError("BC steps, eval interval and batch size must be positive")
        if not 0 < self.train_frac < 1:
            raise ValueError(f"train_frac must be in (0, 1), got {self.train_frac}")


def split(n: int, train_frac: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random train / validation indices; both non-empty when n >= 2."""
    perm = rng.permutation(n)
    # Ho's ``num_train = int(train_frac * num_examples)``, a floor (policyopt/imitation.py,
    # BehavioralCloningOptimizer); before the fidelity fixes we rounded.
    n_train = min(max(1, int(train_frac * n)), n - 1) if n >= 2 else n
    return perm[:n_train], perm[n_train:]


def bc_loss(policy: Policy, obs: torch.Tensor, acts: torch.Tensor) -> torch.Tensor:
    """Mean negative log-likelihood of ``acts`` under ``policy`` (``rl.py:60``)."""
    return -policy.log_prob(policy.dist_params(obs), acts).mean()


@torch.no_grad()
def validation_score(policy: Policy, obs: torch.Tensor, acts: torch.Tensor) -> float:
    """Higher is better: -NLL (discrete) or -mean squared error of the mean action."""
    if policy.discrete:
        return -bc_loss(policy, obs, acts).item()
    mean = policy.dist_params(obs)[:, : policy.act_dim]
    return -((mean - acts) ** 2).sum(-1).mean().item()


def train_bc(
    policy: Policy,
    obs: np.ndarray,
    acts: np.ndarray,
    cfg: BCConfig,
    rng: np.random.Generator,
    log: Callable[[dict[str, float]], None],
) -> Policy:
    """Train ``policy`` on expert pairs; returns the best-validation snapshot (a copy)."""
    policy.update_obsnorm(obs)  # obs-norm from the expert data, once (protocol §2)
    tr, va = split(len(obs), cfg.train_frac, rng)
    obs_t = torch.as_tensor(obs, dtype=torch.float32)
    acts_t = torch.as_tensor(acts, dtype=torch.long if policy.discrete else torch.float32)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
    val_obs, val_acts = (obs_t[va], acts_t[va]) if len(va) else (obs_t[tr], acts_t[tr])
    best, best_score = copy.deepcopy(policy), -np.inf
    for step in range(cfg.steps):
        idx = torch.as_tensor(tr[rng.integers(0, len(tr), size=cfg.batch_size)])
        loss = bc_loss(policy, obs_t[idx], acts_t[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % cfg.eval_every == 0 or step == cfg.steps - 1:  # after the step, as Ho's loop
            score = validation_score(policy, val_obs, val_acts)
            if score > best_score:
                best, best_score = copy.deepcopy(policy), score
            with torch.no_grad():
                train_nll = bc_loss(policy, obs_t[tr], acts_t[tr]).item()
            log({"step": step, "train_nll": train_nll, "val_score": score,
                 "best_val_score": best_score})  # fmt: skip
    return best


def kept_step(rows: Iterable[Mapping[str, float]]) -> int:
    """The step of the snapshot ``train_bc`` keeps, from its log rows (or ``progress.csv``'s).

    The first row with the highest ``val_score``: ``train_bc`` replaces its snapshot only on a
    strictly better score, so a later tie keeps the earlier one.
    """
    best: Mapping[str, float] | None = None
    for row in rows:
        if best is None or row["val_score"] > best["val_score"]:
            best = row
    if best is None:
        raise ValueError("no validation rows: BC logged no step")
    return int(best["step"])
