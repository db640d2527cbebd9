"""Throughput: imitate beside the simulator's own speed and beside SB3-contrib's TRPO.

Usage::

    python benchmarks/throughput.py [--quick] [--tasks cartpole,acrobot,mountaincar,hopper]
                                    [--repeats 3] [--out results/benchmarks/throughput.md]

Everything is measured in this one process, one after the other, on this machine, with one torch
thread; each figure is the median of ``--repeats`` runs.  Measured: each backend's env-only step
rate (random actions); imitate's sampling rate; imitate's end-to-end rate (sampling + TRPO
update + value fit, and + discriminator for GAIL) at the paper's batch sizes (Table 2) with the
paper's 100-100 nets; and SB3-contrib's TRPO (default ``MlpPolicy``) end to end with 1 and 8 envs
(an optional benchmark dependency: ``pip install sb3-contrib``).  Not a test: it prints figures.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from imitate.learn.costs import EnvReward, GAILCost
from imitate.learn.nets import ValueNet, make_policy
from imitate.learn.trpo import TrainState, train
from imitate.registry.tasks import TASKS, Task
from imitate.sim.samplers import make_sampler
from imitate.stages.imitation import imitation_config
from imitate.store.runs import atomic_write_bytes, cpu_model, git_revision, package_versions


def have(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def gym_env_only(task: Task, steps: int) -> float:
    """``gym.make`` env (default wrappers), random actions, reset on done: steps per second."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(task.env_id, max_episode_steps=task.horizon)
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def envpool_env_only(task: Task, steps: int, num_envs: int = 16) -> float:
    """EnvPool, ``num_envs`` envs on one thread, random actions: steps per second."""
    import envpool

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pool = envpool.make_gymnasium(
            task.env_id,
            num_envs=num_envs,
            batch_size=num_envs,
            num_threads=1,
            seed=0,
            max_episode_steps=task.horizon,
        )
    pool.reset()
    rng = np.random.default_rng(0)
    space = pool.action_space
    t0 = time.perf_counter()
    for _ in range(steps // num_envs):
        if task.discrete:
            a = rng.integers(0, task.act_dim, num_envs)
        else:
            a = rng.uniform(space.low, space.high, (num_envs, task.act_dim))
        pool.step(a)
    return (steps // num_envs) * num_envs / (time.perf_counter() - t0)


def sampling(task: Task, backend: str, steps: int) -> float:
    """imitate's sampler with a fresh 100-100 policy: steps per second."""
    sampler = make_sampler(task, None, backend)  # the backend's default number of envs
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete)
    t0 = time.perf_counter()
    batch = sampler.sample(policy.actor(), seed=0, min_steps=steps)
    return batch.num_steps / (time.perf_counter() - t0)


def end_to_end(task: Task, backend: str, batch: int, iterations: int, gail: bool) -> float:
    """Whole iterations of the paper's TRPO (+ GAIL's discriminator): env steps per second."""
    cfg = imitation_config(task, iterations, batch)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, cfg.hidden)
    sampler = make_sampler(task, backend=backend)
    warm = sampler.sample(sampler.random_actor(), seed=9, min_steps=min(batch, 5000))
    policy.obsnorm.update(warm.obs)  # as from expert data: no obs-norm init batch
    cost = (GAILCost(warm.obs, warm.acts, task.obs_dim, task.act_dim, task.discrete,
                     task.cuts_off_on_success) if gail else EnvReward())  # fmt: skip
    state = TrainState(policy, ValueNet(task.obs_dim, cfg.hidden), cost)
    t0 = time.perf_counter()
    train(state, sampler, cfg, 0, lambda s, r: None)
    return state.env_steps / (time.perf_counter() - t0)


def sb3_trpo(task: Task, n_envs: int, rollouts: int) -> float:
    """SB3-contrib TRPO, default ``MlpPolicy`` and settings, ``n_envs`` DummyVecEnv envs."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.env_util import make_vec_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = make_vec_env(task.env_id, n_envs=n_envs, seed=0,
                           env_kwargs={"max_episode_steps": task.horizon})  # fmt: skip
        model = TRPO("MlpPolicy", env, seed=0, device="cpu", verbose=0)
        steps = model.n_steps * n_envs * rollouts
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - t0)


def median_of(repeats: int, fn: Callable[..., float], *args: object) -> float:
    return statistics.median(fn(*args) for _ in range(repeats))


def machine() -> str:
    cpu = cpu_model() or platform.processor() or "unknown cpu"
    return f"{cpu}, {os.cpu_count()} cores, {platform.platform()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1/5 batches, 1 repeat")
    parser.add_argument("--tasks", default="cartpole,acrobot,mountaincar,hopper")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/throughput.md"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    revision, versions = git_revision(), package_versions()  # of the code that runs, not later
    reps = 1 if args.quick else args.repeats
    backends = ["gymnasium"] + (["envpool"] if have("envpool") else [])
    cols = ["task", "backend", "env-only", "sampling", "sampling/env-only", "TRPO e2e",
            "GAIL e2e", "SB3 TRPO 1 env", "SB3 TRPO 8 envs", "TRPO e2e / best SB3"]  # fmt: skip
    rows = []
    for name in args.tasks.split(","):
        task = TASKS[name]
        batch = task.steps_per_iter // (5 if args.quick else 1)
        env_steps = (20000 if task.is_mujoco else 100000) // (5 if args.quick else 1)
        # Classic control: 10 iterations, so the policy gets past the short random episodes.
        iters = 2 if args.quick else (3 if task.is_mujoco else 10)
        sb3 = {}
        if have("sb3_contrib"):
            rollouts = 1 if args.quick else 2
            sb3 = {n: median_of(reps, sb3_trpo, task, n, rollouts) for n in (1, 8)}
        for backend in backends:
            env_only = (median_of(reps, gym_env_only, task, env_steps) if backend == "gymnasium"
                        else median_of(reps, envpool_env_only, task, env_steps))  # fmt: skip
            samp = median_of(reps, sampling, task, backend, batch)
            trpo = median_of(reps, end_to_end, task, backend, batch, iters, False)
            gail = median_of(reps, end_to_end, task, backend, batch, iters, True)
            nan = float("nan")
            best = max(sb3.values()) if sb3 else nan
            rows.append([name, backend, env_only, samp, samp / env_only, trpo, gail,
                         sb3.get(1, nan), sb3.get(8, nan), trpo / best])  # fmt: skip
            print(" | ".join(_fmt(v) for v in rows[-1]), flush=True)
    lines = [
        "# Throughput (env steps per second, one core)",
        "",
        f"Command: `python benchmarks/throughput.py{' --quick' if args.quick else ''} "
        f"--tasks {args.tasks} --repeats {reps}`; medians of {reps} run(s).",
        f"Machine: {machine()}.",
        f"Versions: {versions}; git revision {revision}.",
        "Batches: the paper's pairs per iteration (Table 2)"
        + (" divided by 5 (--quick)" if args.quick else "")
        + "; 100-100 tanh policy and value nets; one policy forward per step for all envs: 16 "
        "Gymnasium envs, and an EnvPool pool of 16-64 envs sized from the last batch's mean "
        "episode length (32 for the first batch on classic control). EnvPool env-only is its "
        "public `step` on 16 envs; imitate's sampler calls its C++ send/recv directly. "
        "SB3-contrib: default TRPO and MlpPolicy, n_steps 2048 per env, on the same env id "
        "and cap.",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
        *["| " + " | ".join(_fmt(v) for v in r) + " |" for r in rows],
        "",
    ]
    atomic_write_bytes(args.out, "\n".join(lines).encode())
    print(f"written to {args.out}")


def _fmt(v: object) -> str:
    if isinstance(v, float):
        if np.isnan(v):
            return "-"
        return f"{v:.2f}" if v < 100 else f"{v:,.0f}"
    return str(v)


if __name__ == "__main__":
    main()
