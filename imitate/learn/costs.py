"""Cost learners: the one part of the TRPO loop that differs between experts, FEM, GTAL and GAIL.

Internally we maximise a reward r = -c.  A learner gives the reward of each pair of a batch and
updates itself on that batch after the policy step (the order of protocol §4; the protocol
is ``trpo.CostLearner``).  Ho's names map onto ours as ``ga -> gail``, ``l2ball -> fem``,
``simplex -> gtal``, ``bclone -> bc``.  Each built-in learner is made from a task and its demos
as the registry (``algorithms``) asks: ``FEMCost(task, demos, seed)``, ``GTALCost(...)``,
``GAILCost.for_task(task, demos, seed)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from imitate.learn.nets import Standardizer, mlp
from imitate.registry.config import GAILConfig
from imitate.sim.rollout import Batch

if TYPE_CHECKING:
    from imitate.registry.tasks import Task


class ExpertPairs(Protocol):
    """The subsampled expert pairs a learner is built from (``demos.Demos`` has them)."""

    obs: np.ndarray
    acts: np.ndarray


class EnvReward:
    """The true env reward: TRPO for the experts (protocol §8)."""

    name = "env"

    def reward(self, batch: Batch) -> np.ndarray:
        """The env's own rewards."""
        return batch.rewards

    def update(self, batch: Batch, rng: np.random.Generator) -> dict[str, float]:
        """Nothing to learn."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """No state."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """No state."""


EXPERT_LABEL = 1.0  # the discriminator's target for expert pairs; policy pairs get 0
SQSCALE = 0.01  # FEM/GTAL squared-feature scale (Ho's ``sqscale``, imitation.py:307-363)


def gail_reward(
    logits_expert_is_high: torch.Tensor, favor_zero_expert_reward: bool
) -> torch.Tensor:
    """Reward from discriminator logits s, with D_expert = sigmoid(s) (protocol §4).

    Default (CartPole, Reacher, MuJoCo): r = -log(1 - D_expert) = softplus(s) >= 0, the paper's
    cost log D(s, a) with D = P(policy), negated.  ``favor_zero_expert_reward`` (MountainCar,
    Acrobot, whose episodes end on success): r = log D_expert = -softplus(-s) <= 0.
    """
    s = logits_expert_is_high
    return -F.softplus(-s) if favor_zero_expert_reward else F.softplus(s)


def discriminator_loss(
    logits_policy: torch.Tensor, logits_expert: torch.Tensor, ent_reg: float
) -> torch.Tensor:
    """Mean policy BCE + mean expert BCE - ent_reg x the outputs' Bernoulli entropy.

    Ho's ``TransitionClassifier`` loss (imitation.py:159-206): expert label 1, policy label 0,
    each side weighted by 1 / its batch size; the 0.001 entropy bonus is not in the paper.
    """

    def side(logits: torch.Tensor, label: float) -> torch.Tensor:
        bce = F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, label))
        p = torch.sigmoid(logits)
        entropy = -(p * F.logsigmoid(logits) + (1 - p) * F.logsigmoid(-logits))
        return bce - ent_reg * entropy.mean()

    return side(logits_policy, 1 - EXPERT_LABEL) + side(logits_expert, EXPERT_LABEL)


class GAILCost:
    """GAIL's discriminator as the cost (Ho's ``--mode ga --reward_type nn``)."""

    name = "gail"

    def __init__(
        self,
        expert_obs: np.ndarray,
        expert_acts: np.ndarray,
        obs_dim: int,
        act_dim: int,
        discrete: bool,
        favor_zero_expert_reward: bool,
        hidden: tuple[int, ...] = (100, 100),
        lr: float = 0.01,
        ent_reg: float = 0.001,
    ):
        """A zero-initialised 100-100 tanh discriminator; Adam at lr 0.01 (protocol §4)."""
        self.expert_obs, self.expert_acts = expert_obs, expert_acts
        self.discrete, self.favor_zero = discrete, favor_zero_expert_reward
        self.ent_reg = ent_reg
        # Discrete actions: obs in, one logit per action out; continuous: (obs, act) in.
        in_dim = obs_dim if discrete else obs_dim + act_dim
        self.inputnorm = Standardizer(in_dim)
        # Ho's imitate_mj.py:221 first feeds the expert pairs to the input norm (protocol §4);
        # every update then adds the policy batch and the resampled expert batch.
        self.inputnorm.update(self._inputs(expert_obs, expert_acts))
        self.net = mlp(in_dim, hidden, act_dim if discrete else 1)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)

    @classmethod
    def for_task(cls, task: Task, demos: ExpertPairs, seed: int,
                 config: GAILConfig | None = None) -> GAILCost:  # fmt: skip
        """The paper's discriminator for ``task`` on ``demos`` (``seed``: unused; torch's)."""
        c = config or GAILConfig()
        return cls(demos.obs, demos.acts, task.obs_dim, task.act_dim, task.discrete,
                   task.cuts_off_on_success, tuple(c.hidden), c.lr, c.ent_reg)  # fmt: skip

    def _inputs(self, obs: np.ndarray, acts: np.ndarray) -> np.ndarray:
        return obs if self.discrete else np.concatenate([obs, acts], axis=1)

    def logits(self, obs: np.ndarray, acts: np.ndarray) -> torch.Tensor:
        """Logit s(s, a) with sigmoid(s) = P(expert): (B,)."""
        x = torch.as_tensor(self._inputs(obs, acts), dtype=torch.float32)
        out = self.net(self.inputnorm(x))
        if self.discrete:
            return out.gather(1, torch.as_tensor(acts, dtype=torch.long).reshape(-1, 1))[:, 0]
        return out[:, 0]

    def reward(self, batch: Batch) -> np.ndarray:
        """Reward of each pair under the current discriminator."""
        with torch.no_grad():
            s = self.logits(batch.obs, batch.acts)
            return gail_reward(s, self.favor_zero).double().numpy()

    def update(self, batch: Batch, rng: np.random.Generator) -> dict[str, float]:
        """One full-batch Adam step on this batch and as many expert pairs (with replacement)."""
        idx = rng.integers(0, len(self.expert_obs), size=batch.num_steps)
        ex_obs, ex_acts = self.expert_obs[idx], self.expert_acts[idx]
        self.inputnorm.update(
            np.concatenate([self._inputs(batch.obs, batch.acts), self._inputs(ex_obs, ex_acts)])
        )
        s_pol, s_exp = self.logits(batch.obs, batch.acts), self.logits(ex_obs, ex_acts)
        loss = discriminator_loss(s_pol, s_exp, self.ent_reg)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return {
            "disc_loss": loss.item(),
            "disc_acc_expert": (s_exp > 0).float().mean().item(),
            "disc_acc_policy": (s_pol < 0).float().mean().item(),
        }

    def state_dict(self) -> dict[str, Any]:
        """Network, input norm and Adam state."""
        return {"net": self.net.state_dict(), "norm": self.inputnorm.state_dict(),
                "opt": self.opt.state_dict()}  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict``."""
        self.net.load_state_dict(state["net"])
        self.inputnorm.load_state_dict(state["norm"])
        self.opt.load_state_dict(state["opt"])


class LinearFeatures:
    """phi(s, a) of FEM and GTAL (Ho's ``LinearReward``, imitation.py:283-363).

    Continuous: [s^, a^, (0.01 s^)^2, (0.01 a^)^2, 1], of dimension 2 (Do + Da) + 1, with s^, a^
    standardised once by the expert pairs' statistics.  Discrete: [s^, (0.01 s^)^2] placed in the
    taken action's block (zeros elsewhere) and a constant 1: |A| 2 Do + 1.  ``negated`` appends
    -phi (GTAL's signed basis).
    """

    def __init__(self, expert_obs: np.ndarray, expert_acts: np.ndarray, discrete: bool,
                 n_actions: int, negated: bool = False):  # fmt: skip
        """Fix the standardisation from the expert pairs."""
        self.discrete, self.n_actions, self.negated = discrete, n_actions, negated
        x = expert_obs if discrete else np.concatenate([expert_obs, expert_acts], axis=1)
        x = np.asarray(x, np.float64)
        self.mean, self.std = x.mean(0), x.std(0)

    def __call__(self, obs: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """Features: (B, D_phi) float64."""
        x = obs if self.discrete else np.concatenate([obs, acts], axis=1)
        z = (np.asarray(x, np.float64) - self.mean) / (self.std + 1e-6)
        block = np.concatenate([z, (SQSCALE * z) ** 2], axis=1)
        if self.discrete:
            b, width = len(z), block.shape[1]
            full = np.zeros((b, self.n_actions * width))
            cols = np.asarray(acts, np.int64)[:, None] * width + np.arange(width)
            np.put_along_axis(full, cols, block, axis=1)
            block = full  # continuous: z = [s^, a^], so block = [s^, a^, (.01 s^)^2, (.01 a^)^2]
        phi = np.concatenate([block, np.ones((len(z), 1))], axis=1)
        return np.concatenate([phi, -phi], axis=1) if self.negated else phi


def fem_weights(mu_expert: np.ndarray, mu_policy: np.ndarray) -> np.ndarray:
    """FEM's cost weights: the unit-l2-ball maximiser (mu_E - mu_pi) / (||.|| + 1e-8)."""
    gap = mu_expert - mu_policy
    return gap / (np.linalg.norm(gap) + 1e-8)


def gtal_index(mu_expert: np.ndarray, mu_policy: np.ndarray) -> int:
    """GTAL's basis feature: argmin(mu_pi - mu_E) over the signed features [phi, -phi]."""
    return int(np.argmin(mu_policy - mu_expert))


class LinearCost:
    """FEM (``l2ball``) and GTAL (``simplex``): a linear reward on phi, refit in closed form.

    FEM: w = (mu_E - mu_pi) / (||mu_E - mu_pi|| + 1e-8), reward w.phi / D_phi.  GTAL: over
    [phi, -phi], the single basis feature at argmin(mu_pi - mu_E), reward phi_idx / D_phi.  Both
    shifted by the running bound, which starts at 0 and then takes every reward given so far:
    minus min(0, running minimum) (r >= 0), or minus max(0, running maximum) for
    success-terminated tasks (r <= 0) (protocol §5; Ho's ``LinearReward``).
    """

    def __init__(self, kind: str, expert_obs: np.ndarray, expert_acts: np.ndarray, discrete: bool,
                 n_actions: int, favor_zero_expert_reward: bool, seed: int):  # fmt: skip
        """Initialise w (FEM: random unit vector) or the index (GTAL: random), as Ho's code."""
        if kind not in ("fem", "gtal"):
            raise ValueError(f"unknown linear cost {kind!r}")
        self.name = kind
        self.features = LinearFeatures(expert_obs, expert_acts, discrete, n_actions, kind == "gtal")
        self.mu_expert = self.features(expert_obs, expert_acts).mean(0)
        self.dim = len(self.mu_expert)
        self.favor_zero = favor_zero_expert_reward
        rng = np.random.default_rng([seed, 0xFE])
        w = rng.standard_normal(self.dim)
        self.w = w / np.linalg.norm(w)
        self.widx = int(rng.integers(self.dim))
        # Ho's LinearReward starts ``reward_bound = 0.`` (policyopt/imitation.py), so the first
        # batch's rewards are shifted only if they cross zero; a one-signed feature keeps its
        # signal (before the fidelity fixes we started at the first batch's extreme).
        self.bound: float = 0.0

    def raw_reward(self, obs: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """w.phi / D_phi (FEM) or phi_idx / D_phi (GTAL), before the shift: (B,)."""
        phi = self.features(obs, acts)
        r = phi @ self.w if self.name == "fem" else phi[:, self.widx]
        return r / self.dim

    def reward(self, batch: Batch) -> np.ndarray:
        """The shifted reward; updates the running bound (Ho's ``compute_reward``)."""
        r = self.raw_reward(batch.obs, batch.acts)
        if self.favor_zero:
            self.bound = max(self.bound, float(r.max()))
        else:
            self.bound = min(self.bound, float(r.min()))
        return r - self.bound

    def update(self, batch: Batch, rng: np.random.Generator) -> dict[str, float]:
        """Closed-form refit on this batch's feature expectations (undiscounted means)."""
        mu_pi = self.features(batch.obs, batch.acts).mean(0)
        if self.name == "fem":
            self.w = fem_weights(self.mu_expert, mu_pi)
            return {"fem_l2": float(np.linalg.norm(self.mu_expert - mu_pi))}
        self.widx = gtal_index(self.mu_expert, mu_pi)
        return {"gtal_vmin": float(mu_pi[self.widx] - self.mu_expert[self.widx]),
                "gtal_idx": self.widx}  # fmt: skip

    def state_dict(self) -> dict[str, Any]:
        """Weights, index and bound."""
        return {"w": torch.as_tensor(self.w), "widx": self.widx, "bound": self.bound}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict``."""
        self.w = state["w"].numpy().astype(np.float64)
        self.widx = int(state["widx"])
        self.bound = 0.0 if state["bound"] is None else float(state["bound"])


class FEMCost(LinearCost):
    """FEM (Ho's ``l2ball``): the unit-ball linear cost of ``LinearCost``."""

    def __init__(self, task: Task, demos: ExpertPairs, seed: int):
        """FEM on ``demos`` for ``task``."""
        super().__init__("fem", demos.obs, demos.acts, task.discrete, task.act_dim,
                         task.cuts_off_on_success, seed)  # fmt: skip


class GTALCost(LinearCost):
    """GTAL (Ho's ``simplex``): the best signed basis feature of ``LinearCost``."""

    def __init__(self, task: Task, demos: ExpertPairs, seed: int):
        """GTAL on ``demos`` for ``task``."""
        super().__init__("gtal", demos.obs, demos.acts, task.discrete, task.act_dim,
                         task.cuts_off_on_success, seed)  # fmt: skip
