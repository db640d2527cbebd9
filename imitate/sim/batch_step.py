"""Gymnasium's v5 ``step`` of many envs at once, bit for bit (a speed-up only).

``fast_step`` removes Gymnasium's overhead from one env's step; what is left on the cheap
tasks is the sampler's per-env Python around MuJoCo (a reward, an observation and a healthy
check of a few numbers each, each a handful of numpy calls).  ``batch_step(envs)`` steps all
the chosen envs in one C call, MuJoCo's ``mujoco.batch.Batch`` (one simulation per env, each
held as its ``mjSTATE_INTEGRATION`` row: positions, velocities, controls and the solver's warm
start, so the next step starts from exactly what ``env.data`` would hold), and computes every
reward, observation and termination for the whole batch with one numpy call each.
Elementwise, those are the same IEEE operations in the same order as ``HalfCheetahEnv.step``,
``HopperEnv.step`` and ``Walker2dEnv.step``, and a row-wise ``np.add.reduce`` is the same
reduction as one env's ``np.sum``, so the numbers are the same byte for byte
(``tests/sim/test_batch_step.py`` compares every step with ``env.step``, falls, resets, each
healthy check at its edges and whole batches included).

Resets stay Gymnasium's: the env resets its own ``data`` and ``load(i)`` copies that state into
the batch.  ``mj_rnePostConstraint``, which ``do_simulation`` calls after ``mj_step``, is not
called: it only fills ``cacc``, ``cfrc_int`` and ``cfrc_ext``, which these three tasks'
observations and rewards never read and ``mj_step`` never uses (a model with sensors, which
could, gets no batch step).

Ant's observations read the contact forces that only ``mj_rnePostConstraint`` computes, which
``mujoco.batch`` does not run: ``loop_step`` steps each of its envs' own MjData in turn and does
the rest for the whole lockstep at once, the same way.  Humanoid and Reacher keep the per-env
``fast_step`` (``loop_step`` says why for Humanoid).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium
import numpy as np

from imitate.sim.fast_step import VERIFIED_GYMNASIUM
from imitate.sim.loop_step import LoopStep, check_shape, ctrl_costs

VERIFIED_MUJOCO = ("4.0.1",)
"""MuJoCo releases whose ``mujoco.batch`` the batch step was checked against."""

BatchPhysics = Callable[[np.ndarray | None, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(ids or None for all, acts, cur) -> (rewards, terminated), on a ``BatchStep``'s binds."""


class BatchStep:
    """One task's step of many envs: ``step(idx, acts, cur) -> (rewards, terminated)``.

    ``idx``: sorted env indices; ``acts``: their (k, act_dim) float64 actions; ``cur``: the
    sampler's (n_envs, obs_dim) observations, whose rows ``idx`` are overwritten with the new
    ones.  ``load(i)`` after each reset of env i.  ``physics(engine)`` builds the task's step
    on this engine's state arrays (``qpos``, ``qvel``) and ``advance``.
    """

    def __init__(self, envs: Sequence[gymnasium.Env], physics: Callable[[BatchStep], BatchPhysics]):
        import mujoco.batch  # here, not at the top: classic control never needs MuJoCo

        env = envs[0]
        self.integration = mujoco.mjtState.mjSTATE_INTEGRATION
        self._get = mujoco.mj_getState
        self.models = [e.model for e in envs]
        self.datas = [e.data for e in envs]
        self.frame_skip, self.dt, self.nq = env.frame_skip, env.dt, env.model.nq
        self.shape = (env.model.nu,)
        # nthread=1: the caller's thread only (one core per worker, protocol §7)
        self.sims = mujoco.batch.Batch(env.model, nsim=len(envs), nthread=1)
        self.qpos, self.qvel = self.sims.bind("qpos"), self.sims.bind("qvel")
        self.ctrl = self.sims.bind("ctrl")
        # Batch.step's C call without its Python wrapper, whose argument checks (ids sorted,
        # unique, in range, narrowed to int32) cost about 70 us a call on a lockstep of two
        # envs, a quarter of its physics: the lockstep's ids are all that already.  A failed
        # simulation still raises as Batch.step raises it.
        self._step = getattr(getattr(self.sims, "_b", None), "step", None)
        self._none = int(mujoco.mjtStage.mjSTAGE_NONE.value)
        for i in range(len(envs)):
            self.load(i)
        self.physics = physics(self)

    def load(self, i: int) -> None:
        """Env i's state (as its ``reset`` left it) into the batch."""
        self._get(self.models[i], self.datas[i], self.sims.state[i], self.integration)

    def advance(self, ids: np.ndarray | None, acts: np.ndarray) -> np.ndarray:
        """Step the envs ``ids`` (None: all) with ``acts``; their x positions before, (k,)."""
        check_shape(self.shape, acts)
        sel = slice(None) if ids is None else ids
        x0 = self.qpos[sel, 0].copy()  # a view of the state when sel is a slice
        self.ctrl[sel] = acts
        if self._step is None:
            self.sims.step(ids, nstep=self.frame_skip)
        elif failed := self._step(ids, self.frame_skip, self._none):
            self.sims._check(ids, failed)
        return x0

    def __call__(
        self, idx: np.ndarray, acts: np.ndarray, cur: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step envs ``idx`` (sorted) with ``acts``, writing their observations into ``cur``."""
        ids = None if len(idx) == len(self.datas) else idx.astype(np.int32)
        return self.physics(ids, acts, cur)


def _half_cheetah(envs: Sequence[gymnasium.Env]) -> BatchStep:
    """``HalfCheetahEnv.step`` of many envs; never terminates."""
    env = envs[0]
    w_fwd, w_ctrl = env._forward_reward_weight, env._ctrl_cost_weight
    skip = int(env._exclude_current_positions_from_observation)

    def on(engine: BatchStep) -> BatchPhysics:
        qpos, qvel, nq, dt = engine.qpos, engine.qvel, engine.nq, engine.dt

        def physics(ids, acts, cur):
            x0 = engine.advance(ids, acts)
            sel = slice(None) if ids is None else ids
            q = qpos[sel]
            x_velocity = (q[:, 0] - x0) / dt
            cur[sel, : nq - skip] = q[:, skip:]
            cur[sel, nq - skip :] = qvel[sel]
            reward = w_fwd * x_velocity - ctrl_costs(w_ctrl, acts)
            return reward, np.zeros(len(q), bool)

        return physics

    return BatchStep(envs, on)


def _hopper_or_walker(envs: Sequence[gymnasium.Env]) -> BatchStep:
    """``HopperEnv.step`` or ``Walker2dEnv.step`` of many envs (see ``fast_step``'s)."""
    env = envs[0]
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    hopper = hasattr(env, "_healthy_state_range")
    lo_s, hi_s = getattr(env, "_healthy_state_range", (-np.inf, np.inf))
    lo_z, hi_z = env._healthy_z_range
    lo_a, hi_a = env._healthy_angle_range
    skip, stop = int(env._exclude_current_positions_from_observation), env._terminate_when_unhealthy

    def on(engine: BatchStep) -> BatchPhysics:
        qpos, qvel, nq, dt = engine.qpos, engine.qvel, engine.nq, engine.dt

        def physics(ids, acts, cur):
            x0 = engine.advance(ids, acts)
            sel = slice(None) if ids is None else ids
            q, v = qpos[sel], qvel[sel]
            x_velocity = (q[:, 0] - x0) / dt
            cur[sel, : nq - skip] = q[:, skip:]
            cur[sel, nq - skip :] = np.minimum(np.maximum(v, -10.0), 10.0)
            z, angle = q[:, 1], q[:, 2]
            healthy = (lo_z < z) & (z < hi_z) & (lo_a < angle) & (angle < hi_a)
            if hopper:
                # np.all(lo < state_vector()[2:] < hi), the velocities unclipped
                healthy &= ((lo_s < q[:, 2:]) & (q[:, 2:] < hi_s)).all(axis=1)
                healthy &= ((lo_s < v) & (v < hi_s)).all(axis=1)
            reward = (w_fwd * x_velocity + healthy * w_alive) - ctrl_costs(w_ctrl, acts)
            return reward, ~healthy & bool(stop)

        return physics

    return BatchStep(envs, on)


def _builders() -> dict[type, Callable[[Sequence[gymnasium.Env]], BatchStep | LoopStep]]:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

    from imitate.sim import loop_step

    return {HalfCheetahEnv: _half_cheetah, HopperEnv: _hopper_or_walker,
            Walker2dEnv: _hopper_or_walker, AntEnv: loop_step.ant}  # fmt: skip


def batch_step(envs: Sequence[gymnasium.Env]) -> BatchStep | LoopStep | None:
    """The bit-identical batched ``step`` of these unwrapped envs, or None where there is none.

    All envs must be of one class, unrendered, on verified Gymnasium and MuJoCo releases, and
    their models must have no sensors (``mj_rnePostConstraint`` is skipped; see the module's
    text).
    """
    if not envs or gymnasium.__version__ not in VERIFIED_GYMNASIUM:
        return None
    if not type(envs[0]).__module__.startswith("gymnasium.envs.mujoco."):
        return None  # decided before anything imports MuJoCo
    import mujoco

    if mujoco.__version__ not in VERIFIED_MUJOCO:
        return None
    kind = type(envs[0])
    build = _builders().get(kind)
    if build is None or any(type(e) is not kind or getattr(e, "render_mode", None) for e in envs):
        return None
    if any(e.model.nsensor for e in envs):
        return None
    return build(envs)
