"""One definition of done, stale and pending for experts and runs; estimates for ``--until``."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imitate.registry.algorithms import resolve
from imitate.registry.tasks import (
    ALGO_VERSIONS,
    TASKS,
)
from imitate.store.runs import (
    cpu_model,
    dataset_digest,
    read_json,
    recorded_staleness,
)
from imitate.store.timings import median_rate, rates_on, recent_seconds_per_iteration
from imitate.sweep.jobs import Job, expert_job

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
    fill: bool = False
    """``--fill``: start jobs until ``stop_at`` whether or not they can finish by then."""

    def fits(self, job: Job) -> bool:
        """Whether to start ``job`` now.

        It is, if expected to finish before ``stop_at``; with ``fill``, if ``stop_at`` has not
        come (the job then stops there with its checkpoint).
        """
        if self.fill:
            return not self.passed()
        return time.time() + self.estimates.get(job.label, 0.0) <= self.stop_at

    def passed(self) -> bool:
        """Whether ``stop_at`` has come."""
        return time.time() >= self.stop_at


# An imitation run's iteration costs more than an expert's of the same batch: the cost
# learner's update and the budget curve's episodes (measured: about 15%).
COST_LEARNER_OVERHEAD = 1.15


def estimate_seconds(
    job: Job, results: Path, resume: bool = True, pace_from: Path | None = None
) -> float | None:
    """Seconds ``job`` still needs on one core, from what this results directory measured.

    A run in flight (it has a checkpoint, and ``resume``: a stale run starts over) needs its
    iterations still to do at the median pace of its latest ``RECENT_ITERATIONS`` (its
    ``timing.csv``): the machine that ran them, which may be several times faster or slower
    than the ones that ran the finished runs.  Otherwise, where iterations of this task were
    timed on a CPU of this machine's model (``rate_here``), its env steps at that rate; else
    the median training time of finished runs of the same task, algorithm, weight and budget
    (their ``wall.json``, on whichever machines ran them); failing that, the job's env steps
    at the task's expert rate (``timing.csv``) plus 15% (the cost learner and the budget
    curve).  A run with a checkpoint but no timing needs the share of its iterations still to
    do.  ``pace_from``: another results tree measured after this one at each step (our tree,
    for another expert source's: the same algorithms and budgets on other data cost the same).
    None: nothing measured.
    """
    if job.kind != "run":
        return None
    iters, _ = job.budget()
    out = job.out_dir(results)
    done = _progress_rows(out) if resume and (out / "checkpoint.pt").exists() else 0
    if done and (pace := recent_seconds_per_iteration(out)) is not None:
        return pace * max(iters - done, 0)
    trees = [results] if pace_from is None else [results, pace_from]
    for tree in trees:
        if (rate := rate_here(job, tree)) is not None:
            return job.env_steps / rate * max(iters - done, 0) / iters
    secs = []
    walls = [w for tree in trees
             for w in job.out_dir(tree).parent.parent.glob("trajs-*/seed-*/wall.json")]  # fmt: skip
    for wall in walls:
        try:
            cfg = json.loads((wall.parent / "config.json").read_text())
            if staleness(wall.parent / "config.json", dataclasses.replace(
                    job, trajectories=cfg["trajectories"], seed=cfg["seed"])) is None:  # fmt: skip
                secs.append(float(json.loads(wall.read_text())["train_s"]))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    rates = [r for tree in trees if (r := median_rate(tree / "experts" / job.task))]
    if secs:
        est = sorted(secs)[len(secs) // 2]
    elif job.algo != "bc" and rates:
        est = COST_LEARNER_OVERHEAD * job.env_steps / rates[0]
    else:
        return None
    return est * max(iters - done, 0) / iters


def rate_here(job: Job, results: Path, cpu: str | None = None) -> float | None:
    """Env steps per second that ``job`` can expect on this machine, or None if none measured.

    The median ``steps_per_s`` (``timing.csv``) of the iterations of ``job``'s task that a CPU
    of this machine's model (``cpu``, by default ``runs.cpu_model()``) ran, by the ``versions``
    of each run's ``config.json`` (of each ``trained_by`` segment, for a run resumed across
    machines): first those of runs of the same algorithm; failing them, of the task's other
    TRPO runs; failing those, of its expert, less ``COST_LEARNER_OVERHEAD``.  The finished
    runs of another machine measure that machine, which may be several times faster (3-4x
    between the machines of the MuJoCo runs), so they come after.  BC, which samples nothing,
    has no rate.
    """
    cpu = cpu if cpu is not None else cpu_model()
    if job.kind != "run" or job.algo == "bc" or not cpu:
        return None
    same, other = [], []
    for d in job.out_dir(results).parent.parent.parent.glob("*/trajs-*/seed-*"):
        algo = d.parent.parent.name.split("-ent")[0]
        if algo != "bc":
            (same if algo == job.algo else other).extend(rates_on(d, cpu))
    expert = [r / COST_LEARNER_OVERHEAD for r in rates_on(results / "experts" / job.task, cpu)]
    for rates in (same, other, expert):
        if rates:
            return sorted(rates)[len(rates) // 2]
    return None


def _progress_rows(out: Path) -> int:
    try:
        return max(len((out / "progress.csv").read_text().splitlines()) - 1, 0)
    except OSError:
        return 0


def dry_run(
    jobs: list[Job], results: Path, preset: str, resample: dict[str, str] | None = None,
    recipe: str = "", pace_from: Path | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Per task and algorithm of ``jobs`` (a ``grid``): state counts and what is still to do.

    ``env_steps_left`` counts only what a run in flight has still to do (it resumes from its
    checkpoint); ``core_h_left`` is the estimated core-hours at this results directory's
    measured pace (``estimate_seconds``) of the jobs that have a measurement (``unestimated``
    counts those without one).  Then a row for each task's expert, if ``preset``'s
    is not done.  ``resample``: task -> why its dataset is resampled before the grid runs; its
    finished runs count as stale, for that reason (``sweep.dry_run``).  ``recipe``: the
    experts' (``expert_job``); ``pace_from``: ``estimate_seconds``'.
    """
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    tasks = list(dict.fromkeys(j.task for j in jobs))
    for job in jobs:
        algo = job.algo if not job.causal_entropy else f"{job.algo} l={job.causal_entropy:g}"
        row = rows.setdefault((job.task, algo), {"task": job.task, "algo": algo,
                                                 **dict.fromkeys(STATES, 0), "why_stale": "",
                                                 "env_steps_left": 0, "core_h_left": 0.0,
                                                 "unestimated": 0})  # fmt: skip
        st = status(job, results)
        why = None
        if st == "done" and job.task in (resample or {}):
            st, why = "stale", (resample or {})[job.task]
        row[st] += 1
        if st == "stale":
            why = why or staleness(job.out_dir(results) / "config.json", job, results)
            reasons = dict(r.rsplit(" x", 1) for r in row["why_stale"].split("; ") if r)
            reasons[str(why)] = str(int(reasons.get(str(why), 0)) + 1)
            row["why_stale"] = "; ".join(f"{k} x{v}" for k, v in reasons.items())
        if st == "done":
            continue
        out = job.out_dir(results)
        resumes = st != "stale" and (out / "checkpoint.pt").exists()
        row["env_steps_left"] += max(job.env_steps - _steps_trained(out), 0) if resumes else (
            job.env_steps)  # fmt: skip
        est = estimate_seconds(job, results, resume=st != "stale", pace_from=pace_from)
        if est is None:
            row["unestimated"] += 1
        else:
            row["core_h_left"] += est / 3600
    for t in tasks:
        ej = expert_job(t, preset, recipe=recipe)
        if status(ej, results) != "done":
            out = ej.out_dir(results)
            left = max(ej.env_steps - _steps_trained(out), 0)  # it resumes
            # an expert of another source with nothing measured yet: at our expert's pace
            rate = median_rate(out) or (median_rate(ej.out_dir(pace_from)) if pace_from else None)
            rows[(t, "expert")] = {"task": t, "algo": "expert", **dict.fromkeys(STATES, 0),
                                   "pending": 1, "why_stale": "", "env_steps_left": left,
                                   "core_h_left": left / rate / 3600 if rate else 0.0,
                                   "unestimated": 0 if rate else 1}  # fmt: skip
    return list(rows.values())


def _steps_trained(out: Path) -> int:
    """Env steps a (partly) trained run has already done, by its ``progress.csv``."""
    try:
        with open(out / "progress.csv") as f:
            header, *rest = f.read().splitlines()
        return int(rest[-1].split(",")[header.split(",").index("env_steps")]) if rest else 0
    except (OSError, ValueError, IndexError):
        return 0


def summary(jobs: list[Job], results: Path) -> list[dict[str, Any]]:
    """Per cell of ``jobs`` (a ``grid``): mean over done runs of their mean return, and std."""
    import numpy as np

    cells: dict[tuple, list[float]] = {}
    for job in jobs:
        key = (job.task, job.trajectories, job.algo, job.causal_entropy)
        cells.setdefault(key, [])
        if status(job, results) == "done":
            cells[key].append(float(read_json(job.out_dir(results) / "eval.json")["mean"]))
    return [{"task": k[0], "trajectories": k[1], "algo": k[2], "causal_entropy": k[3],
             "runs": len(v), "mean": float(np.mean(v)) if v else None,
             "std": float(np.std(v)) if v else None} for k, v in cells.items()]  # fmt: skip
