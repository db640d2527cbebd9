"""How HalfCheetah's low evaluation rollouts fail: ``python scripts/halfcheetah_flips.py``.

Replays the 50 deterministic evaluation rollouts of each finished HalfCheetah run of ``--algos``
(the run's policy, sampler and evaluation seed, so each return equals its ``eval.json`` entry on
the CPU model that evaluated the run; the script stops if one does not) and writes
``results/report/halfcheetah_flips.md``: per run, how many rollouts spend steps with the torso
upside down and when they turn over, the mean return of those rollouts and of the others.  A
cheetah on its back can still paddle forward, and HalfCheetah-v5 never ends an episode, so such
a rollout runs its 1000 steps at a low return.
A stale run (an older algorithm version or a resampled dataset, the rule Table 3 leaves it out
by) is named and skipped.

A run evaluated on another CPU (or on one its ``config.json`` does not name in full: runs whose
``config.json`` has no ``cpu_id`` record the model name alone, and "AMD EPYC" covered two
microarchitectures whose replays differ) cannot be replayed bit for bit here, since
floating-point steps differ between CPUs.  Its row counts this machine's replay of the same
policy and seeds, and says so in its ``replay`` column beside ``eval.json``'s mean; a replay
on the same named CPU (model name, family/model and ISA) must be exact.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from imitate.registry.tasks import ALGO_VERSIONS, get_task
from imitate.report.tables import markdown_table
from imitate.sim.rollout import Batch, evaluate
from imitate.sim.samplers import make_sampler
from imitate.stages.harness import load_policy
from imitate.store.lineage import cpu_label
from imitate.store.runs import (
    atomic_write_bytes,
    dataset_digest,
    package_versions,
    read_json,
    recorded_staleness,
)

PITCH = 1
"""HalfCheetah-v5's observation is qpos[1:] then qvel: column 1 is qpos[2], the torso's
rotation about y (radians, 0 upright)."""


def upside_down(batch: Batch) -> tuple[np.ndarray, np.ndarray]:
    """Per rollout: the fraction of its steps upside down, and the first such step (-1: none).

    Upside down is cos(pitch) < 0: the root's hinge is unbounded, so a cheetah that somersaults
    and lands on its feet reads 2 pi, upright again.
    """
    flipped = np.cos(batch.obs[:, PITCH].astype(np.float64)) < 0
    frac, first = np.zeros(len(batch.lengths)), np.full(len(batch.lengths), -1, dtype=np.int64)
    for i, (s, n) in enumerate(zip(batch.starts, batch.lengths, strict=True)):
        f = flipped[s : s + n]
        frac[i] = f.mean()
        if f.any():
            first[i] = int(np.argmax(f))
    return frac, first


def evaluated_on(cfg: dict) -> str | None:
    """The CPU of the process that evaluated the run (its last ``trained_by`` entry): its model
    name, with family/model and ISA where recorded (``lineage.cpu_label``)."""
    last = (cfg.get("trained_by") or [{}])[-1]
    return cpu_label(last.get("versions", cfg.get("versions", {})))


def replay(run: Path) -> tuple[Batch, str]:
    """The run's deterministic evaluation rollouts and how they compare with eval.json.

    The second value is ``"exact"``, or, for a run evaluated on another CPU model, a note with
    eval.json's mean.  On the same CPU model a replay that differs is an error: the script exits.
    """
    cfg, ev = read_json(run / "config.json"), read_json(run / "eval.json")
    task = get_task(cfg["task"])
    policy, _ = load_policy(run / "policy.pt", task)
    sampler = make_sampler(task, cfg["sampler"]["num_envs"], cfg["sampler"]["backend"])
    batch = evaluate(sampler, policy.actor(deterministic=True), ev["episodes"], ev["seed"])
    return batch, compare(run, batch.returns, ev, evaluated_on(cfg), here())


def here() -> str | None:
    """This machine's CPU, named as ``evaluated_on`` names a run's."""
    return cpu_label(package_versions())


def compare(run: Path, returns: np.ndarray, ev: dict, then: str | None, now: str | None) -> str:
    """``"exact"`` when the replayed returns equal eval.json's; else a note, or exit on one CPU."""
    if np.array_equal(returns, np.asarray(ev["returns"])):
        return "exact"
    if then is not None and then == now:
        raise SystemExit(f"error: {run}: the replayed returns differ from its eval.json")
    return f"evaluated on {then or 'an unrecorded CPU'}; its eval.json mean {ev['mean']:.1f}"


def row(run: Path, batch: Batch, how: str = "exact") -> dict[str, object]:
    """A table row: the run's mean and median, its upside-down rollouts against the rest."""
    frac, first = upside_down(batch)
    rets = batch.returns
    over = frac > 0.5  # on its back for most of the episode
    some = (frac > 0) & ~over

    def mean(mask: np.ndarray) -> str:
        return f"{rets[mask].mean():.1f}" if mask.any() else "-"

    starts = first[over]
    return {"run": run.as_posix(), "mean": f"{rets.mean():.1f}", "median": f"{np.median(rets):.1f}",
            "on its back > half the steps": f"{int(over.sum())} of {len(rets)}",
            "their mean": mean(over),
            "they turn over at step": ", ".join(map(str, sorted(starts))) or "-",
            "upside down briefly": int(some.sum()), "the others' mean": mean(~over),
            "replay": how}  # fmt: skip


def staleness(run: Path, results: Path) -> str | None:
    """Why a finished run is out of date (the rule of ``runs.recorded_staleness``), or None.

    A stale run is not in its Table 3 cell, so its rollouts are left out of this table too.
    """
    cfg = read_json(run / "config.json")
    return recorded_staleness(
        cfg, ALGO_VERSIONS.get(cfg["algo"]), dataset_digest(results, cfg["task"])
    )


def _order(run: Path) -> tuple[str, int, int]:
    """Algorithm, then dataset size, then seed (``ALGO/trajs-K/seed-S``)."""
    return run.parts[-3], int(run.parts[-2].split("-")[1]), int(run.name.split("-")[1])


def main() -> None:
    """Replay every finished HalfCheetah run of the given algorithms; write the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--algos", default="gail", help="comma-separated, e.g. gail,fem,gtal")
    ap.add_argument("--results", type=Path, default=Path("results"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    root = args.results / "runs" / "halfcheetah"
    found = [
        p.parent for a in args.algos.split(",") for p in root.glob(f"{a}/trajs-*/seed-*/eval.json")
    ]
    runs = []
    for r in sorted((r for r in found if (r / "policy.pt").exists()), key=_order):
        why = staleness(r, args.results)
        if why:
            print(f"skipped {r.as_posix()}: stale ({why})")
        else:
            runs.append(r)
    rows = [row(r, *replay(r)) for r in runs]
    table = markdown_table(pd.DataFrame(rows)) if rows else "No finished, current run."
    text = ("# HalfCheetah: evaluation rollouts on the cheetah's back\n\n"
            "`python scripts/halfcheetah_flips.py` (see its docstring): each finished run's 50 "
            "deterministic evaluation rollouts replayed, bit for bit where column `replay` says "
            f"exact (on {here() or 'an unrecorded CPU'}); a run evaluated on another CPU "
            "model is replayed with the same policy and seeds but other floating-point steps, "
            "so its columns count this replay. A step is upside down when cos(pitch) < 0.\n\n"
            + table + "\n")  # fmt: skip
    out = args.results / "report" / "halfcheetah_flips.md"
    atomic_write_bytes(out, text.encode())
    print(text)


if __name__ == "__main__":
    main()
