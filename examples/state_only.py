"""A plug-in for imitate: GAIL with a discriminator that sees states only (no actions).

Run it beside the paper's methods, on the same data, budgets, seeds and evaluation:

    imitate run-all --tasks cartpole --algos gail,examples.state_only:StateOnlyGAIL --preset quick

Everything imitate needs is below: a ``name`` (the results directory), a constructor
``(task, demos, seed)``, and the cost-learner protocol of ``imitate.learn.trpo.CostLearner``:
``reward(batch)`` before the policy step and ``update(batch, rng)`` after it, and
``state_dict``/``load_state_dict`` so an interrupted run resumes bit-identically.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from imitate.learn.nets import Standardizer, mlp


class StateOnlyGAIL:
    """D(s) instead of D(s, a): learns which states the expert visits, not how it acts there."""

    name = "stateonly"
    display = "GAIL (states only)"
    version = 1

    def __init__(self, task: Any, demos: Any, seed: int):
        """A 100-100 tanh discriminator on standardised states, Adam at 0.01 (as GAIL's)."""
        self.expert_obs = demos.obs
        self.favor_zero = task.cuts_off_on_success  # log D for success-terminated tasks
        self.norm = Standardizer(task.obs_dim)
        self.norm.update(demos.obs)
        self.net = mlp(task.obs_dim, (100, 100), 1)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=0.01)

    def _logits(self, obs: np.ndarray) -> torch.Tensor:
        return self.net(self.norm(torch.as_tensor(obs, dtype=torch.float32)))[:, 0]

    def reward(self, batch: Any) -> np.ndarray:
        """-log(1 - D(s)), or log D(s) where episodes end on success (as GAIL's reward)."""
        with torch.no_grad():
            s = self._logits(batch.obs)
            r = -F.softplus(-s) if self.favor_zero else F.softplus(s)
        return r.double().numpy()

    def update(self, batch: Any, rng: np.random.Generator) -> dict[str, float]:
        """One Adam step: policy states labelled 0, as many resampled expert states labelled 1."""
        expert = self.expert_obs[rng.integers(0, len(self.expert_obs), size=batch.num_steps)]
        self.norm.update(np.concatenate([batch.obs, expert]))
        s_pol, s_exp = self._logits(batch.obs), self._logits(expert)
        loss = F.binary_cross_entropy_with_logits(
            s_pol, torch.zeros_like(s_pol)
        ) + F.binary_cross_entropy_with_logits(s_exp, torch.ones_like(s_exp))
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return {
            "disc_loss": loss.item(),
            "disc_acc_expert": (s_exp > 0).float().mean().item(),
            "disc_acc_policy": (s_pol < 0).float().mean().item(),
        }

    def state_dict(self) -> dict[str, Any]:
        """Network, input norm and optimiser."""
        return {
            "net": self.net.state_dict(),
            "norm": self.norm.state_dict(),
            "opt": self.opt.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict``."""
        self.net.load_state_dict(state["net"])
        self.norm.load_state_dict(state["norm"])
        self.opt.load_state_dict(state["opt"])
