"""batch_step gives env.step's numbers byte for byte, whole batches included."""

import gymnasium
import mujoco
import numpy as np
import pytest

from imitate.learn.nets import make_policy
from imitate.registry.tasks import get_task
from imitate.sim.batch_step import batch_step
from imitate.sim.envs import make_raw_env
from imitate.sim.rollout import Sampler

pytestmark = pytest.mark.mujoco
BATCHED = ("hopper", "walker", "halfcheetah", "ant")
FIELDS = ("obs", "acts", "rewards", "time", "lengths", "terminated", "final_obs")


def _state(env: gymnasium.Env) -> bytes:
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    row = np.empty(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, row, spec)
    return row.tobytes()


def _same_physics(ref: gymnasium.Env, env: gymnasium.Env, step, i: int) -> bool:
    # the whole integration state, the solver's warm start included: what the next step reads
    # (mujoco.batch's row, or the env's own data where the step runs on it)
    ours = step.sims.state[i].tobytes() if hasattr(step, "sims") else _state(env)
    return _state(ref) == ours


@pytest.mark.parametrize("name", BATCHED)
def test_every_step_of_every_env_matches_env_step(name):
    task = get_task(name)
    n = 4
    refs = [make_raw_env(task) for _ in range(n)]
    envs = [make_raw_env(task) for _ in range(n)]
    step = batch_step(envs)
    assert step is not None
    cur = np.zeros((n, task.obs_dim), np.float32)
    rng = np.random.default_rng(11)
    lo, hi = envs[0].action_space.low, envs[0].action_space.high
    seeds = [100 * i for i in range(n)]
    for i in range(n):
        refs[i].reset(seed=seeds[i]), envs[i].reset(seed=seeds[i])
        step.load(i)  # as the sampler does after every reset
    falls = 0
    for t in range(1500):
        # a changing subset, in index order, as the sampler's active envs are
        il = [i for i in range(n) if rng.random() < 0.8] or [0]
        scale = 0.2 if (t // 200) % 2 == 0 else 1.0
        acts = rng.uniform(lo, hi, size=(len(il), len(lo))) * scale
        rewards, terms = step(np.array(il), acts, cur)
        for j, i in enumerate(il):
            o, r, term, _, _ = refs[i].step(acts[j])
            assert cur[i].tobytes() == o.astype(np.float32).tobytes(), (name, t, i)
            assert np.float64(rewards[j]).tobytes() == np.float64(r).tobytes(), (name, t, i)
            assert bool(terms[j]) == bool(term), (name, t, i)
            assert _same_physics(refs[i], envs[i], step, i), (name, t, i)
            falls += bool(term)
            if term or rng.random() < 0.002:
                seeds[i] += 1
                refs[i].reset(seed=seeds[i]), envs[i].reset(seed=seeds[i])
                step.load(i)
    assert falls >= (5 if name != "halfcheetah" else 0), falls


@pytest.mark.parametrize("name", ("hopper", "walker", "ant"))
def test_the_healthy_checks_agree_with_env_step_at_their_edges(name):
    task = get_task(name)
    cases = {"fast joint": (-1, 150.0), "slow joint": (-1, -150.0), "just inside": (-1, 60.0),
             "nan": (0, np.nan), "inf": (2, np.inf), "low z": ("z", 0.05),
             "high z": ("z", 2.5), "bent": ("angle", 1.5)}  # fmt: skip
    if name == "ant":  # z is qpos[2], and no angle is checked
        del cases["bent"]
    refs = [make_raw_env(task) for _ in cases]
    envs = [make_raw_env(task) for _ in cases]
    for e in refs + envs:
        e.reset(seed=5)
    for k, (where, value) in enumerate(cases.values()):
        for e in (refs[k], envs[k]):
            qpos, qvel = e.data.qpos.copy(), e.data.qvel.copy()
            if where == "z":
                qpos[1 if name != "ant" else 2] = value
            elif where == "angle":
                qpos[2] = value
            else:
                qvel[where] = value
            e.set_state(qpos, qvel)
    cur = np.zeros((len(cases), task.obs_dim), np.float32)
    acts = np.zeros((len(cases), task.act_dim))
    rewards, terms = batch_step(envs)(np.arange(len(cases)), acts, cur)
    ended = set()
    for k, label in enumerate(cases):
        o, r, term, _, _ = refs[k].step(acts[k])
        assert cur[k].tobytes() == o.astype(np.float32).tobytes(), label
        assert np.float64(rewards[k]).tobytes() == np.float64(r).tobytes(), label
        assert bool(terms[k]) == bool(term), label
        if term:
            ended.add(label)
    # each check is reached from both sides: Hopper's state bound (Walker has none), z, angle
    expected = {"hopper": {"fast joint", "slow joint", "low z", "bent"},
                "walker": {"low z", "high z", "bent"}, "ant": {"high z"}}[name]  # fmt: skip
    assert ended == expected


@pytest.mark.parametrize("name", BATCHED)
@pytest.mark.parametrize("quota", ({"min_steps": 3000}, {"episodes": 9}))
def test_sampler_batches_are_identical_batched_single_and_through_env_step(name, quota):
    # 16 envs and short episodes (an untrained Hopper falls within tens of steps), so episodes
    # end mid-lockstep and the quota's projection decides which envs start again
    task = get_task(name)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, (16, 16))
    batches = [Sampler(task, num_envs=16, fast=fast).sample(policy.actor(), seed=(4, 2), **quota)
               for fast in (True, "single", False)]  # fmt: skip
    assert batches[0].lengths.size >= (9 if name != "halfcheetah" or "episodes" in quota else 3)
    for field in FIELDS:
        a, b, c = (getattr(x, field) for x in batches)
        assert a.dtype == c.dtype and a.tobytes() == b.tobytes() == c.tobytes(), (name, field)


def test_an_actor_that_returns_another_type_steps_one_by_one_with_the_same_numbers():
    task = get_task("hopper")
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, (16, 16))
    actor = policy.actor()

    def as_list(obs, rng):
        return [list(row) for row in actor(obs, rng)]

    a, b = (Sampler(task, num_envs=8).sample(act, seed=(1, 1), min_steps=1500)
            for act in (actor, as_list))  # fmt: skip
    for field in FIELDS:
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field


def test_no_batch_step_off_the_verified_path(monkeypatch):
    assert batch_step([make_raw_env(get_task("cartpole"))]) is None
    assert batch_step([make_raw_env(get_task("reacher"))]) is None
    assert batch_step([make_raw_env(get_task("humanoid"))]) is None  # fast_step is faster
    assert batch_step([]) is None
    mixed = [make_raw_env(get_task("hopper")), make_raw_env(get_task("walker"))]
    assert batch_step(mixed) is None
    assert Sampler(get_task("hopper"), num_envs=2, fast="single").batch_step is None
    monkeypatch.setattr(gymnasium, "__version__", "9.9.9")
    assert batch_step([make_raw_env(get_task("hopper"))]) is None


def test_a_wrong_action_shape_is_refused_as_env_step_refuses_it():
    envs = [make_raw_env(get_task("halfcheetah")) for _ in range(2)]
    for e in envs:
        e.reset(seed=0)
    cur = np.zeros((2, 17), np.float32)
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        batch_step(envs)(np.arange(2), np.zeros((2, 4)), cur)


def test_the_direct_c_call_and_batch_steps_wrapper_step_alike():
    # the engine calls mujoco.batch's C step itself; without it (another MuJoCo build) it
    # falls back to Batch.step: the same states, rewards and observations either way
    task = get_task("hopper")
    sides = []
    for direct in (True, False):
        envs = [make_raw_env(task) for _ in range(3)]
        for i, e in enumerate(envs):
            e.reset(seed=i)
        step = batch_step(envs)
        assert step._step is not None  # the verified MuJoCo has it
        if not direct:
            step._step = None
        cur = np.zeros((3, task.obs_dim), np.float32)
        rng, out = np.random.default_rng(3), []
        for t in range(60):
            idx = np.array([0, 1, 2] if t % 3 else [0, 2])  # all envs, then a subset
            rewards, terms = step(idx, rng.uniform(-1, 1, (len(idx), 3)), cur)
            out.append(rewards.tobytes() + terms.tobytes() + cur.tobytes())
        sides.append((out, step.sims.state.tobytes()))
    assert sides[0] == sides[1]
