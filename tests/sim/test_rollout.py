"""The sampler: complete trajectories, flags, the cap, seeding."""

import numpy as np

from imitate.learn.nets import CategoricalPolicy
from imitate.registry.tasks import TASKS
from imitate.sim.rollout import Sampler, evaluate


def test_batch_is_complete_trajectories_with_at_least_min_steps():
    sampler = Sampler(TASKS["cartpole"], num_envs=4)
    batch = sampler.sample(sampler.random_actor(), seed=3, min_steps=500)
    assert batch.num_steps >= 500
    # Overshoot is about one episode, not one per env.
    assert batch.num_steps < 500 + 2 * TASKS["cartpole"].horizon
    np.testing.assert_array_equal(batch.time[: batch.lengths[0]], np.arange(batch.lengths[0]))
    # Random CartPole episodes end by falling over (terminated), well before the cap.
    assert batch.terminated.all() and (batch.lengths < 200).all()
    assert batch.returns.sum() == batch.rewards.sum() == batch.num_steps


def test_cap_truncates_and_is_flagged():
    task = TASKS["mountaincar"]  # random MountainCar never reaches the goal in 200 steps
    sampler = Sampler(task, num_envs=3)
    batch = sampler.sample(sampler.random_actor(), seed=0, episodes=5)
    assert len(batch.lengths) == 5
    assert (batch.lengths == task.horizon).all() and not batch.terminated.any()
    assert np.allclose(batch.returns, -200.0)


def test_same_seed_same_batch_other_seed_other_batch():
    sampler = Sampler(TASKS["acrobot"], num_envs=4)
    pol = CategoricalPolicy(6, 3)
    a = sampler.sample(pol.actor(), seed=(1, 2), min_steps=600)
    b = sampler.sample(pol.actor(), seed=(1, 2), min_steps=600)
    c = sampler.sample(pol.actor(), seed=(1, 3), min_steps=600)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.acts, b.acts)
    assert a.obs.shape != c.obs.shape or not np.array_equal(a.obs, c.obs)


def test_evaluate_runs_exactly_n_episodes_independent_of_env_count():
    task = TASKS["cartpole"]
    pol = CategoricalPolicy(4, 2)
    ev = evaluate(Sampler(task, num_envs=16), pol.actor(deterministic=True), 7, seed=0)
    assert len(ev.lengths) == 7
    ev3 = evaluate(Sampler(task, num_envs=3), pol.actor(deterministic=True), 7, seed=0)
    assert len(ev3.lengths) == 7


def test_a_mujoco_warning_is_printed_once_on_stderr_and_not_logged_to_a_file(
    tmp_path, monkeypatch, capfd
):
    """HalfCheetah's XML warns at every compile; a sweep log got 32 copies a run before."""
    import mujoco

    from imitate.sim import envs

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(envs, "_MUJOCO_SEEN", set())
    for _ in range(3):
        envs.make_raw_env(TASKS["halfcheetah"])
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint type="slide"/><geom size="1"/></body></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    data.qvel[0] = np.nan
    mujoco.mj_step(model, data)  # a runtime warning takes the same path
    out, err = capfd.readouterr()
    lines = err.splitlines()
    assert out == ""
    assert sum("settotalmass" in line for line in lines) == 1
    assert any(line.startswith("warning: mujoco: Nan, Inf or huge value in QVEL") for line in lines)
    assert all(line.startswith("warning: mujoco: ") for line in lines)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
