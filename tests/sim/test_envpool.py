"""The EnvPool backend held to Gymnasium: spaces, caps, trajectories, statistics, no splicing."""

import math

import numpy as np
import pytest

from imitate.registry.tasks import TASKS
from imitate.sim.envpool import EnvPoolSampler
from imitate.sim.envs import make_env
from imitate.sim.rollout import Sampler, evaluate
from imitate.sim.samplers import make_sampler

envpool = pytest.importorskip("envpool")


@pytest.mark.parametrize("name", list(TASKS))
def test_same_spaces_and_caps(name):
    task = TASKS[name]
    if task.is_mujoco:
        pytest.importorskip("mujoco")
    pool = envpool.make_gymnasium(task.env_id, num_envs=1, max_episode_steps=task.horizon)
    gym_env = make_env(task)
    assert pool.observation_space.shape == gym_env.observation_space.shape
    if task.discrete:
        assert pool.action_space.n == gym_env.action_space.n
    else:
        np.testing.assert_allclose(pool.action_space.low, gym_env.action_space.low)
        np.testing.assert_allclose(pool.action_space.high, gym_env.action_space.high)
    assert pool.spec.config.max_episode_steps == task.horizon


def _set_gym_state(name, env, obs):
    u = env.unwrapped
    if name == "acrobot":  # obs = cos/sin of both angles, then both velocities
        u.state = np.array([math.atan2(obs[1], obs[0]), math.atan2(obs[3], obs[2]), obs[4], obs[5]])
    else:
        u.state = np.array(obs, dtype=np.float64)


@pytest.mark.parametrize("name", ["cartpole", "acrobot", "mountaincar"])
def test_classic_same_trajectory_for_same_start_and_actions(name):
    task = TASKS[name]
    pool = envpool.make_gymnasium(task.env_id, num_envs=1, seed=7, max_episode_steps=task.horizon)
    obs_p, _ = pool.reset()
    env = make_env(task)
    env.reset(seed=0)
    _set_gym_state(name, env, obs_p[0].astype(np.float64))
    rng = np.random.default_rng(0)
    for t in range(task.horizon):
        a = int(rng.integers(task.act_dim))
        o_g, r_g, term_g, trunc_g, _ = env.step(a)
        o_p, r_p, term_p, trunc_p, _ = pool.step(np.array([a]))
        np.testing.assert_allclose(o_p[0], o_g, atol=2e-4, err_msg=f"step {t}")
        assert r_p[0] == r_g and bool(term_p[0]) == term_g and bool(trunc_p[0]) == trunc_g
        if term_g or trunc_g:
            break


def test_auto_reset_never_splices_episodes():
    task = TASKS["cartpole"]
    batch = EnvPoolSampler(task, 8).sample(Sampler(task, 1).random_actor(), seed=3,
                                           min_steps=3000)  # fmt: skip
    starts = batch.obs[batch.starts]
    # CartPole starts uniformly in (-0.05, 0.05); a spliced trajectory would begin elsewhere
    # or hold a second start inside it.
    assert (np.abs(starts) < 0.05).all()
    assert batch.terminated.all() and (batch.lengths < task.horizon).all()
    for s, n in zip(batch.starts, batch.lengths, strict=True):
        inner = batch.obs[s + 1 : s + n]
        # falling episodes leave the start box and never come back to rest near it
        assert not (np.abs(inner[-1]) < 0.05).all()
    np.testing.assert_array_equal(batch.time[batch.starts], 0)
    assert batch.returns.sum() == batch.num_steps  # reward 1 per step, no reset steps recorded


def test_a_length_hint_fits_the_batch_into_one_round_of_episodes():
    task = TASKS["mountaincar"]  # random actions never reach the flag: every episode is 200
    s = make_sampler(task, None, "envpool")
    plain = s.sample(s.random_actor(), seed=4, min_steps=5000)
    hinted = s.sample(s.random_actor(), seed=4, min_steps=5000, length_hint=200.0)
    # Without a hint the quota projects running episodes at the cap: 25 of the 32 envs start.
    # The hint gives ceil(5000 / (0.9 x 200)) = 28 envs, all started at once: 5,600 pairs.
    assert plain.num_steps == 25 * 200 and (plain.lengths == 200).all()
    assert hinted.num_steps == 28 * 200 and (hinted.lengths == 200).all()
    again = s.sample(s.random_actor(), seed=4, min_steps=5000, length_hint=200.0)
    np.testing.assert_array_equal(hinted.obs, again.obs)


def test_envpool_batches_are_seeded():
    task = TASKS["acrobot"]
    s = make_sampler(task, 4, "envpool")
    a, b = (s.sample(s.random_actor(), seed=(1, 2), min_steps=800) for _ in range(2))
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.acts, b.acts)


def _mean_se(x):
    return np.mean(x), np.std(x) / math.sqrt(len(x))


@pytest.mark.mujoco
def test_mujoco_random_returns_agree_statistically():
    task = TASKS["hopper"]
    gym_s, pool_s = Sampler(task), EnvPoolSampler(task)
    g = evaluate(gym_s, gym_s.random_actor(), 100, seed=0).returns
    p = evaluate(pool_s, pool_s.random_actor(), 100, seed=0).returns
    (mg, sg), (mp, sp) = _mean_se(g), _mean_se(p)
    assert abs(mg - mp) < 4 * math.hypot(sg, sp), (mg, mp)


@pytest.mark.mujoco
def test_expert_scores_within_noise_on_the_other_backend(tmp_path):
    from imitate.stages.expert import train_expert

    task = TASKS["hopper"]
    train_expert(task, tmp_path, seed=0, iterations=15, batch_size=5000)  # a modest Hopper policy
    from imitate.stages.expert import load_policy

    policy, _ = load_policy(tmp_path / "experts/hopper/policy.pt", task)
    actor = policy.actor(deterministic=False)  # stochastic, so episodes differ across seeds
    g = evaluate(Sampler(task), actor, 30, seed=1).returns
    p = evaluate(EnvPoolSampler(task), actor, 30, seed=1).returns
    (mg, sg), (mp, sp) = _mean_se(g), _mean_se(p)
    assert abs(mg - mp) < 4 * math.hypot(sg, sp) + 0.02 * abs(mg), (mg, mp)
