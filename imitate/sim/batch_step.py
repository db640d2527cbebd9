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

Ant, Humanoid and Reacher keep the per-env ``fast_step``: their observations or rewards read
fields that the batch does not compute after a step (``cfrc_ext``, ``xpos``), and on Ant and
Humanoid the physics dominates the step anyway (``results/benchmarks/physics.md``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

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


def _builders() -> dict[type, Callable[[Sequence[gymnasium.Env]], BatchStep]]:
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

    return {HalfCheetahEnv: _half_cheetah, HopperEnv: _hopper_or_walker,
            Walker2dEnv: _hopper_or_walker}  # fmt: skip


def batch_step(envs: Sequence[gymnasium.Env]) -> BatchStep | None:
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


def pending_steps(done_len: list[int], t_active: np.ndarray, horizon: int) -> float:
    """The pairs the running episodes will still add, at the mean finished length.

    ``done_len``: [sum, count] of the finished episodes' lengths; ``t_active``: the running
    episodes' steps so far.  The sampler starts an episode only while steps + this < its quota,
    so a batch overshoots ``min_steps`` by about one episode, not one per env.
    """
    mean_len = done_len[0] / done_len[1] if done_len[1] else horizon
    return np.maximum(mean_len - t_active, 1.0).sum()


Pieces = tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]],
               list[tuple[int, int, bool, np.ndarray]]]  # fmt: skip


def collect(step: BatchStep, envs: Sequence[gymnasium.Env], task: Any, actor: Any,
            seq: np.random.SeedSequence, min_steps: int | None,
            episodes: int | None) -> Pieces | None:  # fmt: skip
    """``Sampler._collect`` with every lockstep's envs stepped by ``step``: the same pieces.

    The same seeds, the same actor calls, and the same decisions at the same points: where
    the one-by-one loop ends env i's episode at position j of a lockstep, it asks whether to
    start another with the steps and step counters it has then (those of the envs before j
    already advanced, the others not), and so does this.  Returns None, before stepping
    anything, if the actor's first actions are not a float64 (k, act_dim) array: then the
    sampler steps env by env (Gymnasium's control cost of other dtypes differs).
    """
    n_envs, horizon, obs_dim, act_dim = len(envs), task.horizon, task.obs_dim, task.act_dim
    rng = np.random.default_rng(seq)
    env_seeds = seq.spawn(1)[0].generate_state(n_envs)
    # row i * horizon + t holds env i's step t
    obs_buf = np.zeros((n_envs * horizon, obs_dim), np.float32)
    act_buf = np.zeros((n_envs * horizon, act_dim), np.float64)
    rew_buf = np.zeros(n_envs * horizon, np.float64)
    base = np.arange(n_envs, dtype=np.int64) * horizon
    cur = np.zeros((n_envs, obs_dim), np.float32)
    t = np.zeros(n_envs, np.int64)
    active = np.zeros(n_envs, bool)
    out: list[tuple[int, int, bool, np.ndarray]] = []
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    done_len = [0, 0]
    started = steps = 0

    def want_more() -> bool:
        if min_steps is None:
            return started < episodes
        return steps + pending_steps(done_len, t[active], horizon) < min_steps

    def start(i: int, first: bool) -> None:
        nonlocal started
        obs, _ = envs[i].reset(seed=int(env_seeds[i]) if first else None)
        step.load(i)
        cur[i] = obs
        t[i] = 0
        active[i] = True
        started += 1

    def finish(i: int, n: int, term: bool) -> None:
        rows = slice(i * horizon, i * horizon + n)
        pieces.append((obs_buf[rows].copy(), act_buf[rows].copy(), rew_buf[rows].copy()))
        out.append((i, n, term, cur[i].copy()))
        active[i] = False
        done_len[0] += n
        done_len[1] += 1
        if want_more():
            start(i, first=False)

    for i in range(n_envs):
        if want_more():
            start(i, first=True)
    first, idx, at = True, np.flatnonzero(active), base[active]
    while len(idx):
        obs = cur[idx]
        acts = actor(obs, rng)
        if not (type(acts) is np.ndarray and acts.dtype == np.float64
                and acts.shape == (len(idx), act_dim)):  # fmt: skip
            if first:
                return None
            raise ValueError("the actor's actions changed type or shape within a batch")
        first = False
        ti = t[idx]
        pos = at + ti
        obs_buf[pos] = obs
        act_buf[pos] = acts
        rewards, terms = step(idx, acts, cur)
        rew_buf[pos] = rewards
        ends = np.flatnonzero(terms | (ti >= horizon - 1))
        if not len(ends):  # the set of running envs is unchanged
            t[idx] = ti + 1
            steps += len(idx)
            continue
        # the one-by-one loop's order: envs before each ending one have advanced already
        before, done_to = steps, 0
        for j in ends.tolist():
            t[idx[done_to : j + 1]] = ti[done_to : j + 1] + 1
            done_to, steps = j + 1, before + j + 1
            finish(int(idx[j]), int(ti[j]) + 1, bool(terms[j]))
        t[idx[done_to:]] = ti[done_to:] + 1
        steps = before + len(idx)
        idx = np.flatnonzero(active)
        at = base[idx]
    return pieces, out
