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
import os
import platform
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from datetime import UTC, datetime
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from imitate.algorithms import UnknownAlgorithm, resolve
from imitate.runs import (
    ImitateError,
    RunLocked,
    atomic_write_bytes,
    dataset_digest,
    git_revision,
    read_json,
    recorded_staleness,
    run_lock,
    write_json,
)
from imitate.tasks import (
    ALGO_VERSIONS,
    TASK_GROUPS,
    TASKS,
    Task,
    get_task,
    table3_variants,
)

PRESETS = ("paper", "quick", "smoke")
QUICK_SEEDS = 1
"""quick: one run of the smallest and largest dataset sizes at the paper's whole budget.

Issue 17: at 1/5 of Table 2's iterations GAIL on CartPole has not settled (its committed paper
runs sit between 50 and 160 at iteration 50 and reach 200 from about iteration 200), so a
first run at that budget contradicted the paper; sizes and seeds are cut instead."""


@dataclass(frozen=True, slots=True)
class Job:
    """One unit of work: an expert, or one imitation run."""

    kind: str
    """``expert`` or ``run``."""
    task: str
    algo: str = "expert"
    trajectories: int = 0
    seed: int = 0
    causal_entropy: float = 0.0
    iterations: int | None = None
    """TRPO iterations (BC: minibatch steps); None: the task's default."""
    batch_size: int | None = None
    root: str = "runs"
    backend: str = "gymnasium"
    tensorboard: str | None = None
    """``--tensorboard`` root: the job's scalars go under it, at its results path."""
    algo_ref: str = ""
    """A plug-in's ``MODULE:CLASS`` (or entry-point name); ``algo`` is then its ``name``."""

    @property
    def label(self) -> str:
        """Short human name."""
        if self.kind == "expert":
            return f"expert {self.task}"
        ent = f" lambda={self.causal_entropy:g}" if self.causal_entropy else ""
        return f"{self.algo} {self.task} k={self.trajectories}{ent} seed={self.seed}"

    def out_dir(self, results: Path) -> Path:
        """Where the job writes."""
        if self.kind == "expert":
            return results / "experts" / self.task
        from imitate.imitation import run_dir

        return run_dir(results, self.task, self.algo, self.trajectories, self.seed,
                       self.causal_entropy, self.root)  # fmt: skip

    def budget(self) -> tuple[int, int]:
        """(iterations, pairs per iteration) actually used; BC: (steps, 0)."""
        t = TASKS[self.task]
        if self.kind == "expert":
            return self.iterations or t.expert_iters, self.batch_size or t.expert_batch
        if self.algo == "bc":
            return self.iterations or t.bc_steps, 0
        return self.iterations or t.imitation_iters, self.batch_size or t.steps_per_iter

    @property
    def env_steps(self) -> int:
        """Nominal env steps the job costs (training only)."""
        iters, batch = self.budget()
        return iters * batch


def resolve_tasks(spec: str) -> list[str]:
    """``cartpole,hopper`` or group names (classic, mujoco, reacher, all) -> task names."""
    names: list[str] = []
    for part in (p.strip() for p in spec.split(",") if p.strip()):
        for name in TASK_GROUPS.get(part, (part,)):
            get_task(name)
            if name not in names:
                names.append(name)
    if not names:
        raise ImitateError("no tasks given")
    return names


def grid(
    tasks: list[str],
    algos: list[str],
    preset: str,
    seeds: int | None = None,
    backend: str = "gymnasium",
) -> list[Job]:
    """The runs of ``preset`` for ``tasks`` and ``algos`` (experts not included).

    ``paper``: Table 2 budgets, the appendix's dataset sizes and runs per configuration
    (7 / 5 / 1), and for Reacher BC plus GAIL at lambda 0, 1e-3, 1e-2.  ``quick``: the paper's
    budget, one run of the smallest and largest dataset sizes.  ``smoke``: 2 iterations of 500
    pairs, 1 seed, the smallest and largest dataset sizes, for tests.
    """
    if preset not in PRESETS:
        raise ImitateError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    specs = {}
    for a in algos:
        try:
            spec = resolve(a)
        except UnknownAlgorithm as e:
            raise ImitateError(str(e)) from None
        specs[spec.name] = spec
    if seeds is not None and seeds <= 0:
        raise ImitateError(f"--seeds must be positive, got {seeds}")
    jobs = []
    root = "runs" if preset == "paper" else f"runs-{preset}"
    for name in tasks:
        t = TASKS[name]
        n_seeds = (
            seeds or {"paper": t.seeds, "quick": min(QUICK_SEEDS, t.seeds), "smoke": 1}[preset]
        )
        ends = (t.dataset_sizes[0], t.dataset_sizes[-1])
        sizes = t.dataset_sizes if preset == "paper" else ends
        for algo, lam in table3_variants(name, list(specs)):
            ref = specs[algo].ref if not specs[algo].in_paper else ""
            for k in sizes:
                for s in range(n_seeds):
                    iters, batch = _preset_budget(t, algo, preset)
                    jobs.append(Job("run", name, algo, k, s, lam, iters, batch, root, backend,
                                    algo_ref=ref))  # fmt: skip
    return jobs


def interleave(jobs: list[Job]) -> list[Job]:
    """The same jobs, ordered so that every task has its smallest and largest cells early.

    By seed, then dataset size (smallest, largest, then the rest ascending), then task and
    algorithm in grid order: HalfCheetah k=4, Hopper k=4, ..., then every task's k=25, ... (the
    order issue 14 asks of the MuJoCo program).
    """
    tasks = list(dict.fromkeys(j.task for j in jobs))
    algos = list(dict.fromkeys(j.algo for j in jobs))

    def rank(j: Job) -> tuple[int, int, int, int, int, float]:
        sizes = TASKS[j.task].dataset_sizes
        order = [sizes[0], sizes[-1], *sizes[1:-1]]
        return (
            j.seed,
            order.index(j.trajectories) if j.trajectories in order else len(order),
            tasks.index(j.task),
            algos.index(j.algo),
            j.trajectories,
            j.causal_entropy,
        )

    return sorted(jobs, key=rank)


def _preset_budget(t: Task, algo: str, preset: str) -> tuple[int | None, int | None]:
    if preset == "smoke":
        return (50, None) if algo == "bc" else (2, 500)
    return None, None  # paper and quick: Table 2's budget


def expert_job(task: str, preset: str, backend: str = "gymnasium") -> Job:
    """The expert a task needs (paper budget, except ``smoke``: 3 iterations of 500 pairs)."""
    if preset == "smoke":
        return Job("expert", task, iterations=3, batch_size=500, backend=backend)
    return Job("expert", task, backend=backend)


STATES = ("done", "stale", "pending", "failed")


def status(job: Job, results: Path) -> str:
    """``done``, ``stale``, ``failed`` or ``pending``.

    An expert is done when it has an ``eval.json`` and trained at least the job's iterations
    (so a raised registry budget resumes it); a run, when its ``eval.json`` is of this job's
    config, of the dataset now on disk (a resampled dataset reruns its runs) and of the
    algorithm's current version (``tasks.ALGO_VERSIONS``).  A finished run that fails one of
    these is ``stale`` (``staleness`` says why); ``run-all`` reruns stale and pending runs alike.
    """
    out = job.out_dir(results)
    if job.kind == "expert":
        finished = (out / "eval.json").exists() and (out / "policy.pt").exists()
        return "done" if finished and _expert_budget_met(out, job) else "pending"
    if (out / "eval.json").exists():
        return "done" if staleness(out / "config.json", job, results) is None else "stale"
    return "failed" if (out / "failed.json").exists() else "pending"


def _expert_budget_met(out: Path, job: Job) -> bool:
    try:
        c = json.loads((out / "config.json").read_text())
        trained = int(c["trpo"]["iterations"])
    except (OSError, ValueError, KeyError, TypeError):
        return True  # an expert brought from elsewhere, without our config: take it as it is
    return trained >= (job.iterations or TASKS[job.task].expert_iters)


def recorded_seed(out: Path, default: int) -> int:
    """The seed an existing run directory was trained with (MountainCar's expert: seed 4)."""
    try:
        return int(json.loads((out / "config.json").read_text())["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return default


def _config_matches(path: Path, job: Job, results: Path | None = None) -> bool:
    return staleness(path, job, results) is None


def staleness(path: Path, job: Job, results: Path | None = None) -> str | None:
    """Why the run recorded in ``path`` (its ``config.json``) is not ``job``'s; None if it is.

    The reasons: ``no config``, ``other run`` (task, algorithm, size, seed or weight differ),
    ``older algorithm`` (an ``algo_version`` below ``tasks.ALGO_VERSIONS``; none recorded is
    version 1), ``dataset resampled`` (another ``demos.npz`` hash than the file on disk) and
    ``other budget``.
    """
    try:
        c = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return "no config"
    keys = {"task": job.task, "algo": job.algo, "trajectories": job.trajectories,
            "seed": job.seed, "causal_entropy": job.causal_entropy}  # fmt: skip
    if any(c.get(k) != v for k, v in keys.items()):
        return "other run"
    digest = dataset_digest(results, job.task) if results is not None else None
    version = ALGO_VERSIONS.get(job.algo) or (resolve(job.algo_ref).version if job.algo_ref
                                              else None)  # fmt: skip
    why = recorded_staleness(c, version, digest)
    if why is not None:
        return why
    iters, batch = job.budget()
    if job.algo == "bc":
        same = c.get("bc", {}).get("steps") == iters
    else:
        same = (c.get("trpo", {}).get("iterations"), c.get("trpo", {}).get("batch_size")) == (
            iters, batch
        )  # fmt: skip
    return None if same else "other budget"


@dataclass(frozen=True, slots=True)
class Deadline:
    """``run-all --until``: when to stop, and how long each job still needs (seconds)."""

    stop_at: float
    """Wall-clock time (``time.time()``) at which runs in flight stop, keeping checkpoints."""
    estimates: dict[str, float]
    """Job label -> estimated seconds still needed; a job without one is assumed to fit."""

    def fits(self, job: Job) -> bool:
        """Whether ``job`` is expected to finish before ``stop_at`` if started now."""
        return time.time() + self.estimates.get(job.label, 0.0) <= self.stop_at

    def passed(self) -> bool:
        """Whether ``stop_at`` has come."""
        return time.time() >= self.stop_at


def estimate_seconds(job: Job, results: Path) -> float | None:
    """Seconds ``job`` still needs on one core, from what this results directory measured.

    The median training time of finished runs of the same task, algorithm, weight and budget
    (their ``wall.json``); failing that, the job's env steps at the task's expert rate
    (``timing.csv``) plus 15% (the cost learner and the budget curve).  A run with a
    checkpoint needs only the share of its iterations still to do.  None: nothing measured.
    """
    if job.kind != "run":
        return None
    iters, _ = job.budget()
    out = job.out_dir(results)
    secs = []
    for wall in out.parent.parent.glob("trajs-*/seed-*/wall.json"):
        try:
            cfg = json.loads((wall.parent / "config.json").read_text())
            if staleness(wall.parent / "config.json", dataclasses.replace(
                    job, trajectories=cfg["trajectories"], seed=cfg["seed"])) is None:  # fmt: skip
                secs.append(float(json.loads(wall.read_text())["train_s"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    if secs:
        est = sorted(secs)[len(secs) // 2]
    elif job.algo != "bc":
        try:
            with open(results / "experts" / job.task / "timing.csv") as f:
                header, *rows = f.read().splitlines()
            col = header.split(",").index("steps_per_s")
            rates = sorted(float(r.split(",")[col]) for r in rows)
            est = 1.15 * job.env_steps / rates[len(rates) // 2]
        except (OSError, ValueError, IndexError, ZeroDivisionError):
            return None
    else:
        return None
    done = _progress_rows(out) if (out / "checkpoint.pt").exists() else 0
    return est * max(iters - done, 0) / iters


def _progress_rows(out: Path) -> int:
    try:
        return max(len((out / "progress.csv").read_text().splitlines()) - 1, 0)
    except OSError:
        return 0


def execute(
    job: Job, results: Path, force: bool = False, deadline: Deadline | None = None
) -> dict[str, Any]:
    """Run one job in this process; never raises (failures are returned and recorded).

    With a ``deadline``, a job not expected to finish before it is ``deferred`` (not started),
    and a TRPO run still going when it comes is ``stopped``: it keeps its checkpoint, and the
    next invocation resumes it bit-identically.
    """
    import torch

    torch.set_num_threads(1)
    os.environ["IMITATE_QUIET"] = "1"
    out = job.out_dir(results)
    t0 = time.perf_counter()
    if deadline is not None and not deadline.fits(job):
        return {"job": job, "status": "deferred", "wall_s": 0.0}
    stop = deadline.passed if deadline is not None else None
    board = Path(job.tensorboard) if job.tensorboard else None
    try:
        if job.kind == "expert":
            from imitate.expert import train_expert

            seed = recorded_seed(out, job.seed)  # resume an expert at the seed it was made with
            record = train_expert(get_task(job.task), results, seed, job.iterations,
                                  job.batch_size, backend=job.backend,
                                  stop=stop, tensorboard=board)  # fmt: skip
        else:
            from imitate.imitation import run

            stale = (out / "config.json").exists() and not _config_matches(
                out / "config.json", job, results
            )  # a run of another budget or dataset in this place: this sweep's replaces it
            record = run(get_task(job.task), job.algo_ref or job.algo, job.trajectories, job.seed,
                         results,
                         job.iterations, job.batch_size, job.causal_entropy, None,
                         force or stale, job.root, job.backend, stop, board)  # fmt: skip
        (out / "failed.json").unlink(missing_ok=True)
        st = "skipped" if record.get("reused") else "done"  # finished meanwhile elsewhere
        return {"job": job, "status": st, "mean": record["mean"], "std": record["std"],
                "wall_s": time.perf_counter() - t0}  # fmt: skip
    except RunLocked:
        return {"job": job, "status": "locked", "wall_s": 0.0}
    except Exception as e:  # noqa: BLE001 - one failed run must not take the sweep down
        from imitate.expert import RunStopped

        if isinstance(e, RunStopped):
            return {"job": job, "status": "stopped", "error": str(e),
                    "wall_s": time.perf_counter() - t0}  # fmt: skip
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        write_json(out / "failed.json", {"job": dataclasses.asdict(job), "error": msg,
                                         "traceback": traceback.format_exc()})  # fmt: skip
        return {"job": job, "status": "failed", "error": msg,
                "wall_s": time.perf_counter() - t0}  # fmt: skip


def ensure_dataset(task: str, results: Path, backend: str = "gymnasium") -> None:
    """Sample the task's dataset from its expert if missing or stale.

    Stale: ``meta.json`` names another expert (one retrained since), or was made by an older
    sampling rule (``demos.SAMPLING_VERSION``); it is resampled with its recorded order and
    seed.  A dataset without ``meta.json`` (brought from elsewhere) is kept as is.
    """
    from imitate.demos import SAMPLING_VERSION, data_dir, file_sha256, sample_data

    d = data_dir(results, task)
    meta: dict[str, Any] = {}
    if (d / "meta.json").exists():
        with contextlib.suppress(OSError, json.JSONDecodeError):
            meta = json.loads((d / "meta.json").read_text())
    sampling = meta.get("sampling") or {}
    if (d / "demos.npz").exists():
        expert = results / "experts" / task / "policy.pt"
        recorded = meta.get("expert_sha256")
        if recorded is None:
            return
        current_rule = sampling.get("version", 1) == SAMPLING_VERSION
        if current_rule and (not expert.exists() or recorded == file_sha256(expert)):
            return
    # The task's own expert under ``results``; else the one the dataset was made from (the
    # ordering study's datasets live in a results tree without experts).
    expert_path = None
    if not (results / "experts" / task / "policy.pt").exists() and meta.get("expert"):
        expert_path = Path(meta["expert"])
    sample_data(get_task(task), results, meta.get("trajectories"), expert_path,
                seed=meta.get("seed", 0), order=sampling.get("order", "finish"),
                workers=sampling.get("workers"))  # fmt: skip


Executor = Callable[
    [list[Job], Path, bool, Callable[[dict[str, Any]], None], "Deadline | None"], None
]


def local_executor(jobs: int) -> Executor:
    """A process pool of ``jobs`` workers, one torch thread each."""

    def submit_all(todo: list[Job], results: Path, force: bool,
                   done: Callable[[dict[str, Any]], None],
                   deadline: Deadline | None = None) -> None:  # fmt: skip
        if jobs == 1:
            for job in todo:
                done(execute(job, results, force, deadline))
            return
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures: set[Future] = {pool.submit(execute, j, results, force, deadline)
                                    for j in todo}  # fmt: skip
            try:
                while futures:
                    finished, futures = wait(futures, return_when=FIRST_COMPLETED)
                    for f in finished:
                        done(f.result())
            except KeyboardInterrupt:
                pool.shutdown(wait=True, cancel_futures=True)
                raise

    return submit_all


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
) -> dict[str, int]:
    """Run the whole pipeline for the grid; returns counts of done / failed / locked jobs.

    Each call also keeps a record of itself (``SweepRecord``: when, at which revision, with
    which options, what it did), rewritten after every finished job.  ``until`` (a
    ``time.time()``) is ``run-all --until``: jobs expected to end after it are not started
    (``deferred``), and TRPO runs and experts still going at it stop with their checkpoints
    (``stopped``), for the next invocation to resume.  ``interleaved`` runs the grid in the
    order of ``interleave``.
    """
    runs = grid(tasks, algos, preset, seeds, backend)
    if interleaved:
        runs = interleave(runs)
    if tensorboard is not None:  # scalars of every job also go to TensorBoard (local executor)
        runs = [dataclasses.replace(j, tensorboard=str(tensorboard)) for j in runs]
    counts = {"done": 0, "failed": 0, "locked": 0, "skipped": 0, "deferred": 0, "stopped": 0}
    t0 = time.monotonic()
    steps_done = [0]
    root = "runs" if preset == "paper" else f"runs-{preset}"
    record = SweepRecord(results / root, {
        "tasks": tasks, "algos": algos, "preset": preset, "seeds": seeds, "force": force,
        "backend": backend, **(invocation or {})})  # fmt: skip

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

    experts = [dataclasses.replace(expert_job(t, preset, backend),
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
        est = {j.label: e for j in todo_runs if (e := estimate_seconds(j, results)) is not None}
        deadline = Deadline(until, est)
    try:
        if todo_experts:
            executor(todo_experts, results, False, done, deadline)
        ready = set()
        for t in tasks:
            if status(expert_job(t, preset), results) == "done":
                try:
                    ensure_dataset(t, results, backend)
                    ready.add(t)
                except ImitateError as e:
                    report(f"dataset {t}: FAILED: {e}")
        blocked = [j for j in todo_runs if j.task not in ready]
        counts["failed"] += len(blocked)
        executor([j for j in todo_runs if j.task in ready], results, force, done, deadline)
    except BaseException:
        record.update(counts, steps_done[0], "interrupted")
        raise
    record.update(counts, steps_done[0], "finished")
    return counts


class SweepRecord:
    """``ROOT/sweeps/START-PID.json``: one sweep invocation, rewritten as it goes.

    Start and last-update times (UTC), wall seconds, git revision, host, the options, the job
    counts and the nominal env steps of the runs it finished; ``status`` is ``running`` until
    it ends (``finished`` or ``interrupted``), so a killed sweep still leaves its last update.
    These files are where a block's wall time is read from (``imitate report``).
    """

    def __init__(self, root: Path, options: dict[str, Any]):
        """Name the record after the start time and process id."""
        self.t0, self.start = time.monotonic(), datetime.now(UTC)
        self.revision = git_revision()
        stamp = self.start.strftime("%Y%m%dT%H%M%S.%fZ")
        self.path = root / "sweeps" / f"{stamp}-{os.getpid()}.json"
        self.options = options
        _clean_dead_records(root / "sweeps")

    def update(self, counts: dict[str, int], env_steps: int, state: str = "running") -> None:
        """Rewrite the record with the current counts (never fails the sweep)."""
        try:
            write_json(self.path, {
                "started": self.start.isoformat(timespec="seconds"),
                "updated": datetime.now(UTC).isoformat(timespec="seconds"),
                "wall_s": round(time.monotonic() - self.t0, 1),
                "status": state, "git_revision": self.revision, "host": platform.node(),
                "cpus": os.cpu_count(), "options": self.options, "counts": dict(counts),
                "env_steps_done": env_steps})  # fmt: skip
        except OSError:
            pass  # the record is informational; the runs' own files are what count


def _clean_dead_records(directory: Path) -> None:
    """Remove temp files that killed sweeps left while rewriting their records.

    A record's temp file is ``.START-PID.json.XXXX.tmp``; it is a dead writer's when no process
    PID is alive (a live sweep may be writing its own right now).
    """
    for p in directory.glob(".*.json.*.tmp"):
        try:
            pid = int(p.name[1:].split(".json.")[0].rsplit("-", 1)[1])
            os.kill(pid, 0)
        except (ValueError, IndexError, ProcessLookupError):
            p.unlink(missing_ok=True)
        except PermissionError:
            pass  # alive, another user's


def dry_run(
    tasks: list[str],
    algos: list[str],
    preset: str,
    results: Path,
    seeds: int | None = None,
    backend: str = "gymnasium",
) -> list[dict[str, Any]]:
    """Per task and algorithm: done / pending / failed counts and env steps still to do."""
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for job in grid(tasks, algos, preset, seeds, backend):
        algo = job.algo if not job.causal_entropy else f"{job.algo} l={job.causal_entropy:g}"
        row = rows.setdefault((job.task, algo), {"task": job.task, "algo": algo,
                                                 **dict.fromkeys(STATES, 0), "why_stale": "",
                                                 "env_steps_left": 0})  # fmt: skip
        st = status(job, results)
        row[st] += 1
        if st == "stale":
            why = staleness(job.out_dir(results) / "config.json", job, results)
            reasons = dict(r.rsplit(" x", 1) for r in row["why_stale"].split("; ") if r)
            reasons[str(why)] = str(int(reasons.get(str(why), 0)) + 1)
            row["why_stale"] = "; ".join(f"{k} x{v}" for k, v in reasons.items())
        if st != "done":
            row["env_steps_left"] += job.env_steps
    for t in tasks:
        ej = expert_job(t, preset)
        if status(ej, results) != "done":
            left = max(ej.env_steps - _steps_trained(ej.out_dir(results)), 0)  # it resumes
            rows[(t, "expert")] = {"task": t, "algo": "expert", **dict.fromkeys(STATES, 0),
                                   "pending": 1, "why_stale": "",
                                   "env_steps_left": left}  # fmt: skip
    return list(rows.values())


def _steps_trained(out: Path) -> int:
    """Env steps a (partly) trained run has already done, by its ``progress.csv``."""
    try:
        with open(out / "progress.csv") as f:
            header, *rest = f.read().splitlines()
        return int(rest[-1].split(",")[header.split(",").index("env_steps")]) if rest else 0
    except (OSError, ValueError, IndexError):
        return 0


def summary(
    tasks: list[str],
    algos: list[str],
    preset: str,
    results: Path,
    seeds: int | None = None,
    backend: str = "gymnasium",
) -> list[dict[str, Any]]:
    """Mean over runs of per-run mean return, and the population std across runs, per cell."""
    import numpy as np

    cells: dict[tuple, list[float]] = {}
    for job in grid(tasks, algos, preset, seeds, backend):
        key = (job.task, job.trajectories, job.algo, job.causal_entropy)
        cells.setdefault(key, [])
        if status(job, results) == "done":
            cells[key].append(float(read_json(job.out_dir(results) / "eval.json")["mean"]))
    return [{"task": k[0], "trajectories": k[1], "algo": k[2], "causal_entropy": k[3],
             "runs": len(v), "mean": float(np.mean(v)) if v else None,
             "std": float(np.std(v)) if v else None} for k, v in cells.items()]  # fmt: skip


def _job_inputs(job: Job, results: Path) -> dict[str, bytes]:
    """Files a job needs, relative to the results directory, for executors without shared disk."""
    files: dict[str, bytes] = {}
    if job.kind == "run":
        rel = Path("data") / job.task / "demos.npz"
        files[str(rel)] = (results / rel).read_bytes()
    ckpt = job.out_dir(results) / "checkpoint.pt"
    if ckpt.exists():  # resume where an interrupted attempt stopped
        files[str(ckpt.relative_to(results))] = ckpt.read_bytes()
    return files


def run_packed(
    job: Job, inputs: dict[str, bytes], force: bool, deadline: Deadline | None = None
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Run ``job`` in a scratch results directory built from ``inputs``; return its outputs."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="imitate-") as tmp:
        root = Path(tmp)
        for rel, data in inputs.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(data)
        res = execute(job, root, force, deadline)
        out = job.out_dir(root)
        files = {str(p.relative_to(root)): p.read_bytes() for p in out.iterdir()
                 if p.is_file() and not p.name.startswith(".")}  # fmt: skip
    return res, files


def ray_executor(address: str | None) -> Executor:
    """Each job a Ray task with ``num_cpus=1``; inputs travel with it, outputs come back here."""
    try:
        import ray
    except ImportError:
        raise ImitateError("the Ray executor needs `pip install 'imitate[ray]'`") from None

    def submit_all(todo: list[Job], results: Path, force: bool,
                   done: Callable[[dict[str, Any]], None],
                   deadline: Deadline | None = None) -> None:  # fmt: skip
        if not todo:
            return
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)  # fmt: skip
        remote = ray.remote(num_cpus=1, max_retries=0)(run_packed)
        # A bounded window of tasks in flight: inputs are shipped, and locks held, only for
        # those (two per cluster CPU keeps every worker busy).
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = list(todo)
        pending: dict[Any, tuple[Job, contextlib.ExitStack]] = {}
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    job = queue.pop(0)
                    lock = contextlib.ExitStack()
                    try:  # the driver holds each run's lock while its task is out
                        lock.enter_context(run_lock(job.out_dir(results)))
                    except RunLocked:
                        done({"job": job, "status": "locked", "wall_s": 0.0})
                        continue
                    if deadline is not None and not deadline.fits(job):
                        lock.close()
                        done({"job": job, "status": "deferred", "wall_s": 0.0})
                        continue
                    pending[remote.remote(job, _job_inputs(job, results), force,
                                          deadline)] = (job, lock)  # fmt: skip
                ready, _ = ray.wait(list(pending), num_returns=1)
                job, lock = pending.pop(ready[0])
                with lock:
                    try:
                        res, files = ray.get(ready[0])
                    except Exception as e:  # noqa: BLE001 - a lost worker fails one job only
                        msg = str(e).splitlines()[0][:300] if str(e) else type(e).__name__
                        res = {"job": job, "status": "failed", "error": msg, "wall_s": 0.0}
                        files = {str((job.out_dir(results) / "failed.json").relative_to(
                            results)): json.dumps({"job": dataclasses.asdict(job),
                                                   "error": msg}).encode()}  # fmt: skip
                    # eval.json, the completion marker, lands last
                    for rel in sorted(files, key=lambda r: r.endswith("eval.json")):
                        atomic_write_bytes(results / rel, files[rel])
                done(res)
        finally:
            for _, lock in pending.values():
                lock.close()

    return submit_all
