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
each env's trajectories one after another and again with the envs stepping in turn, as the
sampler's lockstep steps them.  The replay visits the same states (each replayed trajectory's
final observation is checked against the batch's), so raw physics is the same work with
nothing around it: the ceiling the sampler's rate is compared with.  Prints median env steps
per second; not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium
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


def _queues(task, n_envs: int, batch: Batch, seed: tuple[int, int]) -> list[list[int]]:
    """Per env, the batch's trajectories in the order it ran them, found by its resets alone.

    Each env is reset with the seed the sampler drew for ``seed`` and then without one (its
    own generator, which stepping never draws from); each reset's first observation names the
    trajectory the env ran next (the sampler resets an env only to start one).
    """
    seq = np.random.SeedSequence(list(seed))
    env_seeds = seq.spawn(1)[0].generate_state(n_envs)
    first = {batch.obs[s].tobytes(): k for k, s in enumerate(batch.starts.tolist())}
    queues = []
    for i in range(n_envs):
        env, queue = make_raw_env(task), []
        obs, _ = env.reset(seed=int(env_seeds[i]))
        while (k := first.pop(np.asarray(obs, np.float32).tobytes(), None)) is not None:
            queue.append(k)
            obs, _ = env.reset()
        queues.append(queue)
    if first:
        raise RuntimeError(f"{len(first)} trajectories were not replayed")
    return queues


def replay_physics(
    sampler: Sampler, batch: Batch, seed: tuple[int, int], rne: bool = False,
    interleaved: bool = False,
) -> tuple[float, int]:  # fmt: skip
    """Seconds of ``ctrl`` + ``mj_step`` over ``batch``'s trajectories, and the steps replayed.

    Fresh envs are reset as the sampler reset them (``_queues``) and each trajectory's actions
    are stepped with nothing else in the timed loop; each replayed trajectory's final
    observation is checked against the batch's.  ``rne``: also ``mj_rnePostConstraint`` after
    each step, as ``do_simulation`` calls it (Ant's and Humanoid's observations read the
    contact forces it computes).  ``interleaved``: the envs take one step each in turn, as the
    sampler's lockstep steps them (each step then finds another env's data in the caches);
    otherwise each env replays its trajectories one after another.
    """
    task = sampler.task
    envs = [make_raw_env(task) for _ in sampler.envs]
    queues = _queues(task, len(envs), batch, seed)
    seq = np.random.SeedSequence(list(seed))
    env_seeds = seq.spawn(1)[0].generate_state(len(envs))
    starts, lengths = batch.starts.tolist(), batch.lengths.tolist()
    step, forces = mujoco.mj_step, mujoco.mj_rnePostConstraint
    for i, env in enumerate(envs):
        env.reset(seed=int(env_seeds[i]))

    def check(env: gymnasium.Env, k: int) -> None:
        forces(env.model, env.data)  # untimed: Ant's and Humanoid's obs read it
        if np.asarray(env._get_obs(), np.float32).tobytes() != batch.final_obs[k].tobytes():
            raise RuntimeError(f"trajectory {k} replayed to another state")

    seconds, steps = 0.0, 0
    if not interleaved:
        for env, queue in zip(envs, queues, strict=True):
            model, data, n = env.model, env.data, env.frame_skip
            for k in queue:
                acts = list(batch.acts[starts[k] : starts[k] + lengths[k]])
                ctrl = data.ctrl
                t0 = time.perf_counter()
                for a in acts:
                    ctrl[:] = a
                    step(model, data, n)
                    if rne:
                        forces(model, data)
                seconds += time.perf_counter() - t0
                steps += len(acts)
                check(env, k)
                env.reset()
        return seconds, steps
    # each env's current trajectory (None: done) and its next step; a round steps each once
    acts, at = batch.acts, [0] * len(envs)
    cur = [q.pop(0) if q else None for q in queues]
    sims = [(e.model, e.data, e.frame_skip, e.data.ctrl) for e in envs]
    live = [i for i, k in enumerate(cur) if k is not None]
    while live:
        t0 = time.perf_counter()
        for i in live:
            model, data, n, ctrl = sims[i]
            ctrl[:] = acts[starts[cur[i]] + at[i]]
            step(model, data, n)
            if rne:
                forces(model, data)
        seconds += time.perf_counter() - t0
        steps += len(live)
        for i in live:  # untimed: the bookkeeping and the resets between trajectories
            at[i] += 1
            if at[i] == lengths[cur[i]]:
                check(envs[i], cur[i])
                envs[i].reset()
                cur[i], at[i] = (queues[i].pop(0) if queues[i] else None), 0
        live = [i for i, k in enumerate(cur) if k is not None]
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
        # (rne, in turn) -> its column's key
        raws = {(rne, turn): f"raw{'+rne' if rne else ''}{', in turn' if turn else ''}"
                for turn in (False, True) for rne in (False, True)}  # fmt: skip
        rates: dict[str, list[float]] = {k: [] for k in (*sides, *raws.values())}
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
                    for (rne, turn), key in raws.items():
                        seconds, steps = replay_physics(
                            samplers[label], out[label], (rep, 5), rne, interleaved=turn
                        )
                        if rep:
                            rates[key].append(steps / seconds)
            identical &= all(_same(out["env.step"], b) for b in out.values())
        med = {k: statistics.median(v) for k, v in rates.items()}
        spread = {k: (min(v) / med[k], max(v) / med[k]) for k, v in rates.items()}
        best = med["default"]
        rows.append(
            f"| {name} | {med['raw']:,.0f} ({spread['raw'][0]:.2f}-{spread['raw'][1]:.2f}) | "
            f"{med['raw+rne']:,.0f} | {med['raw, in turn']:,.0f} | "
            f"{med['raw+rne, in turn']:,.0f} | "
            f"{med['env.step']:,.0f} | {med.get('fast_step', best):,.0f} | "
            + (f"{best:,.0f}" if batched else "none")
            + f" | {best / med['raw']:.2f} | {best / med['raw+rne']:.2f} | "
            + f"{best / med['raw, in turn']:.2f} | {best / med['raw+rne, in turn']:.2f} | "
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
        "Raw physics replays each env's trajectories one after another; *in turn*, the 16 "
        "envs take one step each in turn, as the sampler's lockstep steps them, so that each "
        "step finds another env's MjData in the caches. "
        "The sampler's default is `batch_step` where a task has it, otherwise `fast_step`."],
        versions, revision,
        ["task", "raw physics", "raw + rne", "raw, in turn", "raw + rne, in turn", "env.step",
         "fast_step", "batch_step", "default / raw", "default / raw + rne",
         "default / raw in turn", "default / raw + rne in turn",
         "batches byte-identical"], rows)  # fmt: skip


if __name__ == "__main__":
    main()
