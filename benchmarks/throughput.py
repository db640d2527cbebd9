"""Throughput: imitate's sampling and end-to-end TRPO rate beside Gymnasium's env-only rate.

Usage: ``python benchmarks/throughput.py [--quick] [--tasks cartpole,hopper] [--repeats 3]``.
Everything is measured in this one process, one after the other, on this machine; medians of
``--repeats`` runs are printed.  Not a test: it prints figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
import warnings

import gymnasium as gym
import numpy as np
import torch

from imitate.costs import EnvReward
from imitate.expert import expert_config
from imitate.nets import ValueNet, make_policy
from imitate.rollout import Sampler
from imitate.runs import git_revision, package_versions
from imitate.tasks import TASKS
from imitate.trpo import TrainState, train


def env_only_rate(env_id: str, horizon: int, steps: int) -> float:
    """Plain ``gym.make`` env, random actions, reset on done: steps per second."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, max_episode_steps=horizon)
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def sampling_rate(task_name: str, steps: int, num_envs: int) -> float:
    """imitate's sampler with a fresh 100-100 policy: steps per second."""
    task = TASKS[task_name]
    sampler = Sampler(task, num_envs)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete)
    t0 = time.perf_counter()
    batch = sampler.sample(policy.actor(), seed=0, min_steps=steps)
    return batch.num_steps / (time.perf_counter() - t0)


def end_to_end_rate(task_name: str, batch_size: int, iterations: int) -> float:
    """Whole TRPO iterations (sampling + policy step + value fit): env steps per second."""
    task = TASKS[task_name]
    cfg = expert_config(task, iterations=iterations, batch_size=batch_size)
    cfg = dataclasses.replace(cfg, hidden=(100, 100))  # the imitation policies' size
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, cfg.hidden)
    state = TrainState(policy, ValueNet(task.obs_dim, cfg.hidden), EnvReward())
    policy.obsnorm.update(np.zeros((1, task.obs_dim)))  # skip the obs-norm init batch
    t0 = time.perf_counter()
    train(state, Sampler(task, cfg.num_envs), cfg, 0, lambda s, r: None)
    return state.env_steps / (time.perf_counter() - t0)


def median_of(repeats: int, fn, *args) -> float:
    return statistics.median(fn(*args) for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short runs")
    parser.add_argument("--tasks", default="cartpole,hopper")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"git {git_revision()}  {package_versions()}")
    header = f"{'task':12} {'gym env-only':>14} {'imitate sampling':>17} {'ratio':>6} "
    header += f"{'imitate end-to-end':>19} {'ratio':>6}"
    print(header)
    for name in args.tasks.split(","):
        task = TASKS[name]
        big = task.steps_per_iter if not args.quick else task.steps_per_iter // 5
        env_steps = 20000 if task.is_mujoco else 100000
        if args.quick:
            env_steps //= 5
        reps = args.repeats
        env_rate = median_of(reps, env_only_rate, task.env_id, task.horizon, env_steps)
        samp = median_of(reps, sampling_rate, name, big, 16)
        e2e = median_of(reps, end_to_end_rate, name, big, 2 if args.quick else 3)
        print(
            f"{name:12} {env_rate:14,.0f} {samp:17,.0f} {samp / env_rate:6.2f} "
            f"{e2e:19,.0f} {e2e / env_rate:6.2f}"
        )
    print("steps/s; sampling and end-to-end use the paper's batch sizes (Table 2), 100-100 nets")


if __name__ == "__main__":
    main()
