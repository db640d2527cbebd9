"""Whole processes: ``imitate train-expert`` against SB3-contrib's TRPO, process start included.

Usage::

    python benchmarks/process.py [--tasks cartpole,hopper] [--iterations cartpole=101,hopper=10]
                                 [--repeats 3] [--out results/benchmarks/process.md]

Each repeat starts, in fresh processes one after the other (the order alternating), the real
expert job ``python -m imitate train-expert TASK --results TMP`` (the task's Table 2 batch;
CartPole's whole job is 101 iterations) and SB3-contrib's TRPO (default ``MlpPolicy``, with
each of ``--sb3-envs`` DummyVecEnv envs, one torch thread) learning the same number of env
steps, and times each from before the process starts to after it exits.  Also measured: the
time a process takes that only imports ``imitate``'s CLI and its expert job's modules.
Rates are env steps per second of wall time; figures are medians.  Needs ``pip install
'imitate[bench]'``.  Not a test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from benchtable import write_table

from imitate.registry.tasks import get_task
from imitate.store.runs import git_revision, package_versions

SB3 = """
import sys, torch
torch.set_num_threads(1)
import gymnasium as gym
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env
env = make_vec_env(sys.argv[1], n_envs=int(sys.argv[2]), seed=0)
TRPO("MlpPolicy", env, seed=0, device="cpu").learn(total_timesteps=int(sys.argv[3]))
"""
IMPORTS = "import imitate.cli.app, imitate.stages.expert, imitate.learn.trpo, imitate.sim.samplers"


def _timed(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _imitate(task: str, iterations: int, env: dict[str, str]) -> tuple[float, int]:
    """Seconds and env steps of one ``train-expert`` process, in a fresh results folder."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "imitate", "train-expert", task, "--results", tmp,
               "--iterations", str(iterations)]  # fmt: skip
        seconds = _timed(cmd, env)
        progress = pd.read_csv(Path(tmp) / "experts" / task / "progress.csv")
        return seconds, int(progress.env_steps.iloc[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="cartpole,hopper")
    parser.add_argument("--iterations", default="cartpole=101,hopper=10")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sb3-envs", default="1,8", help="SB3's env counts (its best is taken)")
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/process.md"))
    args = parser.parse_args()
    iterations = dict(kv.split("=") for kv in args.iterations.split(","))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}  # fmt: skip
    revision, versions = git_revision(), package_versions()
    imports = statistics.median(
        _timed([sys.executable, "-c", IMPORTS], env) for _ in range(args.repeats)
    )
    rows = []
    for name in args.tasks.split(","):
        task = get_task(name)
        counts = [int(n) for n in args.sb3_envs.split(",")]
        times: dict[str, list[float]] = {"imitate": [], **{f"sb3 {n}": [] for n in counts}}
        steps = 0
        for rep in range(args.repeats):
            order = list(times)
            for label in order if rep % 2 == 0 else order[::-1]:
                if label == "imitate":  # first in the first repeat: SB3 learns as many steps
                    seconds, steps = _imitate(name, int(iterations[name]), env)
                else:
                    n = int(label.split()[1])
                    seconds = _timed([sys.executable, "-c", SB3, task.env_id, str(n), str(steps)],
                                     env)  # fmt: skip
                times[label].append(seconds)
        med = {k: statistics.median(v) for k, v in times.items()}
        rate = {k: steps / v for k, v in med.items()}
        best = max(rate[f"sb3 {n}"] for n in counts)
        sb3 = " | ".join(f"{rate[f'sb3 {n}']:,.0f}" for n in counts)
        rows.append(f"| {name} | {iterations[name]} | {steps:,} | {med['imitate']:.1f} | "
                    f"{rate['imitate']:,.0f} | {sb3} | "
                    f"{rate['imitate'] / best:.2f}x |")  # fmt: skip
        print(rows[-1], flush=True)
    write_table(args.out, "Whole processes: imitate's expert job and SB3-contrib's TRPO", [
        f"Command: `python benchmarks/process.py --tasks {args.tasks} --iterations "
        f"{args.iterations} --repeats {args.repeats} --sb3-envs {args.sb3_envs}`; medians of "
        f"{args.repeats}, each a fresh process on one core timed from start to exit, the "
        "order alternating.",
        f"Importing the CLI and the expert job's modules alone: {imports:.2f} s."],
        versions, revision,
        ["task", "iterations", "env steps", "imitate s", "imitate steps/s",
         *[f"SB3 {n} env{'s' * (n > 1)}" for n in counts],
         "imitate / SB3's best"], rows)  # fmt: skip


if __name__ == "__main__":
    main()
