"""Environment construction: the Gymnasium env of each task, checked against the registry.

The paper used no env wrappers (protocol §1.1): observations and rewards go to the models
raw.  The sampler steps the unwrapped env and enforces the task's episode cap itself, which skips
Gymnasium's per-step wrapper and checker overhead; ``make_env`` returns the ordinary wrapped env
(with the same cap) for users.
"""

from __future__ import annotations

import sys
import warnings

import gymnasium as gym
import numpy as np

from imitate.registry.tasks import Task

_MUJOCO_SEEN: set[str] = set()


def _mujoco_warning(message: str) -> None:
    """Print each distinct MuJoCo warning once per process, on stderr.

    MuJoCo's default handler prints every warning and appends it to ``MUJOCO_LOG.TXT`` in the
    working directory, once per compiled model: Gymnasium's HalfCheetah XML filled a sweep log
    with one identical ``settotalmass`` warning per env built.  A handler only reports; it
    changes no number.
    """
    text = message.strip()
    if text not in _MUJOCO_SEEN:
        _MUJOCO_SEEN.add(text)
        print(f"warning: mujoco: {text}", file=sys.stderr)


def _install_mujoco_warning() -> None:
    """``_mujoco_warning`` as MuJoCo's handler, installed before the first MuJoCo env is built.

    MuJoCo is imported only then: classic control never needs it (a fifth of a second).
    """
    import mujoco

    if mujoco.get_mju_user_warning() is not _mujoco_warning:
        mujoco.set_mju_user_warning(_mujoco_warning)


def make_env(task: Task) -> gym.Env:
    """The task's Gymnasium env with the paper's episode cap, spaces checked against ``task``."""
    if task.is_mujoco:
        _install_mujoco_warning()
    with warnings.catch_warnings():
        # CartPole-v0 is "out of date" for Gymnasium but it is the paper's env.
        warnings.simplefilter("ignore")
        env = gym.make(task.env_id, max_episode_steps=task.horizon, disable_env_checker=True)
    check_spaces(task, env)
    return env


class _IntDiscrete(gym.spaces.Discrete):
    """``Discrete`` whose ``contains`` answers a plain int in one comparison.

    Classic-control envs assert ``action_space.contains(action)`` on every step, and Gymnasium's
    check (numpy scalar conversions) costs about as much as the CartPole step itself.
    """

    def contains(self, x: object) -> bool:
        """Same answer as ``Discrete.contains``, fast for ``int``."""
        if type(x) is int:
            return self.start <= x < self.start + self.n
        return super().contains(x)


def make_raw_env(task: Task) -> gym.Env:
    """The unwrapped env: the caller enforces ``task.horizon``."""
    env = make_env(task).unwrapped
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        env.action_space = _IntDiscrete(int(space.n), start=int(space.start))
    return env


def check_spaces(task: Task, env: gym.Env) -> None:
    """Raise ``ValueError`` if the env's spaces differ from the registry's dimensions."""
    obs_shape = env.observation_space.shape
    if obs_shape != (task.obs_dim,):
        raise ValueError(f"{task.env_id}: observation shape {obs_shape}, expected {task.obs_dim}")
    space = env.action_space
    if task.discrete:
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != task.act_dim:
            raise ValueError(
                f"{task.env_id}: action space {space}, expected {task.act_dim} actions"
            )
    elif not isinstance(space, gym.spaces.Box) or space.shape != (task.act_dim,):
        raise ValueError(f"{task.env_id}: action space {space}, expected Box({task.act_dim})")


def action_bounds(env: gym.Env) -> tuple[np.ndarray, np.ndarray] | None:
    """Low and high of a Box action space (for uniform random actions), or None if discrete."""
    space = env.action_space
    if isinstance(space, gym.spaces.Box):
        return space.low.astype(np.float64), space.high.astype(np.float64)
    return None
