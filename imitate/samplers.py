"""Which sampler a run uses: Gymnasium's envs (``rollout.Sampler``) or EnvPool's."""

from __future__ import annotations

from imitate.envpool_sampler import EnvPoolSampler
from imitate.rollout import Sampler, SamplerProtocol
from imitate.tasks import Task


def default_num_envs(task: Task, backend: str) -> int:
    """Envs per sampler: 16, or 32 for EnvPool on classic control.

    An EnvPool step call has a fixed cost of tens of microseconds, many classic-control steps'
    worth, so more envs amortise it; but the pool steps every env, also those whose episode is
    not needed for the batch.  Measured here (5,000-pair batches, one thread): 16 -> 32 -> 64
    envs gave 69k -> 91k -> 73k steps/s on Acrobot and 88k -> 100k -> 58k on MountainCar.
    """
    return 32 if backend == "envpool" and not task.is_mujoco else 16


def make_sampler(
    task: Task, num_envs: int | None = None, backend: str = "gymnasium"
) -> SamplerProtocol:
    """The sampler of ``backend``: ``gymnasium`` (default) or ``envpool``."""
    num_envs = num_envs or default_num_envs(task, backend)
    if backend == "gymnasium":
        return Sampler(task, num_envs)
    if backend == "envpool":
        return EnvPoolSampler(task, num_envs)
    raise ValueError(f"unknown backend {backend!r}; choose gymnasium or envpool")
