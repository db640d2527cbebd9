"""The sampler against the physics it drives: raw MuJoCo, env.step, fast_step, batch_step.

Usage::

    python benchmarks/physics.py [--tasks hopper,walker,halfcheetah,ant,humanoid]
                                 [--steps 50000] [--repeats 5]
                                 [--out results/benchmarks/physics.md]

One process, one torch thread.  Each repeat samples a ``--steps``-pair batch (Table 2's
50,000 by default) from 16 envs with the task's committed expert through Gymnasium's
``env.step``, with the per-env ``fast_step`` and, where the task has it, with ``batch_step``
(the sampler's default), the order turning each repeat so that a drift in the machine's load
falls on all of them, and checks that the batches are byte-identical.  Then it replays the
default batch's physics raw: fresh envs reset as the sampler reset them, each trajectory's
actions written to ``ctrl`` and ``mj_step(model, data, frame_skip)`` called in a plain loop
(and once more with ``mj_rnePostConstraint`` after each step, as ``do_simulation`` calls it),
which visits the same states (each replayed trajectory's final observation is checked against
the batch's), so raw physics is the same work with nothing around it: the ceiling the
sampler's rate is compared with.  Prints median env steps per second; not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
from benchtable import write_table

from imitate.registry.tasks import get_task
from imitate.sim.envs import make_raw_env
from imitate.sim.rollout import Batch, Sampler
from imitate.stages.harness import load_policy
from imitate.store.runs import git_revision, package_versions

FIELDS = ("obs", "acts", "rewards", "time", "lengths", "terminated", "final_obs")
SIDES = ("env.step", "fast_step", "default")


def _same(a: Batch, b: Batch) -> bool:
    return all(getattr(a, f).tobytes() == getattr(b, f).tobytes() for f in FIELDS)


def replay_physics(
    sampler: Sampler, batch: Batch, seed: tuple[int, int], rne: bool = False
) -> tuple[float, int]:
    """Seconds of ``ctrl`` + ``mj_step`` over ``batch``'s trajectories, and the steps replayed.

    Fresh envs are reset with the seeds the sampler drew for ``seed``; each reset's first
    observation names the trajectory that env ran next (the sampler resets an env only to
    start one), whose actions are then stepped with nothing else in the loop.  ``rne``: also
    ``mj_rnePostConstraint`` after each step, as ``do_simulation`` calls it (Ant's and
    Humanoid's observations read the contact forces it computes).
    """
    task = sampler.task
    envs = [make_raw_env(task) for _ in sampler.envs]
    seq = np.random.SeedSequence(list(seed))
    env_seeds = seq.spawn(1)[0].generate_state(len(envs))
    starts = batch.starts.tolist()
    first = {batch.obs[s].tobytes(): k for k, s in enumerate(starts)}
    seconds, steps = 0.0, 0
    for i, env in enumerate(envs):
        model, data, n = env.model, env.data, env.frame_skip
        ctrl, step, forces = data.ctrl, mujoco.mj_step, mujoco.mj_rnePostConstraint
        obs, _ = env.reset(seed=int(env_seeds[i]))
        while (k := first.pop(np.asarray(obs, np.float32).tobytes(), None)) is not None:
            s, m = starts[k], int(batch.lengths[k])
            acts = list(batch.acts[s : s + m])
            t0 = time.perf_counter()
            if rne:
                for a in acts:
                    ctrl[:] = a
                    step(model, data, n)
                    forces(model, data)
            else:
                for a in acts:
                    ctrl[:] = a
                    step(model, data, n)
            seconds += time.perf_counter() - t0
            steps += m
            mujoco.mj_rnePostConstraint(model, data)  # untimed: Ant's and Humanoid's obs read it
            if np.asarray(env._get_obs(), np.float32).tobytes() != batch.final_obs[k].tobytes():
                raise RuntimeError(f"trajectory {k} replayed to another state")
            obs, _ = env.reset()
    if first:
        raise RuntimeError(f"{len(first)} trajectories were not replayed")
    return seconds, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="hopper,walker,halfcheetah,ant,humanoid")
    parser.add_argument("--steps", type=int, default=50000)  # Table 2's MuJoCo batch
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks/physics.md"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    revision, versions = git_revision(), package_versions()  # of the code that runs
    rows = []
    for name in args.tasks.split(","):
        task = get_task(name)
        policy, _ = load_policy(args.results / "experts" / name / "policy.pt", task)
        actor = policy.actor()
        samplers = {
            s: Sampler(task, 16, fast=f)
            for s, f in zip(SIDES, (False, "single", True), strict=True)
        }
        batched = samplers["default"].batch_step is not None
        if not batched:  # the default is fast_step: measured once
            samplers["default"] = samplers.pop("fast_step")
        sides = list(samplers)
        rates: dict[str, list[float]] = {k: [] for k in (*sides, "raw", "raw+rne")}
        identical = True
        for rep in range(args.repeats + 1):  # the first repeat warms up and is not counted
            out: dict[str, Batch] = {}
            # the order turns each repeat so that no side always follows the same one (the
            # machine's load drifts within seconds); raw physics replays the default's batch
            for label in sides[rep % len(sides) :] + sides[: rep % len(sides)]:
                t0 = time.perf_counter()
                out[label] = samplers[label].sample(actor, seed=(rep, 5), min_steps=args.steps)
                if rep:
                    rates[label].append(out[label].num_steps / (time.perf_counter() - t0))
                if label == "default":
                    for key, rne in (("raw", False), ("raw+rne", True)):
                        seconds, steps = replay_physics(samplers[label], out[label], (rep, 5), rne)
                        if rep:
                            rates[key].append(steps / seconds)
            identical &= all(_same(out["env.step"], b) for b in out.values())
        med = {k: statistics.median(v) for k, v in rates.items()}
        spread = {k: (min(v) / med[k], max(v) / med[k]) for k, v in rates.items()}
        best = med["default"]
        rows.append(
            f"| {name} | {med['raw']:,.0f} ({spread['raw'][0]:.2f}-{spread['raw'][1]:.2f}) | "
            f"{med['raw+rne']:,.0f} | "
            f"{med['env.step']:,.0f} | {med.get('fast_step', best):,.0f} | "
            + (f"{best:,.0f}" if batched else "none")
            + f" | {best / med['raw']:.2f} | {best / med['raw+rne']:.2f} | "
            + ("yes" if identical else "NO")
            + " |"
        )
        print(rows[-1], flush=True)
    write_table(args.out, "Sampling against raw physics (env steps per second, one core)", [
        f"Command: `python benchmarks/physics.py --tasks {args.tasks} --steps {args.steps} "
        f"--repeats {args.repeats}`; medians of {args.repeats} repeats, the samplers "
        "alternated in one process, raw physics replayed from each repeat's batch "
        "(its min-max over the median in brackets), the order of the samplers turning "
        "each repeat.",
        "Policy: each task's committed expert, 16 envs. Raw physics: the same trajectories' "
        "`ctrl` and `mj_step(model, data, frame_skip)` in a plain loop; raw + rne: also "
        "`mj_rnePostConstraint` after each step, as Gymnasium's `do_simulation` calls it "
        "(Ant's and Humanoid's observations need it; the batch step skips it on the others). "
        "The sampler's default is `batch_step` where a task has it, otherwise `fast_step`."],
        versions, revision,
        ["task", "raw physics", "raw + rne", "env.step", "fast_step", "batch_step",
         "default / raw", "default / raw + rne", "batches byte-identical"], rows)  # fmt: skip


if __name__ == "__main__":
    main()
