"""The ``run``, ``run-all``, ``in-flight`` and ``report`` commands (registered by ``cli``)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from imitate.cli.options import (
    BackendOpt,
    BatchOpt,
    CausalEntropyOpt,
    ExpertsOpt,
    RestartOpt,
    ResultsOpt,
    SetOpt,
    TaskArg,
    TensorBoardOpt,
    TrajectoriesOpt,
    clean_errors,
    describe_until,
    expert_recipe,
    expert_results,
    non_negative,
    parse_sizes,
    parse_until,
    positive,
    results_dir,
    task_with_budget,
)
from imitate.store.runs import ImitateError


@clean_errors
def run_cmd(
    algo: Annotated[
        str,
        typer.Argument(
            help="bc, fem, gtal, gail, an installed plug-in, or MODULE:CLASS.", metavar="ALGO"
        ),
    ],
    task: TaskArg,
    trajectories: TrajectoriesOpt,
    seed: Annotated[int, typer.Option(help="Run seed.", metavar="N")] = 0,
    iterations: Annotated[
        int | None,
        typer.Option(help="TRPO iterations (BC: minibatch steps); default Table 2.", metavar="N"),
    ] = None,
    batch_size: BatchOpt = None,
    causal_entropy: CausalEntropyOpt = 0.0,
    results: ResultsOpt = Path("results"),
    set_: SetOpt = None,
    force: RestartOpt = False,
    backend: BackendOpt = "gymnasium",
    tensorboard: TensorBoardOpt = None,
    experts: ExpertsOpt = "ours",
) -> None:
    """Run one imitation run of ALGO on TASK's expert dataset (resumes if interrupted).

    Example: ``imitate run gail hopper --trajectories 4 --seed 1``
    """
    t = task_with_budget(task, iterations, batch_size)
    task = t.name  # the registry's spelling (HalfCheetah -> halfcheetah)
    non_negative("--seed", seed)
    results = expert_results(results, experts)
    from imitate.stages.imitation import run, run_dir

    record = run(t, algo, trajectories, seed, results, iterations, batch_size, causal_entropy,
                 set_ or [], force, backend=backend, tensorboard=tensorboard)  # fmt: skip
    from imitate.registry.algorithms import resolve

    out = run_dir(results, task, resolve(algo).name, trajectories, seed, causal_entropy)
    typer.echo(
        f"{algo} {task} k={trajectories} seed={seed}: {record['mean']:.2f} +/- {record['std']:.2f}"
        f" over {record['episodes']} deterministic rollouts -> {out}"
    )


@clean_errors
def run_all_cmd(
    tasks: Annotated[
        str,
        typer.Option(
            help="Tasks or groups (classic, reacher, mujoco, all), comma-separated.", metavar="LIST"
        ),
    ] = "cartpole",
    algos: Annotated[
        str,
        typer.Option(
            help="Algorithms, comma-separated (built in, plug-ins, MODULE:CLASS).", metavar="LIST"
        ),
    ] = "bc,fem,gtal,gail",
    preset: Annotated[
        str,
        typer.Option(
            help="paper, quick (paper budget, 1 run at the end sizes) or smoke.",
            metavar="paper|quick|smoke",
        ),
    ] = "quick",
    seeds: Annotated[
        int | None, typer.Option(help="Runs per cell (default: preset's).", metavar="N")
    ] = None,
    sizes: Annotated[
        str | None,
        typer.Option(
            help="Only these dataset sizes, comma-separated (default: the preset's).",
            metavar="4,25",
        ),
    ] = None,
    jobs: Annotated[
        int | None, typer.Option(help="Parallel workers (default: cores).", metavar="N")
    ] = None,
    executor: Annotated[str, typer.Option(help="local or ray.", metavar="local|ray")] = "local",
    ray_address: Annotated[
        str | None,
        typer.Option(help="Ray cluster address (auto: join a running one).", metavar="ADDR"),
    ] = None,
    dry_run: Annotated[
        bool, typer.Option(help="Only print the grid and what is left.", metavar="")
    ] = False,
    results: ResultsOpt = Path("results"),
    force: Annotated[bool, typer.Option(help="Redo finished runs.", metavar="")] = False,
    backend: BackendOpt = "gymnasium",
    until: Annotated[
        str | None,
        typer.Option(
            help="HH:MM (local, next occurrence) or an ISO time: start no run that "
            "would end later, and stop runs in flight then, keeping checkpoints.",
            metavar="HH:MM",
        ),
    ] = None,
    fill: Annotated[
        bool,
        typer.Option(
            help="With --until: start runs until then even if they cannot finish; they "
            "stop at --until with their checkpoints, so no core idles before it.",
            metavar="",
        ),
    ] = False,
    tensorboard: TensorBoardOpt = None,
    interleave: Annotated[
        bool,
        typer.Option(
            help="Every task's smallest and largest sizes first, task by task, "
            "instead of one task's whole block after another.",
            metavar="",
        ),
    ] = False,
    report: Annotated[
        bool,
        typer.Option(
            help="Write the report when the sweep ends. --no-report where several run-all "
            "processes share one results directory: run `imitate report` once after.",
            metavar="",
        ),
    ] = True,
    experts: ExpertsOpt = "ours",
) -> None:
    """Run the whole pipeline: missing experts, datasets, then every run of the grid.

    Example: ``imitate run-all --tasks mujoco --preset paper --until 18:00 --fill``
    """
    import os

    from imitate.sweep import run_all as sweep

    base, results = results, expert_results(results, experts)
    recipe = expert_recipe(experts)
    pace = base if results != base else None  # another source's runs cost what ours do

    task_list = sweep.resolve_tasks(tasks)
    if recipe:
        from imitate.registry.authors import paper_recipe

        for name in task_list:
            paper_recipe(name)  # every task has one, or nothing starts
    algo_list = [a.strip() for a in algos.split(",") if a.strip()]
    if not algo_list:
        raise ImitateError("no algorithms given")
    size_list = parse_sizes(sizes) if sizes is not None else None
    jobs_grid = sweep.grid(task_list, algo_list, preset, seeds, backend, size_list)  # validates
    positive("--jobs", jobs)
    if executor not in ("local", "ray"):
        raise ImitateError(f"unknown executor {executor!r}; choose local or ray")
    stop_at = parse_until(until) if until is not None else None
    if fill and stop_at is None:
        raise ImitateError("--fill needs --until (the time at which the started runs stop)")
    if stop_at is not None:
        typer.echo(describe_until(stop_at))
    if report:
        from imitate.report.aggregate import reps

        reps()  # a bad $IMITATE_BOOTSTRAP_REPS is refused before the sweep, not after it
    if dry_run:
        rows = sweep.dry_run(jobs_grid, results, preset, recipe, pace)
        typer.echo(f"{'task':12} {'algo':14} {'done':>5} {'stale':>6} {'pending':>8} {'failed':>7} "
                   f"{'env steps left':>15} {'core-h left':>11}  why stale")  # fmt: skip
        for r in rows:
            typer.echo(f"{r['task']:12} {r['algo']:14} {r['done']:5} {r['stale']:6} "
                       f"{r['pending']:8} {r['failed']:7} {r['env_steps_left']:15,} "
                       f"{_core_hours(r['core_h_left'], r['unestimated']):>11}  "
                       f"{r['why_stale']}".rstrip())  # fmt: skip
        unestimated = sum(r["unestimated"] for r in rows)
        typer.echo(f"total: {sum(r['done'] for r in rows)} done, "
                   f"{sum(r['stale'] for r in rows)} stale (rerun), "
                   f"{sum(r['pending'] for r in rows)} pending, "
                   f"{sum(r['failed'] for r in rows)} failed; "
                   f"env steps left: {sum(r['env_steps_left'] for r in rows):,}; "
                   f"core-hours left at the pace measured here: "
                   f"{_core_hours(sum(r['core_h_left'] for r in rows), unestimated)}"
                   + (f" ({unestimated} job{'s' * (unestimated != 1)} with nothing measured "
                      "to go by)"
                      if unestimated else ""))  # fmt: skip
        side = jobs or os.cpu_count() or 1
        hours = sum(r["core_h_left"] for r in rows)
        typer.echo(f"at {side} run{'s' * (side != 1)} side by side on this machine: about "
                   f"{hours / side:.1f} hours of wall time")  # fmt: skip
        return
    if experts.lower() == "authors":  # their experts are imported, never trained
        from imitate.registry.tasks import get_task
        from imitate.stages.authors import authors_expert, import_expert

        for name in task_list:
            authors_expert(get_task(name))  # every task has one, or nothing starts
        for name in task_list:
            import_expert(get_task(name), base)
    run_jobs = jobs or os.cpu_count() or 1
    ex = sweep.local_executor(run_jobs) if executor == "local" else sweep.ray_executor(ray_address)
    t0 = time.monotonic()
    counts = sweep.sweep(task_list, algo_list, preset, results, ex, seeds, force, typer.echo,
                         backend, {"jobs": run_jobs, "executor": executor, "until": until,
                                   "fill": fill},
                         stop_at, tensorboard, interleave, fill, size_list,
                         recipe, pace)  # fmt: skip
    from imitate.report.writer import paper_cells, write_report

    paper = {(p.task, p.trajectories, p.algo, float(p.causal_entropy)): p
             for p in paper_cells().itertuples()}  # fmt: skip
    typer.echo(f"{'task':12} {'k':>4} {'algo':12} {'runs':>4} {'ours':>18} {'paper':>18} "
               f"{'band':>9}  in band")  # fmt: skip
    for r in sweep.summary(jobs_grid, results):
        algo = r["algo"] + (f" l={r['causal_entropy']:g}" if r["causal_entropy"] else "")
        ours = "not run" if r["mean"] is None else f"{r['mean']:.2f} +/- {r['std']:.2f}"
        p = paper.get((r["task"], r["trajectories"], r["algo"], float(r["causal_entropy"])))
        theirs = "-" if p is None else f"{p.mean:.2f} +/- {p.std:.2f}"
        band = "" if p is None else f"+/- {p.band:.1f}"
        inside = ("" if p is None or r["mean"] is None
                  else "yes" if abs(r["mean"] - p.mean) <= p.band else "NO")  # fmt: skip
        typer.echo(f"{r['task']:12} {r['trajectories']:4} {algo:12} {r['runs']:4} {ours:>18} "
                   f"{theirs:>18} {band:>9}  {inside}")  # fmt: skip
    root = sweep.get_preset(preset).root  # runs, runs-quick, ...
    # A sweep stopped at --until by a kill mid-report leaves a half-written report; with
    # --no-report, parallel sweeps leave results/report alone and it is written once, after.
    out = results / root.replace("runs", "report", 1)
    info = write_report(results, out, root) if report else None
    typer.echo(f"sweep finished in {time.monotonic() - t0:.0f}s: {counts['done']} ran, "
               f"{counts['skipped']} already done, {counts['failed']} failed, "
               f"{counts['locked']} left to another sweep")  # fmt: skip
    if counts["stopped"] or counts["deferred"]:
        typer.echo(f"--until: {counts['stopped']} runs stopped with their checkpoints, "
                   f"{counts['deferred']} not started. Commit the checkpoints (git add -f "
                   f"$(imitate in-flight --results {results}) && git add -A {results} && git "
                   "commit) and rerun this command to resume, on any machine.")  # fmt: skip
    if info is not None:
        typer.echo(f"report of {info['runs']} runs, with the paper's numbers beside ours: "
                   f"{info['out']}/README.md")  # fmt: skip
    else:
        flags = "" if root == "runs" else f" --runs {root} --out {out}"
        typer.echo(f"--no-report: {out} not written; `imitate report --results {results}"
                   f"{flags}` writes it")  # fmt: skip
    if counts["failed"]:
        raise ImitateError(f"{counts['failed']} jobs failed (see failed.json); rerun to retry")


def _core_hours(hours: float, unestimated: int) -> str:
    """Estimated core-hours as printed: "+" where some jobs had no estimate, "-" for none left."""
    if unestimated and not hours:
        return "?"
    return f"{hours:.1f}" + ("+" if unestimated else "") if hours or unestimated else "-"


@clean_errors
def in_flight_cmd(
    results: ResultsOpt = Path("results"),
    progress: Annotated[bool, typer.Option(
        "--progress", help="Instead: how far each run has come, a table per source.",
        metavar="")] = False,
) -> None:  # fmt: skip
    """Print the checkpoint of every unfinished imitation run, one path a line.

    Run checkpoints are git-ignored (a finished run deletes its own); before a machine stops,
    ``git add -f $(imitate in-flight)`` commits those of runs in flight, so that the next
    ``run-all`` resumes them bit-identically.  The runs of the other expert sources
    (``RESULTS/authors``, ``RESULTS/paper-recipe``) are listed too.  ``--progress``: the
    report's in-flight table instead (iterations done, last score, time left at the latest
    pace, the revisions that ran it).

    Example: ``git add -f $(imitate in-flight)``
    """
    from imitate.registry.authors import EXPERT_SOURCES
    from imitate.store.runs import unfinished_checkpoints

    results_dir(results)
    for root in dict.fromkeys(expert_results(results, source) for source in EXPERT_SOURCES):
        if progress:
            from imitate.report.accounting import in_flight_table
            from imitate.report.tables import markdown_table

            table = in_flight_table(root, "runs*")
            if len(table):
                typer.echo(f"{root}:\n{markdown_table(table)}\n")
            continue
        for ckpt in unfinished_checkpoints(root):
            typer.echo(str(ckpt))
