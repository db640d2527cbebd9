"""The commands on results: ``report`` (Tables 1-3, figures, the verdict) and ``diagnose``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imitate.cli.options import (
    CausalEntropyOpt,
    ExpertsOpt,
    ResultsOpt,
    TrajectoriesOpt,
    clean_errors,
    expert_results,
    positive,
    results_dir,
)
from imitate.store.runs import ImitateError


@clean_errors
def diagnose_cmd(
    algo: Annotated[
        str | None, typer.Argument(help="bc, fem, gtal, gail or a plug-in's name.", metavar="ALGO")
    ] = None,
    task: Annotated[
        str | None, typer.Argument(help="Task name (see `imitate tasks`).", metavar="TASK")
    ] = None,
    trajectories: TrajectoriesOpt = None,
    causal_entropy: CausalEntropyOpt = 0.0,
    all_cells: Annotated[
        bool,
        typer.Option(
            "--all", help="Every Table 3 cell outside the band, into one file (--out).", metavar=""
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            help="With --all: the file to write (default RESULTS/report/diagnoses.md).",
            metavar="PATH",
        ),
    ] = None,
    results: ResultsOpt = Path("results"),
    experts: ExpertsOpt = "ours",
) -> None:
    """What one Table 3 cell's runs did, beside the paper: for a cell outside the band.

    ``--all`` writes the diagnosis of every cell outside the band to one Markdown file.

    Example: ``imitate diagnose gail walker --trajectories 4``
    """
    from imitate.registry.algorithms import UnknownAlgorithm, resolve
    from imitate.registry.tasks import get_task
    from imitate.report.diagnose import diagnose, diagnose_all
    from imitate.store.runs import atomic_write_bytes

    results = expert_results(results, experts)
    if all_cells:
        if algo is not None or task is not None or trajectories is not None:
            raise ImitateError("--all diagnoses every cell outside the band: give it no ALGO, "
                               "TASK or --trajectories")  # fmt: skip
        if not (results / "runs").is_dir():
            raise ImitateError(f"no runs under {results / 'runs'}")
        text, n = diagnose_all(results)
        path = out or results / "report" / "diagnoses.md"
        if path.is_dir():
            raise ImitateError(f"--out {path} is a directory; give a file name")
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, text.encode())
        typer.echo(f"{n} cell{'s' * (n != 1)} outside the paper's band, diagnosed: {path}")
        return
    if out is not None:
        raise ImitateError("--out goes with --all (one cell's diagnosis is printed)")
    if algo is None or task is None or trajectories is None:
        raise ImitateError("give ALGO TASK --trajectories K (one cell), or --all")
    positive("--trajectories", trajectories)
    try:
        name = resolve(algo).name
    except UnknownAlgorithm as e:
        raise ImitateError(str(e)) from None
    typer.echo(diagnose(results, get_task(task), name, trajectories, causal_entropy))


@clean_errors
def report_cmd(
    results: ResultsOpt = Path("results"),
    out: Annotated[
        Path | None, typer.Option(help="Output directory (default results/report).", metavar="PATH")
    ] = None,
    runs: Annotated[
        str,
        typer.Option(
            help="Runs folder under --results (runs, runs-quick).", metavar="runs|runs-quick"
        ),
    ] = ("runs"),
    readme: Annotated[
        Path | None,
        typer.Option(
            help="Also write the verdict table into this README, between its markers.",
            metavar="FILE",
        ),
    ] = None,
) -> None:
    """Write Tables 1-3 (Markdown, CSV, LaTeX), Figure 1 and learning curves beside the paper's.

    Example: ``imitate report --readme README.md``
    """
    from imitate.report.verdict import write_readme_block
    from imitate.report.writer import write_report

    results_dir(results, ": run `imitate run-all` first")
    if not any((results / d).is_dir() for d in ("runs", "experts", "data", runs)):
        raise ImitateError(
            f"{results} holds no experts, datasets or runs yet: run `imitate run-all` first"
        )
    if readme is not None and not readme.is_file():
        raise ImitateError(f"--readme {readme}: no such file")
    info = write_report(results, out, runs)
    if readme is not None:
        page = f"{info['out']}/README.md"
        link = f"Full tables, figures and diagnoses: [{page}]({page})."
        write_readme_block(readme, f"{info['verdict']}\n\n{link}")
    for p in info["problems"]:
        typer.echo(p, err=True)
    typer.echo(f"report of {info['runs']} runs ({info['cells']} Table 3 cells) -> {info['out']}")
