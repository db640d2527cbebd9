"""The classic-control fast steps give env.step's numbers byte for byte.

Whole batches with and without them: tests/sim/test_fast_step.py.
"""

import numpy as np
import pytest

from imitate.registry.tasks import get_task
from imitate.sim.envs import make_raw_env
from imitate.sim.fast_step import fast_step


def test_cartpoles_every_step_matches_env_step_byte_for_byte():
    task = get_task("cartpole")
    ref, env = make_raw_env(task), make_raw_env(task)
    step = fast_step(env)
    rng = np.random.default_rng(3)
    seed, falls = 0, 0
    ref.reset(seed=seed), env.reset(seed=seed)
    for t in range(5000):
        a = int(rng.integers(0, 2)) if t % 7 else 1  # runs of one side make the pole fall
        o_ref, r_ref, term_ref, _, _ = ref.step(a)
        o, r, term = step(a)
        assert o.astype(np.float32).tobytes() == o_ref.tobytes(), t
        assert env.state.tobytes() == ref.state.tobytes(), t
        assert (r, term) == (r_ref, term_ref), t
        falls += term_ref
        if term_ref:
            seed += 1
            ref.reset(seed=seed), env.reset(seed=seed)
    assert falls >= 50, falls
    with pytest.raises(AssertionError, match="invalid"):
        step(2)  # as env.step's assertion on the action space


def test_acrobots_every_step_matches_env_step_byte_for_byte():
    task = get_task("acrobot")
    ref, env = make_raw_env(task), make_raw_env(task)
    step = fast_step(env)
    rng = np.random.default_rng(4)
    seed, ends, wraps, bounds = 0, 0, 0, 0
    ref.reset(seed=seed), env.reset(seed=seed)
    for t in range(6000):
        if t % 1000 == 500:  # near the wrap and past the velocity bounds
            ref.state = np.array([3.14, -3.14, 12.6, -28.3]) * rng.uniform(0.95, 1.05, 4)
            env.state = ref.state.copy()
        # pumping with the first link's swing reaches the goal height; random steps mix it
        a = int(rng.integers(0, 3)) if t % 5 == 0 else (2 if ref.state[2] > 0 else 0)
        before = ref.state.copy()
        o_ref, r_ref, term_ref, _, _ = ref.step(a)
        o, r, term = step(a)
        assert o.dtype == o_ref.dtype and o.tobytes() == o_ref.tobytes(), t
        assert env.state.dtype == ref.state.dtype and env.state.tobytes() == ref.state.tobytes()
        assert (r, term) == (r_ref, term_ref), t
        wraps += bool(np.abs(before[:2] + 0.2 * before[2:]).max() > np.pi)
        bounds += bool(np.abs(ref.state[2:]).max() in (4 * np.pi, 9 * np.pi))
        ends += term_ref
        if term_ref or (t + 1) % 500 == 0:
            seed += 1
            ref.reset(seed=seed), env.reset(seed=seed)
    assert ends >= 5 and wraps >= 20 and bounds >= 10, (ends, wraps, bounds)
    with pytest.raises(IndexError):
        step(3)  # as env.step's AVAIL_TORQUE[3]
    noisy = make_raw_env(task)
    noisy.torque_noise_max = 0.1  # noise draws from the env's generator: env.step
    assert fast_step(noisy) is None


def test_mountain_cars_every_step_matches_env_step_byte_for_byte():
    task = get_task("mountaincar")
    ref, env = make_raw_env(task), make_raw_env(task)
    step = fast_step(env)
    rng = np.random.default_rng(5)
    seed, goals, walls, tops = 0, 0, 0, 0
    ref.reset(seed=seed), env.reset(seed=seed)
    for t in range(8000):
        # pushing with the velocity swings the car up to the goal; random steps mix it
        v = ref.state[1]
        a = int(rng.integers(0, 3)) if t % 4 == 0 else (2 if v >= 0 else 0)
        if t % 1000 == 999:  # full throttle left, into the wall
            a = 0
        if t % 1000 == 500:  # at the speed bound, either way
            ref.state = np.array([-0.5, 0.0699 * (1 if t % 2000 else -1)])
            env.state = ref.state.copy()
        o_ref, r_ref, term_ref, _, _ = ref.step(a)
        o, r, term = step(a)
        assert o.dtype == o_ref.dtype and o.tobytes() == o_ref.tobytes(), t
        assert np.array(env.state).tobytes() == np.array(ref.state).tobytes(), t
        assert (r, term) == (r_ref, term_ref) and type(term) is bool, t
        walls += bool(ref.state[0] == env.unwrapped.min_position)
        tops += bool(abs(ref.state[1]) == env.unwrapped.max_speed)
        goals += term_ref
        if term_ref or (t + 1) % 400 == 0:
            seed += 1
            ref.reset(seed=seed), env.reset(seed=seed)
    assert goals >= 5 and walls >= 3 and tops >= 4, (goals, walls, tops)
    with pytest.raises(AssertionError, match="invalid"):
        step(3)  # as env.step's assertion on the action space
