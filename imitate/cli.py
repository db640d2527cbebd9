"""The ``imitate`` command line: parse, call a stage, print.  No logic lives here.

Stage modules are imported inside the commands so that ``imitate --help`` and ``imitate tasks``
stay fast.  Every expected failure (bad input, missing or corrupt files) is an ``ImitateError``
or ``ValueError`` and is printed as one line with exit code 1, never a traceback.
"""

from __future__ import annotations

import functools
import json
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from imitate.runs import ImitateError
from imitate.tasks import TASKS, UnknownTaskError, get_task

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Regenerate the experiments of GAIL (Ho & Ermon 2016): experts, data, BC/FEM/GTAL/GAIL.",
)

F = TypeVar("F", bound=Callable[..., Any])
ResultsOpt = Annotated[Path, typer.Option("--results", help="Results directory.")]
BackendOpt = Annotated[
    str, typer.Option("--backend", help="Simulator: gymnasium, or envpool (optional extra).")
]


def _fail(msg: str) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code=1)


def clean_errors(fn: F) -> F:
    """Turn expected failures into one line on stderr and exit code 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if threading.current_thread() is threading.main_thread():
            # `kill PID` (SIGTERM) stops like Ctrl-C: the finished iterations and runs are kept,
            # a sweep records itself as interrupted, and the same command resumes.
            signal.signal(signal.SIGTERM, _interrupt)
        try:
            return fn(*args, **kwargs)
        except UnknownTaskError as e:
            _fail(str(e.args[0]))
        except (ImitateError, ValueError) as e:
            _fail(str(e))
        except OSError as e:  # a file system problem: say which file, not a traceback
            _fail(f"{e.strerror or e}: {e.filename}" if e.filename else str(e))
        except KeyboardInterrupt:
            typer.echo("interrupted; rerun the same command to resume", err=True)
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _parse_until(text: str) -> float:
    """``--until``: HH:MM today (tomorrow if already past), or an ISO date and time."""
    import datetime as dt

    try:
        if len(text) <= 5 and ":" in text:
            hh, mm = (int(x) for x in text.split(":"))
            now = dt.datetime.now()
            when = now.replace(hour=hh, minute=mm, second=0, microsecond=0)
            if when <= now:
                when += dt.timedelta(days=1)
        else:
            when = dt.datetime.fromisoformat(text)
        return when.timestamp()
    except ValueError:
        raise ImitateError(f"--until must be HH:MM or an ISO date and time, got {text!r}") from None


TensorBoardOpt = Annotated[
    Path | None,
    typer.Option(
        help="Also write progress.csv's scalars as TensorBoard events under DIR, one "
        "directory per run named like its results path (imitate[tensorboard])."
    ),
]


def _positive(name: str, value: int | None) -> None:
    if value is not None and value <= 0:
        raise ImitateError(f"{name} must be positive, got {value}")


@app.command("tasks")
def tasks_cmd() -> None:
    """Print the task registry: the paper's per-task settings and our deviations."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="imitate tasks (values from SPEC.md and the paper's App. B)")
    for col in ("task", "env (paper's)", "cap", "obs", "act", "sub", "sizes", "runs",
                "Table 2 iters x pairs", "expert budget"):  # fmt: skip
        table.add_column(col)
    for t in TASKS.values():
        table.add_row(
            t.name,
            f"{t.env_id} ({t.paper_env_id})",
            str(t.horizon),
            f"{t.obs_dim}" + (f" ({t.paper_obs_dim})" if t.obs_dim != t.paper_obs_dim else ""),
            f"{t.act_dim} {'discrete' if t.discrete else 'cont.'}",
            str(t.subsample_every),
            ",".join(map(str, t.dataset_sizes)),
            str(t.seeds),
            f"{t.imitation_iters} ({t.paper_iters}) x {t.steps_per_iter}",
            f"{t.expert_iters} x {t.expert_batch}",
        )
    console = Console(width=max(130, Console().width))
    console.print(table)
    console.print("Deviations from the paper:")
    for t in TASKS.values():
        for note in t.notes:
            console.print(f"  {t.name}: {note}")


@app.command("train-expert")
@clean_errors
def train_expert_cmd(
    task: Annotated[str, typer.Argument(help="Task name (see `imitate tasks`).")],
    iterations: Annotated[int | None, typer.Option(help="TRPO iterations.")] = None,
    batch_size: Annotated[int | None, typer.Option(help="Pairs per iteration.")] = None,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    results: ResultsOpt = Path("results"),
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="TRPO override KEY=VALUE.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Start over, discarding any checkpoint.")] = False,
    backend: BackendOpt = "gymnasium",
    tensorboard: TensorBoardOpt = None,
) -> None:
    """Train TASK's expert with the paper's TRPO on the true reward (resumes if interrupted)."""
    t = get_task(task)
    _positive("--iterations", iterations)
    _positive("--batch-size", batch_size)
    from imitate.expert import train_expert

    record = train_expert(t, results, seed, iterations, batch_size, set_ or [], force, backend,
                          tensorboard=tensorboard)  # fmt: skip
    typer.echo(
        f"{task} expert: {record['mean']:.2f} +/- {record['std']:.2f} over {record['episodes']} "
        f"deterministic rollouts -> {results / 'experts' / task}"
    )


@app.command("evaluate")
@clean_errors
def evaluate_cmd(
    task: Annotated[str, typer.Argument(help="Task name.")],
    policy: Annotated[
        Path | None, typer.Option(help="Policy file (default: TASK's expert).")
    ] = None,
    episodes: Annotated[int, typer.Option(help="Rollouts.")] = 50,
    stochastic: Annotated[bool, typer.Option(help="Sample actions instead of the mode.")] = False,
    random: Annotated[bool, typer.Option("--random", help="Uniform random actions.")] = False,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    results: ResultsOpt = Path("results"),
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the record.")] = None,
    backend: BackendOpt = "gymnasium",
) -> None:
    """Score a saved policy (or the uniform-random policy) on TASK by its true return."""
    t = get_task(task)
    _positive("--episodes", episodes)
    if random and policy is not None:
        raise ImitateError("--random and --policy exclude each other")
    import torch

    from imitate.expert import evaluation, load_policy
    from imitate.rollout import evaluate
    from imitate.runs import provenance, write_json
    from imitate.samplers import make_sampler

    torch.set_num_threads(1)
    sampler = make_sampler(t, backend=backend)
    if random:
        actor, what = sampler.random_actor(), "random"
    else:
        path = policy or results / "experts" / task / "policy.pt"
        pol, _ = load_policy(path, t)
        actor, what = pol.actor(deterministic=not stochastic), str(path)
    ev = evaluate(sampler, actor, episodes, seed)
    record = evaluation(ev.returns, ev.lengths, policy=what, stochastic=stochastic, seed=seed,
                        backend=backend)  # fmt: skip
    if json_out is not None:
        write_json(json_out, {**record, "task": task, **provenance()})
    typer.echo(json.dumps({k: record[k] for k in ("policy", "mean", "std", "episodes")}))


@app.command("sample-data")
@clean_errors
def sample_data_cmd(
    task: Annotated[str, typer.Argument(help="Task name.")],
    trajectories: Annotated[
        int | None, typer.Option(help="Trajectories to sample (default: the paper's count).")
    ] = None,
    expert: Annotated[Path | None, typer.Option(help="Expert policy file.")] = None,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    results: ResultsOpt = Path("results"),
    show: Annotated[
        bool, typer.Option("--show", help="Only print pairs per dataset size (existing dataset).")
    ] = False,
    force: Annotated[
        bool, typer.Option(help="Resample even if a matching dataset exists.")
    ] = False,
    backend: BackendOpt = "gymnasium",
    order: Annotated[
        str,
        typer.Option(
            help="finish: the paper's n + W - 1 trajectories in finishing order; "
            "start: exactly n, trajectory i the i-th started (unbiased)."
        ),
    ] = "finish",
    workers: Annotated[
        int | None,
        typer.Option(help="W, rollouts at once (default: the task's, 7 classic, 4 MuJoCo)."),
    ] = None,
) -> None:
    """Sample TASK's expert dataset (stochastic expert) and the Table 1 figures."""
    t = get_task(task)
    _positive("--trajectories", trajectories)
    from imitate.demos import data_dir, load_dataset, sample_data, subsample

    if not show:
        _positive("--workers", workers)
        meta = sample_data(t, results, trajectories, expert, seed, force, backend, order, workers)
        typer.echo(
            f"{task}: {meta.get('stored', meta['trajectories'])} trajectories "
            f"({meta['trajectories']} requested, order {meta.get('sampling', {}).get('order')}), "
            f"{meta['pairs']} pairs, expert return "
            f"{meta['return_mean']:.2f} +/- {meta['return_std']:.2f} -> {data_dir(results, task)}"
        )
    data = load_dataset(data_dir(results, task) / "demos.npz", t)
    typer.echo(f"dataset size -> (s, a) pairs after subsampling every {t.subsample_every}:")
    typer.echo(f"{'trajectories':>12} {'ours':>6} {'paper':>6}")
    for k, paper in zip(t.dataset_sizes, t.paper_pairs, strict=True):
        ours = (
            str(len(subsample(data, k, t.subsample_every).obs)) if k <= len(data.lengths) else "-"
        )
        typer.echo(f"{k:>12} {ours:>6} {paper:>6}")


@app.command("run")
@clean_errors
def run_cmd(
    algo: Annotated[
        str, typer.Argument(help="bc, fem, gtal, gail, an installed plug-in, or MODULE:CLASS.")
    ],
    task: Annotated[str, typer.Argument(help="Task name.")],
    trajectories: Annotated[int, typer.Option(help="Dataset size k (expert trajectories).")],
    seed: Annotated[int, typer.Option(help="Run seed.")] = 0,
    iterations: Annotated[
        int | None, typer.Option(help="TRPO iterations (BC: minibatch steps); default Table 2.")
    ] = None,
    batch_size: Annotated[int | None, typer.Option(help="Pairs per TRPO iteration.")] = None,
    causal_entropy: Annotated[float, typer.Option(help="Causal-entropy weight lambda.")] = 0.0,
    results: ResultsOpt = Path("results"),
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="TRPO override KEY=VALUE.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Start over, discarding any checkpoint.")] = False,
    backend: BackendOpt = "gymnasium",
    tensorboard: TensorBoardOpt = None,
) -> None:
    """Run one imitation run of ALGO on TASK's expert dataset (resumes if interrupted)."""
    t = get_task(task)
    _positive("--iterations", iterations)
    _positive("--batch-size", batch_size)
    from imitate.imitation import run, run_dir

    record = run(t, algo, trajectories, seed, results, iterations, batch_size, causal_entropy,
                 set_ or [], force, backend=backend, tensorboard=tensorboard)  # fmt: skip
    from imitate.algorithms import resolve

    out = run_dir(results, task, resolve(algo).name, trajectories, seed, causal_entropy)
    typer.echo(
        f"{algo} {task} k={trajectories} seed={seed}: {record['mean']:.2f} +/- {record['std']:.2f}"
        f" over {record['episodes']} deterministic rollouts -> {out}"
    )


@app.command("run-all")
@clean_errors
def run_all_cmd(
    tasks: Annotated[
        str, typer.Option(help="Tasks or groups (classic, reacher, mujoco, all), comma-separated.")
    ] = "cartpole",
    algos: Annotated[
        str, typer.Option(help="Algorithms, comma-separated (built in, plug-ins, MODULE:CLASS).")
    ] = "bc,fem,gtal,gail",
    preset: Annotated[
        str, typer.Option(help="paper, quick (paper budget, 1 run at the end sizes) or smoke.")
    ] = "quick",
    seeds: Annotated[int | None, typer.Option(help="Runs per cell (default: preset's).")] = None,
    jobs: Annotated[int | None, typer.Option(help="Parallel workers (default: cores).")] = None,
    executor: Annotated[str, typer.Option(help="local or ray.")] = "local",
    ray_address: Annotated[
        str | None, typer.Option(help="Ray cluster address (auto: join a running one).")
    ] = None,
    dry_run: Annotated[bool, typer.Option(help="Only print the grid and what is left.")] = False,
    results: ResultsOpt = Path("results"),
    force: Annotated[bool, typer.Option(help="Redo finished runs.")] = False,
    backend: BackendOpt = "gymnasium",
    until: Annotated[
        str | None,
        typer.Option(
            help="HH:MM (local, next occurrence) or an ISO time: start no run that "
            "would end later, and stop runs in flight then, keeping checkpoints."
        ),
    ] = None,
    tensorboard: TensorBoardOpt = None,
    interleave: Annotated[
        bool,
        typer.Option(
            help="Every task's smallest and largest sizes first, task by task, "
            "instead of one task's whole block after another."
        ),
    ] = False,
) -> None:
    """Run the whole pipeline: missing experts, datasets, then every run of the grid."""
    import os

    from imitate import sweep

    task_list = sweep.resolve_tasks(tasks)
    algo_list = [a.strip() for a in algos.split(",") if a.strip()]
    sweep.grid(task_list, algo_list, preset, seeds, backend)  # validates before anything runs
    _positive("--jobs", jobs)
    if executor not in ("local", "ray"):
        raise ImitateError(f"unknown executor {executor!r}; choose local or ray")
    stop_at = _parse_until(until) if until is not None else None
    if dry_run:
        rows = sweep.dry_run(task_list, algo_list, preset, results, seeds, backend)
        typer.echo(f"{'task':12} {'algo':14} {'done':>5} {'stale':>6} {'pending':>8} "
                   f"{'failed':>7} {'env steps left':>15}  why stale")  # fmt: skip
        for r in rows:
            typer.echo(f"{r['task']:12} {r['algo']:14} {r['done']:5} {r['stale']:6} "
                       f"{r['pending']:8} {r['failed']:7} {r['env_steps_left']:15,}  "
                       f"{r['why_stale']}".rstrip())  # fmt: skip
        typer.echo(f"total: {sum(r['done'] for r in rows)} done, "
                   f"{sum(r['stale'] for r in rows)} stale (rerun), "
                   f"{sum(r['pending'] for r in rows)} pending, "
                   f"{sum(r['failed'] for r in rows)} failed; "
                   f"env steps left: {sum(r['env_steps_left'] for r in rows):,}")  # fmt: skip
        return
    run_jobs = jobs or os.cpu_count() or 1
    ex = sweep.local_executor(run_jobs) if executor == "local" else sweep.ray_executor(ray_address)
    t0 = time.monotonic()
    counts = sweep.sweep(task_list, algo_list, preset, results, ex, seeds, force, typer.echo,
                         backend, {"jobs": run_jobs, "executor": executor, "until": until},
                         stop_at, tensorboard, interleave)  # fmt: skip
    from imitate.report import paper_cells, write_report

    paper = {(p.task, p.trajectories, p.algo, float(p.causal_entropy)): p
             for p in paper_cells().itertuples()}  # fmt: skip
    typer.echo(f"{'task':12} {'k':>4} {'algo':12} {'runs':>4} {'ours':>18} {'paper':>18} "
               f"{'band':>9}  in band")  # fmt: skip
    for r in sweep.summary(task_list, algo_list, preset, results, seeds, backend):
        algo = r["algo"] + (f" l={r['causal_entropy']:g}" if r["causal_entropy"] else "")
        ours = "not run" if r["mean"] is None else f"{r['mean']:.2f} +/- {r['std']:.2f}"
        p = paper.get((r["task"], r["trajectories"], r["algo"], float(r["causal_entropy"])))
        theirs = "-" if p is None else f"{p.mean:.2f} +/- {p.std:.2f}"
        band = "" if p is None else f"+/- {p.band:.1f}"
        inside = ("" if p is None or r["mean"] is None
                  else "yes" if abs(r["mean"] - p.mean) <= p.band else "NO")  # fmt: skip
        typer.echo(f"{r['task']:12} {r['trajectories']:4} {algo:12} {r['runs']:4} {ours:>18} "
                   f"{theirs:>18} {band:>9}  {inside}")  # fmt: skip
    suffix = "" if preset == "paper" else f"-{preset}"
    info = write_report(results, results / f"report{suffix}", f"runs{suffix}")
    typer.echo(f"sweep finished in {time.monotonic() - t0:.0f}s: {counts['done']} ran, "
               f"{counts['skipped']} already done, {counts['failed']} failed, "
               f"{counts['locked']} left to another sweep")  # fmt: skip
    if counts["stopped"] or counts["deferred"]:
        typer.echo(f"--until: {counts['stopped']} runs stopped with their checkpoints, "
                   f"{counts['deferred']} not started. Commit them (git add -A {results} && "
                   "git commit) and rerun this command to resume, on any machine.")  # fmt: skip
    typer.echo(f"report of {info['runs']} runs, with the paper's numbers beside ours: "
               f"{info['out']}/README.md")  # fmt: skip
    if counts["failed"]:
        raise ImitateError(f"{counts['failed']} jobs failed (see failed.json); rerun to retry")


@app.command("export-data")
@clean_errors
def export_data_cmd(
    task: Annotated[str, typer.Argument(help="Task name.")],
    minari: Annotated[bool, typer.Option("--minari", help="Write a local Minari dataset.")] = False,
    dataset_id: Annotated[
        str | None, typer.Option(help="Minari dataset id (default imitate/TASK/expert-v0).")
    ] = None,
    results: ResultsOpt = Path("results"),
    force: Annotated[bool, typer.Option(help="Replace an existing Minari dataset.")] = False,
) -> None:
    """Export TASK's expert dataset (full episodes, reference scores) as a Minari dataset."""
    t = get_task(task)
    if not minari:
        raise ImitateError("choose a format: --minari")
    from imitate.minari_io import export_minari

    out = export_minari(t, results, dataset_id, force)
    typer.echo(f"{task}: Minari dataset {out['id']}: {out['episodes']} episodes, "
               f"{out['steps']} steps; minari.load_dataset({out['id']!r}) reads it")  # fmt: skip


@app.command("import-data")
@clean_errors
def import_data_cmd(
    task: Annotated[str, typer.Argument(help="Task name.")],
    minari: Annotated[str, typer.Option("--minari", help="Local Minari dataset id to import.")],
    results: ResultsOpt = Path("results"),
    force: Annotated[bool, typer.Option(help="Replace an existing dataset.")] = False,
) -> None:
    """Import a local Minari dataset of TASK's env as results/data/TASK (same contract)."""
    t = get_task(task)
    from imitate.minari_io import import_minari

    meta = import_minari(t, results, minari, force)
    typer.echo(f"{task}: imported {minari}: {meta['trajectories']} trajectories, "
               f"{meta['pairs']} pairs, return {meta['return_mean']:.2f} -> "
               f"{results / 'data' / task}")  # fmt: skip


@app.command("in-flight")
@clean_errors
def in_flight_cmd(results: ResultsOpt = Path("results")) -> None:
    """Print the checkpoint of every unfinished imitation run, one path a line.

    Run checkpoints are git-ignored (a finished run deletes its own); before a session stops,
    ``git add -f $(imitate in-flight)`` commits those of runs in flight, so that the next
    session's ``run-all`` resumes them bit-identically.
    """
    for ckpt in sorted(results.glob("runs*/*/*/*/*/checkpoint.pt")):
        if not (ckpt.parent / "eval.json").exists():
            typer.echo(str(ckpt))


@app.command("report")
@clean_errors
def report_cmd(
    results: ResultsOpt = Path("results"),
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default results/report).")
    ] = None,
    runs: Annotated[str, typer.Option(help="Runs folder under --results (runs, runs-quick).")] = (
        "runs"
    ),
) -> None:
    """Write Tables 1-3 (Markdown, CSV, LaTeX), Figure 1 and learning curves beside the paper's."""
    from imitate.report import write_report

    if not results.is_dir():
        raise ImitateError(f"results directory {results} does not exist")
    info = write_report(results, out, runs)
    for p in info["problems"]:
        typer.echo(p, err=True)
    typer.echo(f"report of {info['runs']} runs ({info['cells']} Table 3 cells) -> {info['out']}")
