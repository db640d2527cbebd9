"""Where jobs run: in this process, a local process pool, or Ray tasks (no shared disk)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from imitate.registry.tasks import (
    get_task,
)
from imitate.store.runs import (
    ImitateError,
    RunLocked,
    atomic_write_bytes,
    run_lock,
    write_json,
)
from imitate.sweep.jobs import Job
from imitate.sweep.state import Deadline, recorded_seed, staleness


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
            from imitate.stages.expert import train_expert

            seed = recorded_seed(out, job.seed)  # resume an expert at the seed it was made with
            record = train_expert(get_task(job.task), results, seed, job.iterations,
                                  job.batch_size, backend=job.backend,
                                  stop=stop, tensorboard=board, recipe=job.recipe)  # fmt: skip
        else:
            from imitate.stages.imitation import run

            why = staleness(out / "config.json", job, results) if (
                out / "config.json").exists() else None  # fmt: skip
            stale = why is not None  # a run of another budget or dataset here: this one replaces it
            if stale and (out / "checkpoint.pt").exists():
                print(f"warning: {job.label} was in flight as another experiment ({why}): it "
                      "starts again from iteration 0", file=sys.stderr)  # fmt: skip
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
        from imitate.stages.harness import RunStopped

        if isinstance(e, RunStopped):
            return {"job": job, "status": "stopped", "error": str(e),
                    "wall_s": time.perf_counter() - t0}  # fmt: skip
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        write_json(out / "failed.json", {"job": dataclasses.asdict(job), "error": msg,
                                         "traceback": traceback.format_exc()})  # fmt: skip
        return {"job": job, "status": "failed", "error": msg,
                "wall_s": time.perf_counter() - t0}  # fmt: skip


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


def _job_inputs(job: Job, results: Path) -> dict[str, bytes]:
    """Files a job needs, relative to the results directory, for executors without shared disk."""
    files: dict[str, bytes] = {}
    if job.kind == "run":
        from imitate.stages.demos import dataset_file

        path = dataset_file(results, job.task)  # demos.npz, or the pairs.npz cut from it
        files[str(path.relative_to(results))] = path.read_bytes()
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
