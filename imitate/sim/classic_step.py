"""Gymnasium's CartPole, Acrobot and MountainCar ``step``, without their overhead, bit for bit.

The classic-control half of ``fast_step`` (which picks these for the exact env classes, on the
Gymnasium releases it verified): the same arithmetic in the same order, returning what the
sampler keeps.  ``tests/sim/test_fast_step.py`` compares every step with ``env.step``.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np

from imitate.sim.fast_step import StepFn


def cartpole(env: gymnasium.Env) -> StepFn:
    """``CartPoleEnv.step``: the same numpy scalar arithmetic, returning the float64 state.

    The sampler stores observations as float32, as Gymnasium's ``np.array(state, float32)``
    casts them; only the attribute lookups, the render check and that copy are saved.
    """
    g, mp, total, length = env.gravity, env.masspole, env.total_mass, env.length
    pml, fmag, tau = env.polemass_length, env.force_mag, env.tau
    euler = env.kinematics_integrator == "euler"
    xt, tt, sutton = env.x_threshold, env.theta_threshold_radians, env._sutton_barto_reward
    contains = env.action_space.contains
    cos, sin, square, array, f64 = np.cos, np.sin, np.square, np.array, np.float64

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        if not contains(action):
            raise AssertionError(f"{action!r} ({type(action)}) invalid")
        if env.state is None:
            raise AssertionError("Call reset before using step method.")
        x, x_dot, theta, theta_dot = env.state
        force = fmag if action == 1 else -fmag
        costheta = cos(theta)
        sintheta = sin(theta)
        temp = (force + pml * square(theta_dot) * sintheta) / total
        thetaacc = (g * sintheta - costheta * temp) / (
            length * (4.0 / 3.0 - mp * square(costheta) / total)
        )
        xacc = temp - pml * thetaacc * costheta / total
        if euler:
            x = x + tau * x_dot
            x_dot = x_dot + tau * xacc
            theta = theta + tau * theta_dot
            theta_dot = theta_dot + tau * thetaacc
        else:  # semi-implicit euler
            x_dot = x_dot + tau * xacc
            x = x + tau * x_dot
            theta_dot = theta_dot + tau * thetaacc
            theta = theta + tau * theta_dot
        env.state = state = array((x, x_dot, theta, theta_dot), dtype=f64)
        terminated = bool(x < -xt or x > xt or theta < -tt or theta > tt)
        if not terminated:
            reward = 0.0 if sutton else 1.0
        elif env.steps_beyond_terminated is None:
            env.steps_beyond_terminated = 0  # the pole just fell
            reward = -1.0 if sutton else 1.0
        else:  # stepped after the end (the sampler never does): Gymnasium's count, no warning
            env.steps_beyond_terminated += 1
            reward = -1.0 if sutton else 0.0
        return state, reward, terminated

    return step


def acrobot(env: gymnasium.Env) -> StepFn | None:
    """``AcrobotEnv.step``: its 4th-order Runge-Kutta step written out for the one state.

    Gymnasium's ``rk4`` builds arrays for each of its four derivative calls and its ``step``
    appends the torque to the state; here the same IEEE operations run on the five numbers
    in the same order (each of ``rk4``'s elementwise array operations is the one scalar
    operation per element) on Python floats, IEEE doubles as numpy's float64 scalars are but
    several times cheaper to add and multiply, with numpy's own ``cos`` and ``sin``, so the
    state after each step is Gymnasium's bit for bit.  The torque, a state element whose
    derivative is 0, passes through unchanged, as in ``rk4``.  Sampling Acrobot is its
    physics: Gymnasium's step cost about 300 µs here, this one a few tens.  None with torque
    noise, which draws from the env's generator: ``env.step`` steps that env.
    """
    if env.torque_noise_max > 0:
        return None
    m1, m2, l1, lc1 = env.LINK_MASS_1, env.LINK_MASS_2, env.LINK_LENGTH_1, env.LINK_COM_POS_1
    lc2, i1, i2, g = env.LINK_COM_POS_2, env.LINK_MOI, env.LINK_MOI, 9.8
    book, torques, dt = env.book_or_nips != "nips", env.AVAIL_TORQUE, env.dt - 0
    dt2, dt6 = dt / 2.0, dt / 6.0
    max1, max2, pi = env.MAX_VEL_1, env.MAX_VEL_2, np.pi
    np_cos, np_sin, array, f64, f32 = np.cos, np.sin, np.array, np.float64, np.float32

    def cos(x: float) -> float:
        return float(np_cos(x))

    def sin(x: float) -> float:
        return float(np_sin(x))

    def derivs(theta1, theta2, dtheta1, dtheta2, a):  # noqa: ANN001, ANN202  (AcrobotEnv._dsdt)
        c2, s2 = cos(theta2), sin(theta2)
        d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
        d2 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
        phi2 = m2 * lc2 * g * cos(theta1 + theta2 - pi / 2.0)
        phi1 = (
            -m2 * l1 * lc2 * dtheta2**2 * s2
            - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * s2
            + (m1 * lc1 + m2 * l1) * g * cos(theta1 - pi / 2)
            + phi2
        )
        if book:
            ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * s2 - phi2) / (
                m2 * lc2**2 + i2 - d2**2 / d1
            )
        else:
            ddtheta2 = (a + d2 / d1 * phi1 - phi2) / (m2 * lc2**2 + i2 - d2**2 / d1)
        ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
        return dtheta1, dtheta2, ddtheta1, ddtheta2

    def wrap(x):  # noqa: ANN001, ANN202  (acrobot.wrap(x, -pi, pi))
        while x > pi:
            x = x - (pi - -pi)
        while x < -pi:
            x = x + (pi - -pi)
        return x

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        if env.state is None:
            raise AssertionError("Call reset before using AcrobotEnv object.")
        y = env.state.tolist()  # float32 after a reset: exact in float64, as np.append makes it
        a = float(torques[action])  # np.append casts the torque to float64
        k1 = derivs(*y, a)
        k2 = derivs(*(y[j] + dt2 * k1[j] for j in range(4)), a)
        k3 = derivs(*(y[j] + dt2 * k2[j] for j in range(4)), a)
        k4 = derivs(*(y[j] + dt * k3[j] for j in range(4)), a)
        ns = [y[j] + dt6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]) for j in range(4)]
        ns[0], ns[1] = wrap(ns[0]), wrap(ns[1])
        ns[2] = min(max(ns[2], -max1), max1)
        ns[3] = min(max(ns[3], -max2), max2)
        env.state = array(ns, dtype=f64)
        c0 = cos(ns[0])
        terminated = bool(-c0 - cos(ns[1] + ns[0]) > 1.0)
        obs = array([c0, sin(ns[0]), cos(ns[1]), sin(ns[1]), ns[2], ns[3]], dtype=f32)
        return obs, (-1.0 if not terminated else 0.0), terminated

    return step


def mountain_car(env: gymnasium.Env) -> StepFn:
    """``MountainCarEnv.step`` on Python floats: the same IEEE operations in the same order.

    Gymnasium's step does a few additions on numpy float64 scalars and clips each with
    ``np.clip``, whose dispatch costs several times the arithmetic; Python floats are the same
    IEEE doubles and ``min(max(v, lo), hi)`` is ``np.clip``'s result for every number (the
    bounds are nonzero, so no signed zero can differ).  ``math.cos`` is Gymnasium's own.
    """
    force, neg_g, max_speed = env.force, -env.gravity, env.max_speed
    lo, hi, goal, goal_v = env.min_position, env.max_position, env.goal_position, env.goal_velocity
    contains, cos, array, f32 = env.action_space.contains, math.cos, np.array, np.float32

    def step(action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        if not contains(action):
            raise AssertionError(f"{action!r} ({type(action)}) invalid")
        state = env.state
        # a float64 array after a reset (whose elements tolist() gives exactly), a pair after
        position, velocity = state if type(state) is tuple else state.tolist()
        velocity = velocity + ((action - 1) * force + cos(3 * position) * neg_g)
        velocity = min(max(velocity, -max_speed), max_speed)
        position = min(max(position + velocity, lo), hi)
        if position == lo and velocity < 0:
            velocity = 0.0
        env.state = (position, velocity)
        terminated = position >= goal and velocity >= goal_v
        return array((position, velocity), dtype=f32), -1.0, terminated

    return step


def classic_step(env: gymnasium.Env) -> StepFn | None:
    """The fast ``step`` of an unwrapped CartPole, Acrobot or MountainCar env, or None.

    None for another class, and for Acrobot with torque noise (drawn from the env's generator).
    """
    from gymnasium.envs.classic_control.acrobot import AcrobotEnv
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv
    from gymnasium.envs.classic_control.mountain_car import MountainCarEnv

    if type(env) is CartPoleEnv:
        return cartpole(env)
    if type(env) is AcrobotEnv:
        return acrobot(env)
    if type(env) is MountainCarEnv:
        return mountain_car(env)
    return None
