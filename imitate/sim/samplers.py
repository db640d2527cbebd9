"""Which sampler a run uses: Gymnasium's envs (``rollout.Sampler``) or EnvPool's."""

from __future__ import annotations

from imitate.registry.config import SamplerConfig, default_num_envs
from imitate.registry.tasks import Task
from imitate.sim.envpool import EnvPoolSampler
from imitate.sim.rollout import Sampler, SamplerProtocol


def sampler_config(task: Task, backend: str = "gymnasium") -> SamplerConfig:
    """The sampler settings a run of ``task`` on ``backend`` records (``default_num_envs``)."""
    return SamplerConfig(backend=backend, num_envs=default_num_envs(backend, task.is_mujoco))


def make_sampler(
    task: Task, num_envs: int | None = None, backend: str = "gymnasium"
) -> SamplerProtocol:
    """The sampler of ``backend``: ``gymnasium`` (default) or ``envpool``."""
    num_envs = num_envs or default_num_envs(backend, task.is_mujoco)
    if backend == "gymnasium":
        return Sampler(task, num_envs)
    if backend == "envpool":
        return EnvPoolSampler(task, num_envs)
    raise ValueError(f"unknown backend {backend!r}; choose gymnasium or envpool")
