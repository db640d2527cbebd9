"""What every ``imitate`` command shares: option types and the one-line error handling."""

from __future__ import annotations

import functools
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from imitate.registry.tasks import Task, UnknownTaskError, get_task
from imitate.store.runs import ImitateError

F = TypeVar("F", bound=Callable[..., Any])


def _no_type(ctx: Any) -> None:
    return None


def _readable(params: list[Any]) -> list[Any]:
    """Drop the Python type typer prints beside an argument's name and ``--help``.

    An argument's help row then reads ``TASK`` instead of ``TASK <str>``, and ``--help``'s
    ``-h`` instead of ``-h <bool>``: the names and help say what a value is.  Options name
    their values through ``metavar``.
    """
    for p in params:
        if p.param_type_name == "argument" or p.name == "help":
            p.display_type_rich = _no_type  # the help panels' type column (typer >= 0.16)
    return params


class _Readable:
    """``get_params`` without Python types, for a typer command or group (see ``_readable``)."""

    def get_params(self, ctx: Any) -> list[Any]:
        """The parameters, with the help option last, as click's."""
        return _readable(super().get_params(ctx))  # type: ignore[misc]


class ReadableCommand(_Readable, typer.core.TyperCommand):
    """A typer command whose help shows no Python types."""


class ReadableGroup(_Readable, typer.core.TyperGroup):
    """The ``imitate`` group, its help without Python types."""


ResultsOpt = Annotated[Path, typer.Option("--results", help="Results directory.", metavar="DIR")]


ExpertsOpt = Annotated[
    str,
    typer.Option(
        "--experts",
        help="Expert source: ours (results/), authors (the paper's own experts, imported "
        "into results/authors/ with its datasets and runs) or paper-recipe (ours trained at "
        "the authors' expert settings, results/paper-recipe/).",
        metavar="ours|authors|paper-recipe",
    ),
]


def expert_results(results: Path, experts: str) -> Path:
    """The results tree of ``--experts``: ``results`` for ours, ``results/SOURCE`` otherwise."""
    from imitate.registry.authors import source_results

    return source_results(results, experts.lower())


def expert_recipe(experts: str) -> str:
    """The recipe a source trains its experts with: ``paper`` for paper-recipe, else none."""
    return "paper" if experts.lower() == "paper-recipe" else ""


def task_and_results(task: str, seed: int, results: Path, experts: str) -> tuple[Task, Path]:
    """The registry's task, a checked ``--seed``, and the ``--experts`` source's results tree."""
    t = get_task(task)
    non_negative("--seed", seed)
    return t, expert_results(results, experts)


BackendOpt = Annotated[
    str,
    typer.Option(
        "--backend",
        help="Simulator: gymnasium, or envpool (optional extra).",
        metavar="gymnasium|envpool",
    ),
]


def fail(msg: str) -> None:
    """Print ``error: MSG`` on stderr and exit with status 1."""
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
            fail(str(e.args[0]))
        except (ImitateError, ValueError) as e:
            fail(str(e))
        except OSError as e:  # a file system problem: say which file, not a traceback
            fail(f"{e.strerror or e}: {e.filename}" if e.filename else str(e))
        except KeyboardInterrupt:
            typer.echo("interrupted; rerun the same command to resume", err=True)
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def parse_until(text: str) -> float:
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
    except ValueError:
        raise ImitateError(f"--until must be HH:MM or an ISO date and time, got {text!r}") from None
    if when.timestamp() <= time.time():
        raise ImitateError(f"--until {text} is in the past; give a later date and time")
    return when.timestamp()


def describe_until(stop_at: float, now: float | None = None) -> str:
    """One line saying when ``--until`` falls, with its day and the time left.

    An HH:MM that has already passed means tomorrow; naming the day shows it at once.
    """
    import datetime as dt

    now_dt = dt.datetime.fromtimestamp(time.time() if now is None else now)
    when = dt.datetime.fromtimestamp(stop_at)
    days = (when.date() - now_dt.date()).days
    day = {0: "today", 1: "tomorrow"}.get(days, f"in {days} days")
    left = max(0, int(stop_at - now_dt.timestamp()))
    return (f"--until {when:%Y-%m-%d %H:%M} ({day}, {left // 3600}h{left % 3600 // 60:02d}m "
            "from now)")  # fmt: skip


TensorBoardOpt = Annotated[
    Path | None,
    typer.Option(
        help="Also write progress.csv's scalars as TensorBoard events under DIR, one "
        "directory per run named like its results path (imitate[tensorboard]).",
        metavar="DIR",
    ),
]


def positive(name: str, value: int | None) -> None:
    """Refuse a count that is given and not positive."""
    if value is not None and value <= 0:
        raise ImitateError(f"{name} must be positive, got {value}")


def results_dir(results: Path, hint: str = "") -> None:
    """Refuse a ``--results`` that is a file or missing (a mistyped one would list nothing)."""
    if not results.is_dir():
        what = "is not a directory" if results.exists() else "does not exist"
        raise ImitateError(f"results directory {results} {what}{hint}")


def non_negative(name: str, value: int) -> None:
    """Refuse a seed below 0 (numpy's generators take none, and ``seed--1`` is no run dir)."""
    if value < 0:
        raise ImitateError(f"{name} must be >= 0, got {value}")


def parse_sizes(text: str, name: str = "--sizes") -> list[int]:
    """``--sizes 4,25``: positive dataset sizes (trajectories), comma-separated."""
    out = []
    for part in (x.strip() for x in text.split(",")):
        if not part:
            continue
        try:
            k = int(part)
        except ValueError:
            raise ImitateError(f"{name}: {part!r} is not a number of trajectories") from None
        positive(name, k)
        out.append(k)
    if not out:
        raise ImitateError(f"{name} names no dataset size")
    return out


def task_with_budget(task: str, iterations: int | None, batch_size: int | None) -> Task:
    """``train-expert`` and ``run``: the task, and ``--iterations`` / ``--batch-size`` checked."""
    t = get_task(task)
    positive("--iterations", iterations)
    positive("--batch-size", batch_size)
    return t


TaskArg = Annotated[str, typer.Argument(help="Task name (see `imitate tasks`).", metavar="TASK")]
SeedOpt = Annotated[int, typer.Option(help="Random seed.", metavar="S")]
TrajectoriesOpt = Annotated[
    int | None, typer.Option(help="Dataset size k (expert trajectories).", metavar="N")
]
CausalEntropyOpt = Annotated[float, typer.Option(help="Causal-entropy weight lambda.", metavar="X")]
BatchOpt = Annotated[int | None, typer.Option(help="Pairs per TRPO iteration.", metavar="N")]
SetOpt = Annotated[
    list[str] | None, typer.Option("--set", help="TRPO override KEY=VALUE.", metavar="KEY=VALUE")
]
RestartOpt = Annotated[
    bool, typer.Option("--force", help="Start over, discarding any checkpoint.", metavar="")
]
