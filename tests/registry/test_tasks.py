"""The task registry: invariants, and every env builds with the registered spaces."""

import pytest

from imitate.registry.tasks import TASK_GROUPS, TASKS, UnknownTaskError, get_task
from imitate.sim.envs import make_env


def test_nine_tasks_with_the_papers_settings():
    assert list(TASKS) == [
        "cartpole", "acrobot", "mountaincar", "reacher",
        "halfcheetah", "hopper", "walker", "ant", "humanoid",
    ]  # fmt: skip
    # App. B: subsampling intervals, runs per configuration and Table 2 budgets.
    assert {t.name: t.subsample_every for t in TASKS.values()} == {
        "cartpole": 10, "acrobot": 5, "mountaincar": 5, "reacher": 1, "halfcheetah": 20,
        "hopper": 20, "walker": 20, "ant": 20, "humanoid": 20,
    }  # fmt: skip
    assert [t.seeds for t in TASKS.values()] == [7, 7, 7, 7, 5, 5, 5, 5, 1]
    assert [(t.paper_iters, t.steps_per_iter) for t in TASKS.values()] == [
        (300, 5000), (300, 5000), (300, 5000), (200, 50000), (500, 50000), (500, 50000),
        (500, 50000), (500, 50000), (1500, 50000),
    ]  # fmt: skip
    assert all(t.imitation_iters == t.paper_iters + 1 for t in TASKS.values())
    assert [n for n, t in TASKS.items() if t.cuts_off_on_success] == ["acrobot", "mountaincar"]
    assert [t.horizon for t in TASKS.values()] == [200, 200, 200, 50] + [1000] * 5


def test_every_deviation_in_dimensions_is_noted():
    for t in TASKS.values():
        assert t.dataset_sizes == tuple(sorted(t.dataset_sizes))
        assert t.full_dataset_trajs >= max(t.dataset_sizes)
        if t.obs_dim != t.paper_obs_dim or t.env_id != t.paper_env_id.replace("v1", "v5"):
            assert t.notes, t.name


def test_groups_cover_all_tasks():
    grouped = TASK_GROUPS["classic"] + TASK_GROUPS["reacher"] + TASK_GROUPS["mujoco"]
    assert sorted(grouped) == sorted(TASKS)


def test_unknown_task_names_the_choices():
    with pytest.raises(UnknownTaskError, match="unknown task 'pong'.*cartpole"):
        get_task("pong")


@pytest.mark.parametrize("name", ["cartpole", "acrobot", "mountaincar"])
def test_classic_envs_build_with_registered_spaces(name):
    env = make_env(TASKS[name])
    assert env.spec.max_episode_steps == TASKS[name].horizon


@pytest.mark.mujoco
@pytest.mark.parametrize("name", ["reacher", "halfcheetah", "hopper", "walker", "ant", "humanoid"])
def test_mujoco_envs_build_with_registered_spaces(name):
    pytest.importorskip("mujoco")
    env = make_env(TASKS[name])
    assert env.spec.max_episode_steps == TASKS[name].horizon
