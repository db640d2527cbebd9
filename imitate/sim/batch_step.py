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

Ant's observation reads the contact forces that only ``mj_rnePostConstraint`` computes, which
``mujoco.batch`` does not run: its ``LoopStep`` steps each env's own MjData in turn (``ctrl``,
``mj_step``, ``mj_rnePostConstraint``, the fields copied into one row each) and does the rest
for the whole lockstep at once, the same way.  Humanoid and Reacher keep the per-env
``fast_step`` (``results/benchmarks/physics_heavy.md``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium
import numpy as np

from imitate.sim.fast_step import VERIFIED_GYMNASIUM

VERIFIED_MUJOCO = ("4.0.1",)
"""MuJoCo releases whose ``mujoco.batch`` the batch step was checked against."""

Physics = Callable[[list[int], np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class BatchStep:
    """One task's step of many envs: ``step(il, acts, cur) -> (rewards, terminated)``.

    ``idx``: sorted env indices; ``acts``: their (k, act_dim) float64 actions; ``cur``: the
    sampler's (n_envs, obs_dim) observations, whose rows ``idx`` are overwritten with the new
    ones.  ``load(i)`` after each reset of env i, ``store(i)`` before stepping it any other way.
    """

    def __init__(self, envs: Sequence[gymnasium.Env]):
        import mujoco.batch  # here, not at the top: classic control never needs MuJoCo

        env = envs[0]
        self.integration = mujoco.mjtState.mjSTATE_INTEGRATION
        self._get, self._set = mujoco.mj_getState, mujoco.mj_setState
        self.models = [e.model for e in envs]
        self.datas = [e.data for e in envs]
        self.frame_skip, self.dt, self.nq = env.frame_skip, env.dt, env.model.nq
        self.shape = (env.model.nu,)
        # nthread=1: the caller's thread only (one core per worker, protocol §7)
        self.sims = mujoco.batch.Batch(env.model, nsim=len(envs), nthread=1)
        self.qpos, self.qvel = self.sims.bind("qpos"), self.sims.bind("qvel")
        self.ctrl = self.sims.bind("ctrl")
        self.physics: Physics | None = None
        for i in range(len(envs)):
            self.load(i)

    def load(self, i: int) -> None:
        """Env i's state (as its ``reset`` left it) into the batch."""
        self._get(self.models[i], self.datas[i], self.sims.state[i], self.integration)

    def store(self, i: int) -> None:
        """The batch's state of env i back into its ``data``."""
        self._set(self.models[i], self.datas[i], self.sims.state[i], self.integration)

    def advance(self, ids: np.ndarray | None, acts: np.ndarray) -> np.ndarray:
        """Step the envs ``ids`` (None: all) with ``acts``; their x positions before, (k,)."""
        if acts.shape[1:] != self.shape:
            # MujocoEnv.do_simulation's check, made once for the batch
            raise ValueError(f"Action dimension mismatch. Expected {self.shape}, "
                             f"found {acts.shape[1:]}")  # fmt: skip
        sel = slice(None) if ids is None else ids
        x0 = self.qpos[sel, 0].copy()  # a view of the state when sel is a slice
        self.ctrl[sel] = acts
        self.sims.step(ids, nstep=self.frame_skip)
        return x0

    def __call__(
        self, idx: np.ndarray, acts: np.ndarray, cur: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step envs ``idx`` (sorted) with ``acts``, writing their observations into ``cur``."""
        ids = None if len(idx) == len(self.datas) else idx.astype(np.int32)
        assert self.physics is not None
        return self.physics(ids, acts, cur)


def _ctrl_costs(weight: float, acts: np.ndarray) -> np.ndarray:
    """``weight * np.sum(np.square(action))`` of every row (the same reduction per row)."""
    return weight * np.add.reduce(np.square(acts), axis=1)


def _half_cheetah(envs: Sequence[gymnasium.Env]) -> BatchStep:
    """``HalfCheetahEnv.step`` of many envs; never terminates."""
    env, engine = envs[0], BatchStep(envs)
    w_fwd, w_ctrl, dt = env._forward_reward_weight, env._ctrl_cost_weight, engine.dt
    skip = int(env._exclude_current_positions_from_observation)
    qpos, qvel, nq = engine.qpos, engine.qvel, engine.nq

    def physics(ids, acts, cur):
        x0 = engine.advance(ids, acts)
        sel = slice(None) if ids is None else ids
        q = qpos[sel]
        x_velocity = (q[:, 0] - x0) / dt
        cur[sel, : nq - skip] = q[:, skip:]
        cur[sel, nq - skip :] = qvel[sel]
        reward = w_fwd * x_velocity - _ctrl_costs(w_ctrl, acts)
        return reward, np.zeros(len(q), bool)

    engine.physics = physics
    return engine


def _hopper_or_walker(envs: Sequence[gymnasium.Env]) -> BatchStep:
    """``HopperEnv.step`` or ``Walker2dEnv.step`` of many envs (see ``fast_step``'s)."""
    env, engine = envs[0], BatchStep(envs)
    qpos, qvel, nq, dt = engine.qpos, engine.qvel, engine.nq, engine.dt
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    hopper = hasattr(env, "_healthy_state_range")
    lo_s, hi_s = getattr(env, "_healthy_state_range", (-np.inf, np.inf))
    lo_z, hi_z = env._healthy_z_range
    lo_a, hi_a = env._healthy_angle_range
    skip, stop = int(env._exclude_current_positions_from_observation), env._terminate_when_unhealthy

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
        reward = (w_fwd * x_velocity + healthy * w_alive) - _ctrl_costs(w_ctrl, acts)
        return reward, ~healthy & bool(stop)

    engine.physics = physics
    return engine


class LoopStep:
    """``BatchStep``'s contract on the envs' own MjData: each stepped in turn by MuJoCo's C call.

    For tasks whose observations read what only ``mj_rnePostConstraint`` computes (Ant's contact
    forces), which ``mujoco.batch`` does not run: per env ``ctrl``, ``mj_step``,
    ``mj_rnePostConstraint`` and the fields copied into one row each; everything else for the
    whole lockstep at once.  ``load`` and ``store`` have nothing to copy.
    """

    def __init__(self, envs: Sequence[gymnasium.Env], physics: Physics):
        self.physics, self.n = physics, len(envs)

    def load(self, i: int) -> None:
        """Nothing: the env's own data is the state."""

    def store(self, i: int) -> None:
        """Nothing: the env's own data is the state."""

    def __call__(
        self, idx: np.ndarray, acts: np.ndarray, cur: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step envs ``idx`` (sorted) with ``acts``, writing their observations into ``cur``."""
        return self.physics(idx, acts, cur)


def _ant(envs: Sequence[gymnasium.Env]) -> LoopStep:
    """``AntEnv.step`` of many envs (see ``fast_step``'s)."""
    import mujoco

    env, model = envs[0], envs[0].model
    models, datas = [e.model for e in envs], [e.data for e in envs]
    qposes, qvels = [d.qpos for d in datas], [d.qvel for d in datas]
    ctrls, xposes, cfrcs = (
        [d.ctrl for d in datas],
        [d.xpos for d in datas],
        [d.cfrc_ext for d in datas],
    )
    step, rne, n, dt, shape = (
        mujoco.mj_step,
        mujoco.mj_rnePostConstraint,
        env.frame_skip,
        env.dt,
        (model.nu,),
    )
    k = len(envs)
    qp, qv, cf = np.empty((k, model.nq)), np.empty((k, model.nv)), np.empty((k, model.nbody, 6))
    x0, x1 = np.empty(k), np.empty(k)
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    w_contact, (lo_c, hi_c), (lo_z, hi_z) = (
        env._contact_cost_weight, env._contact_force_range, env._healthy_z_range)  # fmt: skip
    body = model.body(env._main_body).id
    skip = 2 * int(env._exclude_current_positions_from_observation)
    stop, with_cfrc = env._terminate_when_unhealthy, env._include_cfrc_ext_in_observation

    def physics(
        idx: np.ndarray, acts: np.ndarray, cur: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if acts.shape[1:] != shape:
            raise ValueError(f"Action dimension mismatch. Expected {shape}, found {acts.shape[1:]}")
        m = len(idx)
        for j, i in enumerate(idx.tolist()):
            xpos, data = xposes[i], datas[i]
            x0[j] = xpos[body, 0]
            ctrls[i][:] = acts[j]
            step(models[i], data, n)
            rne(models[i], data)
            x1[j] = xpos[body, 0]
            qp[j], qv[j], cf[j] = qposes[i], qvels[i], cfrcs[i]
        q, v = qp[:m], qv[:m]
        x_velocity = (x1[:m] - x0[:m]) / dt
        contact = np.minimum(np.maximum(cf[:m], lo_c), hi_c)
        parts = (q[:, skip:], v, contact[:, 1:].reshape(m, -1)) if with_cfrc else (q[:, skip:], v)
        cur[idx] = np.concatenate(parts, axis=1)
        # np.isfinite(state_vector()).all(), then z = state_vector()[2], as fast_step's
        z = q[:, 2]
        healthy = (
            np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1) & (lo_z <= z) & (z <= hi_z)
        )
        rewards = x_velocity * w_fwd + healthy * w_alive
        costs = _ctrl_costs(w_ctrl, acts) + _ctrl_costs(w_contact, contact.reshape(m, -1))
        return rewards - costs, ~healthy & bool(stop)

    return LoopStep(envs, physics)


def _builders() -> dict[type, Callable[[Sequence[gymnasium.Env]], BatchStep | LoopStep]]:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

    return {HalfCheetahEnv: _half_cheetah, HopperEnv: _hopper_or_walker,
            Walker2dEnv: _hopper_or_walker, AntEnv: _ant}  # fmt: skip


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
