"""fast_step gives env.step's numbers byte for byte; the sampler's batches are identical with it."""

import gymnasium
import numpy as np
import pytest

from imitate.learn.nets import make_policy
from imitate.registry.tasks import get_task
from imitate.sim.envs import make_raw_env
from imitate.sim.fast_step import fast_step
from imitate.sim.rollout import Sampler

pytestmark = pytest.mark.mujoco
FAST = ("hopper", "walker", "halfcheetah", "reacher", "ant", "humanoid")


@pytest.mark.parametrize("name", FAST)
def test_every_step_matches_env_step_byte_for_byte(name):
    task = get_task(name)
    ref, env = make_raw_env(task), make_raw_env(task)
    step = fast_step(env)
    assert step is not None
    rng = np.random.default_rng(7)
    lo, hi = env.action_space.low, env.action_space.high
    falls, seed = 0, 100
    ref.reset(seed=seed), env.reset(seed=seed)
    for t in range(3000):
        # small actions keep the walkers up for a while; large ones make them fall (and reset)
        scale = 0.2 if (t // 300) % 2 == 0 else 1.0
        a = rng.uniform(lo, hi) * scale
        o_ref, r_ref, term_ref, _, _ = ref.step(a)
        o, r, term = step(a)
        assert o.dtype == o_ref.dtype and o.tobytes() == o_ref.tobytes(), (name, t)
        assert np.float64(r).tobytes() == np.float64(r_ref).tobytes(), (name, t, r, r_ref)
        assert bool(term) == bool(term_ref), (name, t)
        falls += bool(term_ref)
        if term_ref or (t + 1) % 500 == 0:
            seed += 1
            ref.reset(seed=seed), env.reset(seed=seed)
    # the terminations themselves were compared too
    assert falls >= (5 if task.name in ("hopper", "walker", "ant", "humanoid") else 0), falls


@pytest.mark.parametrize("name", (*FAST, "cartpole", "acrobot", "mountaincar"))
def test_sampler_batches_are_identical_with_and_without_it(name):
    task = get_task(name)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, (16, 16))
    batches = [Sampler(task, num_envs=4, fast=fast).sample(policy.actor(), seed=(3, 1),
                                                           min_steps=2500)
               for fast in (True, False)]  # fmt: skip
    for field in ("obs", "acts", "rewards", "time", "lengths", "terminated", "final_obs"):
        a, b = (getattr(x, field) for x in batches)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), (name, field)


def test_no_fast_step_off_the_verified_path(monkeypatch):
    # an env without one (Pendulum) steps through env.step
    assert fast_step(gymnasium.make("Pendulum-v1").unwrapped) is None
    # a Gymnasium release it was not checked against: env.step, whatever the env
    monkeypatch.setattr(gymnasium, "__version__", "9.9.9")
    assert fast_step(make_raw_env(get_task("hopper"))) is None
    assert fast_step(make_raw_env(get_task("cartpole"))) is None


def test_a_wrong_action_shape_is_refused_as_env_step_refuses_it():
    env = make_raw_env(get_task("hopper"))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        fast_step(env)(np.zeros(4))


@pytest.mark.parametrize("name", ("hopper", "walker", "ant", "humanoid"))
def test_the_healthy_checks_agree_with_env_step_at_their_edges(name):
    # random actions rarely reach Hopper's state bound or a non-finite state: set them
    task = get_task(name)
    ref, env = make_raw_env(task), make_raw_env(task)
    step = fast_step(env)
    # MuJoCo resets a non-finite state in mj_step, so "nan" and "inf" only check agreement
    cases = {"fast joint": (-1, 150.0), "slow joint": (-1, -150.0), "just inside": (-1, 60.0),
             "nan": (0, np.nan), "inf": (2, np.inf), "low z": ("z", 0.05),
             "high z": ("z", 2.5)}  # fmt: skip
    terms = {}
    for label, (where, value) in cases.items():
        for e in (ref, env):
            e.reset(seed=5)
            qpos, qvel = e.unwrapped.data.qpos.copy(), e.unwrapped.data.qvel.copy()
            if where == "z":
                qpos[1 if name not in ("ant", "humanoid") else 2] = value
            else:
                qvel[where] = value
            e.unwrapped.set_state(qpos, qvel)
        a = np.zeros(task.act_dim)
        o_ref, r_ref, term_ref, _, _ = ref.step(a)
        o, r, term = step(a)
        assert o.tobytes() == o_ref.tobytes(), (name, label)
        assert np.float64(r).tobytes() == np.float64(r_ref).tobytes(), (name, label)
        assert bool(term) == bool(term_ref), (name, label)
        terms[label] = bool(term)
    # each check is reached from both sides: Hopper's state bound (Walker has none), the z range
    ended = {"hopper": {"fast joint", "slow joint", "low z"}, "walker": {"low z", "high z"},
             "ant": {"high z"}, "humanoid": {"low z", "high z"}}[name]  # fmt: skip
    assert {label for label, term in terms.items() if term} == ended
