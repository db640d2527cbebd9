"""fast_step: the sampler's rate with it and with Gymnasium's ``env.step`` (the baseline).

Usage::

    python benchmarks/fast_step.py [--tasks hopper,walker,halfcheetah,reacher,ant]
                                   [--steps 20000] [--repeats 5]
                                   [--out results/benchmarks/fast_step.md]

One process, one torch thread, both samplers in it, alternated repeat by repeat so that a
change in the machine's load falls on both.  Each repeat samples ``--steps`` pairs from 16 envs
with the task's committed expert (``results/experts/TASK/policy.pt``), so episodes run as long
as in imitation, and the batch of each side is checked to be byte-identical to the other's.
Prints median env steps per second; not a test.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import torch

from imitate.registry.tasks import get_task
from imitate.sim.rollout import Batch, Sampler
from imitate.stages.harness import load_policy
from imitate.store.runs import atomic_write_bytes, cpu_model, git_revision, package_versions

FIELDS = ("obs", "acts", "rewards", "time", "lengths", "terminated", "final_obs")


def _same(a: Batch, b: Batch) -> bool:
    return all(getattr(a, f).tobytes() == getattr(b, f).tobytes() for f in FIELDS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="hopper,walker,halfcheetah,reacher,ant")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/fast_step.md"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    revision, versions = git_revision(), package_versions()  # of the code that runs
    rows = []
    for name in args.tasks.split(","):
        task = get_task(name)
        policy, _ = load_policy(args.results / "experts" / name / "policy.pt", task)
        actor = policy.actor()
        samplers = {"env.step": Sampler(task, 16, fast=False), "fast_step": Sampler(task, 16)}
        rates: dict[str, list[float]] = {k: [] for k in samplers}
        identical = True
        for rep in range(args.repeats + 1):  # the first repeat warms up and is not counted
            out = {}
            for label, sampler in samplers.items():
                t0 = time.perf_counter()
                out[label] = sampler.sample(actor, seed=(rep, 5), min_steps=args.steps)
                if rep:
                    rates[label].append(out[label].num_steps / (time.perf_counter() - t0))
            identical &= _same(out["env.step"], out["fast_step"])
        base, fast = (statistics.median(rates[k]) for k in ("env.step", "fast_step"))
        rows.append(f"| {name} | {base:,.0f} | {fast:,.0f} | {fast / base:.2f} | "
                    f"{'yes' if identical else 'NO'} |")  # fmt: skip
        print(rows[-1], flush=True)
    text = "\n".join([
        "# fast_step: sampling rate (env steps per second, one core)", "",
        f"Command: `python benchmarks/fast_step.py --tasks {args.tasks} --steps {args.steps} "
        f"--repeats {args.repeats}`; medians of {args.repeats} repeats, the two samplers "
        "alternated in one process.",
        f"Machine: {cpu_model() or 'unknown CPU'}, {platform.platform()}.",
        f"Versions: {versions}; git revision {revision}.",
        "Policy: each task's committed expert, 16 envs. Baseline: Gymnasium's `env.step`.", "",
        "| task | env.step | fast_step | speed-up | batches byte-identical |",
        "|---|---|---|---|---|", *rows, ""])  # fmt: skip
    atomic_write_bytes(args.out, text.encode())
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
