"""Cost learners: the one part of the TRPO loop that differs between experts, FEM, GTAL and GAIL.

Internally we maximise a reward r = -c.  A learner gives the reward of each pair of a batch and
updates itself on that batch after the policy step (the order of SPEC.md section 4).  Ho's names
map onto ours as ``ga -> gail``, ``l2ball -> fem``, ``simplex -> gtal``, ``bclone -> bc``.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from imitate.rollout import Batch


class CostLearner(Protocol):
    """What ``trpo.train`` needs from a cost learner."""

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


class EnvReward:
    """The true env reward: TRPO for the experts (SPEC.md section 8)."""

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
