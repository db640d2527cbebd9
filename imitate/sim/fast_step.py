"""Gymnasium's MuJoCo v5 ``step``, without its Python overhead, bit for bit.

CartPole's, Acrobot's and MountainCar's are in ``classic_step``; ``fast_step`` picks them.

On the lighter MuJoCo tasks Gymnasium's ``step`` spends about as long in Python (bodies looked
up by name, the healthy check made twice, a state vector built for it, the info dict) as MuJoCo
spends simulating (``benchmarks/physics.py``).  ``fast_step(env)`` returns a function that
does the same arithmetic, in the same order, on the same MuJoCo data, and returns only what the
sampler keeps: the observation, the reward and ``terminated``.  It reads every setting (reward
weights, ranges, observation flags) from the env itself.

It is used only for the exact env classes below and only on the Gymnasium releases whose
source it was checked against (``VERIFIED_GYMNASIUM``); anywhere else it returns None and the
sampler calls ``env.step``.  ``tests/sim/test_fast_step.py`` compares every step with
``env.step`` byte for byte (resets and falls included), and ``tests/test_golden.py`` whole runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium
import numpy as np

StepFn = Callable[[np.ndarray], tuple[np.ndarray, float, bool]]
"""action -> (observation, reward, terminated), as ``env.step`` gives them."""

VERIFIED_GYMNASIUM = ("1.4.0",)
"""Gymnasium releases whose v5 ``step`` code the functions below were written from."""

CARTPOLE = "gymnasium.envs.classic_control.cartpole"
ACROBOT = "gymnasium.envs.classic_control.acrobot"
MOUNTAIN_CAR = "gymnasium.envs.classic_control.mountain_car"


def _sum(x: np.ndarray) -> np.floating:
    """``np.sum(x)`` (and ``x.sum()``): the same reduction, without numpy's dispatch layers."""
    return np.add.reduce(x, axis=None)


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip(x, lo, hi)`` of a float array: its ufunc is min(max(x, lo), hi), NaN kept."""
    return np.minimum(np.maximum(x, lo), hi)


def _simulate(env: gymnasium.Env) -> Callable[[np.ndarray], None]:
    """``MujocoEnv.do_simulation(action, frame_skip)``: the shape check, ctrl, mj_step, rne."""
    import mujoco  # here, not at the top: classic control never needs MuJoCo

    model, data, n = env.model, env.data, env.frame_skip
    shape, ctrl = (model.nu,), data.ctrl
    step, rne = mujoco.mj_step, mujoco.mj_rnePostConstraint

    def simulate(action: np.ndarray) -> None:
        got = action.shape if type(action) is np.ndarray else np.shape(action)
        if got != shape:
            raise ValueError(f"Action dimension mismatch. Expected {shape}, found {got}")
        ctrl[:] = action
        step(model, data, n)
        rne(model, data)

    return simulate


def _hopper_or_walker(env: gymnasium.Env) -> StepFn:
    """``Hopper-v5``'s or ``Walker2d-v5``'s step (``HopperEnv.step``, ``Walker2dEnv.step``).

    They differ only in the healthy check: Hopper's also bounds every state but x and z.
    """
    data, simulate, dt = env.data, _simulate(env), env.dt
    qpos, qvel = data.qpos, data.qvel  # views of MjData's buffers, which resets write in place
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    lo_s, hi_s = getattr(env, "_healthy_state_range", (-np.inf, np.inf))
    lo_z, hi_z = env._healthy_z_range
    lo_a, hi_a = env._healthy_angle_range
    skip, stop = int(env._exclude_current_positions_from_observation), env._terminate_when_unhealthy
    hopper = hasattr(env, "_healthy_state_range")

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        x_before = qpos[0]
        simulate(action)
        x_velocity = (qpos[0] - x_before) / dt
        obs = np.concatenate((qpos[skip:], _clip(qvel, -10.0, 10.0)))
        z, angle = qpos[1], qpos[2]
        healthy = (lo_z < z < hi_z) and (lo_a < angle < hi_a)
        if hopper and healthy:
            # np.all(lo < state < hi) over state_vector()[2:]: the same comparisons, made on
            # Python floats (a tenth of the time of numpy's on ten numbers)
            healthy = all(lo_s < x < hi_s for x in qpos.tolist()[2:] + qvel.tolist())
        # healthy * w_alive: the same float whether healthy is a bool or numpy's bool
        reward = (w_fwd * x_velocity + healthy * w_alive) - w_ctrl * _sum(np.square(action))
        return obs, reward, (not healthy) and stop

    return step


def _half_cheetah(env: gymnasium.Env) -> StepFn:
    """``HalfCheetah-v5``'s step (``half_cheetah_v5.HalfCheetahEnv.step``); never terminates."""
    data, simulate, dt = env.data, _simulate(env), env.dt
    qpos, qvel = data.qpos, data.qvel
    w_fwd, w_ctrl = env._forward_reward_weight, env._ctrl_cost_weight
    skip = int(env._exclude_current_positions_from_observation)

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        x_before = qpos[0]
        simulate(action)
        x_velocity = (qpos[0] - x_before) / dt
        obs = np.concatenate((qpos[skip:], qvel))
        return obs, w_fwd * x_velocity - w_ctrl * _sum(np.square(action)), False

    return step


def _reacher(env: gymnasium.Env) -> StepFn:
    """``Reacher-v5``'s step (``reacher_v5.ReacherEnv.step``); never terminates."""
    data, simulate = env.data, _simulate(env)
    qpos, qvel, xpos = data.qpos, data.qvel, data.xpos
    w_dist, w_ctrl = env._reward_dist_weight, env._reward_control_weight
    tip, target = env.model.body("fingertip").id, env.model.body("target").id

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        simulate(action)
        vec = xpos[tip] - xpos[target]
        theta = qpos[:2]
        obs = np.concatenate([np.cos(theta), np.sin(theta), qpos[2:], qvel[:2], vec[:2]])
        # np.linalg.norm of a float 1-d vector is sqrt(x.dot(x)), without its checks
        reward = -np.sqrt(vec.dot(vec)) * w_dist + -_sum(np.square(action)) * w_ctrl
        return obs, reward, False

    return step


def _ant(env: gymnasium.Env) -> StepFn:
    """``Ant-v5``'s step (``ant_v5.AntEnv.step``)."""
    data, simulate, dt = env.data, _simulate(env), env.dt
    qpos, qvel, xpos, cfrc_ext = data.qpos, data.qvel, data.xpos, data.cfrc_ext
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    w_contact = env._contact_cost_weight
    lo_c, hi_c = env._contact_force_range
    lo_z, hi_z = env._healthy_z_range
    body = env.model.body(env._main_body).id
    skip, stop = (
        2 * int(env._exclude_current_positions_from_observation),
        env._terminate_when_unhealthy,
    )
    cfrc = env._include_cfrc_ext_in_observation

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        # Gymnasium divides the xy displacement by dt and keeps x: the same x, elementwise
        x_before = xpos[body, 0]
        simulate(action)
        x_velocity = (xpos[body, 0] - x_before) / dt
        contact = _clip(cfrc_ext, lo_c, hi_c)
        parts = (qpos[skip:], qvel, contact[1:].ravel()) if cfrc else (qpos[skip:], qvel)
        obs = np.concatenate(parts)
        # np.isfinite(state_vector()).all(), on Python floats; then z = state_vector()[2]
        finite = all(map(math.isfinite, qpos.tolist())) and all(map(math.isfinite, qvel.tolist()))
        healthy = finite and lo_z <= qpos[2] <= hi_z
        rewards = x_velocity * w_fwd + healthy * w_alive
        costs = w_ctrl * _sum(np.square(action)) + w_contact * _sum(np.square(contact))
        return obs, rewards - costs, (not healthy) and stop

    return step


def _humanoid(env: gymnasium.Env) -> StepFn:
    """``Humanoid-v5``'s step (``humanoid_v5.HumanoidEnv.step``).

    Its physics is the heaviest, so the Python saved (the info dict, ``np.linalg.norm``, the
    tendon copies, the healthy check made twice) is a smaller share than on the other tasks.
    """
    model, data, simulate, dt = env.model, env.data, _simulate(env), env.dt
    qpos, qvel, ctrl, xipos = data.qpos, data.qvel, data.ctrl, data.xipos
    cinert, cvel, qfrc, cfrc_ext = data.cinert, data.cvel, data.qfrc_actuator, data.cfrc_ext
    mass = model.body_mass
    total = mass.sum()  # humanoid_v5.mass_center's denominator, the same float every step
    w_fwd, w_ctrl, w_alive = env._forward_reward_weight, env._ctrl_cost_weight, env._healthy_reward
    w_contact = env._contact_cost_weight
    lo_cost, hi_cost = env._contact_cost_range
    lo_z, hi_z = env._healthy_z_range
    skip, stop = (
        2 * int(env._exclude_current_positions_from_observation),
        env._terminate_when_unhealthy,
    )
    parts = [(env._include_cinert_in_observation, cinert), (env._include_cvel_in_observation, cvel),
             (env._include_cfrc_ext_in_observation, cfrc_ext)]  # fmt: skip
    with_cinert, with_cvel, with_cfrc = (flag is True for flag, _ in parts)
    with_qfrc = env._include_qfrc_actuator_in_observation is True
    einsum = np.einsum

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        # mass_center: einsum("b,bj->j", mass, xipos) / mass.sum(), its x; as Gymnasium's
        x_before = (einsum("b,bj->j", mass, xipos) / total)[0]
        simulate(action)
        x_velocity = ((einsum("b,bj->j", mass, xipos) / total)[0] - x_before) / dt
        obs = np.concatenate((
            qpos[skip:], qvel,
            cinert[1:].ravel() if with_cinert else np.array([]),
            cvel[1:].ravel() if with_cvel else np.array([]),
            qfrc[6:] if with_qfrc else np.array([]),
            cfrc_ext[1:].ravel() if with_cfrc else np.array([]),
        ))  # fmt: skip
        healthy = lo_z < qpos[2] < hi_z
        rewards = w_fwd * x_velocity + healthy * w_alive
        contact = _clip(w_contact * _sum(np.square(cfrc_ext)), lo_cost, hi_cost)
        costs = w_ctrl * _sum(np.square(ctrl)) + contact
        return obs, rewards - costs, (not healthy) and stop

    return step


def _builders() -> dict[type, Callable[[gymnasium.Env], StepFn]]:
    from gymnasium.envs.mujoco.ant_v5 import AntEnv
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
    from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
    from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv
    from gymnasium.envs.mujoco.reacher_v5 import ReacherEnv
    from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

    return {HopperEnv: _hopper_or_walker, Walker2dEnv: _hopper_or_walker,
            HalfCheetahEnv: _half_cheetah, ReacherEnv: _reacher, AntEnv: _ant,
            HumanoidEnv: _humanoid}  # fmt: skip


def fast_step(env: gymnasium.Env) -> StepFn | None:
    """The bit-identical fast ``step`` of an unwrapped env, or None where there is none."""
    if gymnasium.__version__ not in VERIFIED_GYMNASIUM or getattr(env, "render_mode", None):
        return None
    module = type(env).__module__
    if module in (CARTPOLE, ACROBOT, MOUNTAIN_CAR):
        from imitate.sim import classic_step

        return classic_step.classic_step(env)
    if not module.startswith("gymnasium.envs.mujoco."):
        return None  # decided before anything imports MuJoCo
    build = _builders().get(type(env))
    return build(env) if build is not None else None
