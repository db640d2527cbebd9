"""``batch_step``'s contract for Ant: each env's own MjData, the rest all at once.

Ant's observations and rewards read what only ``mj_rnePostConstraint`` computes (the bodies'
contact forces), which ``mujoco.batch`` does not run.  ``LoopStep`` therefore steps each env's
own MjData in turn with MuJoCo's C calls (``ctrl``, ``mj_step``, ``mj_rnePostConstraint``, as
``MujocoEnv.do_simulation``) and copies the fields the task reads into one row each; the
observations, rewards and terminations of the whole lockstep are then one numpy call each, the
same IEEE operations in the same order as ``AntEnv.step`` (a row-wise ``np.add.reduce`` is the
same reduction as one env's ``np.sum``).  ``tests/sim/test_batch_step.py`` compares every step
with ``env.step``: the observations, rewards, terminations and the whole integration state,
byte for byte.

Humanoid keeps the per-env ``fast_step``: a loop step like this one, byte for byte too, sampled
slower than it in both runs of ``benchmarks/physics.py`` (2,456 and 2,489 env steps/s against
3,484 and 2,933; ``results/benchmarks/physics_loop.md``, ``physics_humanoid.md``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium
import numpy as np

Physics = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(idx, acts, cur) -> (rewards, terminated): step envs ``idx``, observations into ``cur``."""


def ctrl_costs(weight: float, acts: np.ndarray) -> np.ndarray:
    """``weight * np.sum(np.square(x))`` of every row of ``acts`` (the same reduction per row)."""
    return weight * np.add.reduce(np.square(acts), axis=1)


def check_shape(shape: tuple[int, ...], acts: np.ndarray) -> None:
    """``MujocoEnv.do_simulation``'s action check, made once for the lockstep."""
    if acts.shape[1:] != shape:
        raise ValueError(f"Action dimension mismatch. Expected {shape}, found {acts.shape[1:]}")


def _simulation(env: gymnasium.Env) -> tuple[Callable, Callable, int, float, tuple[int]]:
    """``do_simulation``'s pieces: mj_step, mj_rnePostConstraint, frame_skip, dt, ctrl's shape."""
    import mujoco  # here, not at the top: classic control never needs MuJoCo

    return mujoco.mj_step, mujoco.mj_rnePostConstraint, env.frame_skip, env.dt, (env.model.nu,)


class LoopStep:
    """One task's step of many envs on their own MjData: ``step(idx, acts, cur)``.

    ``idx``: sorted env indices; ``acts``: their (k, act_dim) float64 actions; ``cur``: the
    sampler's (n_envs, obs_dim) observations, whose rows ``idx`` are overwritten with the new
    ones.  ``load(i)`` after each reset of env i (nothing to do: the env's data is the state).
    """

    def __init__(self, physics: Physics):
        self.physics = physics

    def load(self, i: int) -> None:
        """Nothing: the env's own data is the state."""

    def __call__(
        self, idx: np.ndarray, acts: np.ndarray, cur: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step envs ``idx`` (sorted) with ``acts``, writing their observations into ``cur``."""
        return self.physics(idx, acts, cur)


def ant(envs: Sequence[gymnasium.Env]) -> LoopStep:
    """``AntEnv.step`` of many envs (see ``fast_step``'s)."""
    env, model = envs[0], envs[0].model
    models, datas = [e.model for e in envs], [e.data for e in envs]
    qposes, qvels = [d.qpos for d in datas], [d.qvel for d in datas]
    ctrls, xposes = [d.ctrl for d in datas], [d.xpos for d in datas]
    cfrcs = [d.cfrc_ext for d in datas]
    step, rne, n, dt, shape = _simulation(env)
    k = len(envs)
    qp, qv, cf = np.empty((k, model.nq)), np.empty((k, model.nv)), np.empty((k, model.nbody, 6))
    x0, x1 = np.empty(k), np.empty(k)
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    w_contact, (lo_c, hi_c), (lo_z, hi_z) = (
        env._contact_cost_weight, env._contact_force_range, env._healthy_z_range)  # fmt: skip
    body = model.body(env._main_body).id
    skip = 2 * int(env._exclude_current_positions_from_observation)
    stop, with_cfrc = env._terminate_when_unhealthy, env._include_cfrc_ext_in_observation

    def physics(idx, acts, cur):  # a Physics
        check_shape(shape, acts)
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
        costs = ctrl_costs(w_ctrl, acts) + ctrl_costs(w_contact, contact.reshape(m, -1))
        return rewards - costs, ~healthy & bool(stop)

    return LoopStep(physics)
