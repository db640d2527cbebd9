"""``imitate run-all``: the whole pipeline as one resumable sweep (paper App. B, Table 3 grid).

A sweep is a list of jobs: the missing experts, then the missing datasets, then every run of the
grid (algorithm x task x dataset size x seed, the loop of Ho's ``im_pipeline.py``).  Finished
work (an ``eval.json`` whose config matches) is skipped; a run that raises is recorded in
``failed.json`` and retried next time, and never stops the others.  Each run holds an ``flock``
on its directory while it works, so two sweeps on one results directory never run the same run,
and a dead process cannot hold the lock (the kernel drops it).  Executors: a local process pool,
or Ray tasks that carry their inputs and bring their outputs back (no shared filesystem needed).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from imitate.registry.tasks import (
    get_task,
)
from imitate.store.runs import (
    ImitateError,
)
from imitate.store.sweeps import SweepRecord
from imitate.sweep.executors import Executor, execute, local_executor, ray_executor, run_packed
from imitate.sweep.jobs import PRESETS, Job, expert_job, get_preset, grid, interleave, resolve_tasks
from imitate.sweep.state import (
    STATES,
    Deadline,
    estimate_seconds,
    recorded_seed,
    staleness,
    status,
    summary,
)
from imitate.sweep.state import dry_run as jobstate_dry_run

__all__ = [
    "PRESETS",
    "get_preset",
    "STATES",
    "Deadline",
    "Executor",
    "Job",
    "SweepRecord",
    "dataset_staleness",
    "dry_run",
    "ensure_dataset",
    "estimate_seconds",
    "execute",
    "expert_job",
    "grid",
    "interleave",
    "local_executor",
    "ray_executor",
    "recorded_seed",
    "resolve_tasks",
    "run_packed",
    "staleness",
    "status",
    "summary",
    "sweep",
]


def dataset_staleness(task: str, results: Path, expert_pending: bool = False) -> str | None:
    """Why a sweep would (re)sample the task's dataset before its runs, or None.

    ``no dataset``; ``older sampling rule`` (``demos.SAMPLING_VERSION``); ``earlier expert``
    (``meta.json`` names another expert than ``policy.pt``, one retrained since); with
    ``expert_pending`` (the sweep will train the expert on first), ``expert still training``.
    A dataset without ``meta.json``'s expert hash (brought from elsewhere) is kept as is.
    """
    from imitate.stages.demos import SAMPLING_VERSION, data_dir, dataset_file, file_sha256

    d = data_dir(results, task)
    if not dataset_file(results, task).exists():  # demos.npz, or the pairs.npz cut from it
        return "no dataset"
    meta = _meta(d)
    recorded = meta.get("expert_sha256")
    if recorded is None:
        return None
    if (meta.get("sampling") or {}).get("version", 1) != SAMPLING_VERSION:
        return "older sampling rule"
    expert = results / "experts" / task / "policy.pt"
    if expert.exists() and recorded != file_sha256(expert):
        return "earlier expert"
    return "expert still training" if expert_pending else None


def _meta(d: Path) -> dict[str, Any]:
    """A dataset's ``meta.json``; {} when missing or unreadable."""
    with contextlib.suppress(OSError, ValueError, TypeError):
        return dict(json.loads((d / "meta.json").read_text()))
    return {}


def ensure_dataset(task: str, results: Path, backend: str = "gymnasium") -> None:
    """Sample the task's dataset from its expert if missing or stale (``dataset_staleness``).

    A stale dataset is resampled with its recorded order and seed.
    """
    from imitate.stages.demos import data_dir, sample_data

    if dataset_staleness(task, results) is None:
        return
    meta = _meta(data_dir(results, task))
    sampling = meta.get("sampling") or {}
    # The task's own expert under ``results``; else the one the dataset was made from (the
    # ordering study's datasets live in a results tree without experts).
    expert_path = None
    if not (results / "experts" / task / "policy.pt").exists() and meta.get("expert"):
        expert_path = Path(meta["expert"])
    sample_data(get_task(task), results, meta.get("trajectories"), expert_path,
                seed=meta.get("seed", 0), order=sampling.get("order", "finish"),
                workers=sampling.get("workers"))  # fmt: skip


def dry_run(
    jobs: list[Job], results: Path, preset: str, recipe: str = "", pace_from: Path | None = None
) -> list[dict[str, Any]]:
    """``jobstate.dry_run``, with the finished runs a sweep would redo counted as stale.

    A sweep resamples a dataset before the grid runs when it is of an earlier expert, or of an
    expert still training on (a raised registry budget).  ``recipe``: the experts' (``sweep``);
    ``pace_from``: another tree whose runs measure the pace (``estimate_seconds``).
    """
    resample = {}
    for t in dict.fromkeys(j.task for j in jobs):
        pending = status(expert_job(t, preset, recipe=recipe), results) != "done"
        why = dataset_staleness(t, results, expert_pending=pending)
        if why not in (None, "no dataset"):
            resample[t] = f"dataset resampled first ({why})"
    return jobstate_dry_run(jobs, results, preset, resample, recipe, pace_from)


def sweep(
    tasks: list[str],
    algos: list[str],
    preset: str,
    results: Path,
    executor: Executor,
    seeds: int | None = None,
    force: bool = False,
    report: Callable[[str], None] = print,
    backend: str = "gymnasium",
    invocation: dict[str, Any] | None = None,
    until: float | None = None,
    tensorboard: Path | None = None,
    interleaved: bool = False,
    fill: bool = False,
    sizes: list[int] | None = None,
    recipe: str = "",
    pace_from: Path | None = None,
) -> dict[str, int]:
    """Run the whole pipeline for the grid; returns counts of done / failed / locked jobs.

    Each call also keeps a record of itself (``SweepRecord``: when, at which revision, with
    which options, what it did), rewritten after every finished job.  ``until`` (a
    ``time.time()``) is ``run-all --until``: jobs expected to end after it are not started
    (``deferred``), and TRPO runs and experts still going at it stop with their checkpoints
    (``stopped``), for the next invocation to resume; with ``fill`` jobs are started until
    ``until`` whether or not they can finish (every core busy to the end).  ``interleaved`` runs
    the grid in the order of ``interleave``; ``sizes`` keeps only those dataset sizes (``grid``).
    ``recipe``: the missing experts' (``expert_job``; ``paper``: ``--experts paper-recipe``);
    ``pace_from``: another tree whose runs measure the pace of ``until``'s estimates.
    """
    runs = grid(tasks, algos, preset, seeds, backend, sizes)
    if interleaved:
        runs = interleave(runs)
    if tensorboard is not None:  # scalars of every job also go to TensorBoard (local executor)
        runs = [dataclasses.replace(j, tensorboard=str(tensorboard)) for j in runs]
    counts = {"done": 0, "failed": 0, "locked": 0, "skipped": 0, "deferred": 0, "stopped": 0}
    t0 = time.monotonic()
    steps_done = [0]
    root = get_preset(preset).root
    record = SweepRecord(results / root, {
        "tasks": tasks, "algos": algos, "preset": preset, "seeds": seeds, "force": force,
        "backend": backend, **({"sizes": sizes} if sizes is not None else {}),
        **(invocation or {})})  # fmt: skip

    def done(res: dict[str, Any]) -> None:
        job, st = res["job"], res["status"]
        counts[st] += 1
        record.update(counts, steps_done[0] + (job.env_steps if st == "done" else 0))
        if st == "done":
            steps_done[0] += job.env_steps
            msg = f"{res['mean']:.2f} +/- {res['std']:.2f}"
        elif st == "failed":
            msg = f"FAILED: {res['error']}"
        elif st == "skipped":
            msg = "finished by another sweep"
        elif st == "deferred":
            msg = "not started: would not finish before --until"
        elif st == "stopped":
            msg = f"stopped at --until, checkpoint kept ({res['error']})"
        else:
            msg = "running in another sweep"
        rate = steps_done[0] / max(time.monotonic() - t0, 1e-9)
        finished = sum(counts.values()) - skipped_before
        speed = f", {rate:,.0f} env steps/s overall" if rate > 0 else ""  # BC trains on no env
        report(f"[{finished}/{total}] {job.label}: {msg} ({res['wall_s']:.0f}s{speed})")

    experts = [dataclasses.replace(expert_job(t, preset, backend, recipe),
                                   tensorboard=str(tensorboard) if tensorboard else None)
               for t in tasks]  # fmt: skip
    todo_experts = [j for j in experts if status(j, results) != "done"]
    todo_runs = [j for j in runs if force or status(j, results) != "done"]
    counts["skipped"] = skipped_before = len(runs) - len(todo_runs)
    total = len(todo_experts) + len(todo_runs)
    report(f"{len(runs)} runs in the grid: {counts['skipped']} done, {len(todo_runs)} to run; "
           f"{len(todo_experts)} experts to train")  # fmt: skip
    record.update(counts, 0)
    deadline = None
    if until is not None:
        est = {j.label: e for j in todo_runs
               if (e := estimate_seconds(j, results, pace_from=pace_from)) is not None}  # fmt: skip
        deadline = Deadline(until, est, fill)
    try:
        if todo_experts:
            executor(todo_experts, results, False, done, deadline)
        ready = set()
        for t in tasks:
            if status(expert_job(t, preset, recipe=recipe), results) == "done":
                try:
                    ensure_dataset(t, results, backend)
                    ready.add(t)
                except ImitateError as e:
                    report(f"dataset {t}: FAILED: {e}")
        # A dataset resampled just now (its expert retrained) makes its finished runs stale:
        # they rerun in this sweep, not the next.
        planned = set(todo_runs)
        new = {j for j in runs if j not in planned and status(j, results) != "done"}
        if new:
            report(f"{len(new)} finished runs are stale on a resampled dataset and rerun")
            todo_runs = [j for j in runs if j in planned or j in new]  # grid order
            total += len(new)
            counts["skipped"] -= len(new)
            skipped_before -= len(new)
            if deadline is not None:
                est = {j.label: estimate_seconds(j, results, pace_from=pace_from) for j in new}
                deadline.estimates.update({k: e for k, e in est.items() if e is not None})
        blocked = [j for j in todo_runs if j.task not in ready]
        counts["failed"] += len(blocked)
        executor([j for j in todo_runs if j.task in ready], results, force, done, deadline)
    except BaseException:
        record.update(counts, steps_done[0], "interrupted")
        raise
    record.update(counts, steps_done[0], "finished")
    return counts
