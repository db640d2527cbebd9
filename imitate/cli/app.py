"""The ``imitate`` command line: parse, call a stage, print.  No logic lives here.

Stage modules are imported inside the commands so that ``imitate --help`` and ``imitate tasks``
stay fast.  Every expected failure (bad input, missing or corrupt files) is an ``ImitateError``
or ``ValueError`` and is printed as one line with exit code 1, never a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from imitate.cli.data import (
    components_cmd,
    draws_cmd,
    export_data_cmd,
    import_data_cmd,
    import_expert_cmd,
)
from imitate.cli.options import (
    BackendOpt,
    BatchOpt,
    ExpertsOpt,
    ReadableCommand,
    ReadableGroup,
    RestartOpt,
    ResultsOpt,
    SeedOpt,
    SetOpt,
    TaskArg,
    TensorBoardOpt,
    clean_errors,
    expert_recipe,
    expert_results,
    non_negative,
    positive,
    task_and_results,
    task_with_budget,
)
from imitate.cli.report import diagnose_cmd, report_cmd
from imitate.cli.runs import in_flight_cmd, run_all_cmd, run_cmd
from imitate.registry.tasks import TASKS
from imitate.store.runs import ImitateError

PolicyOpt = Annotated[
    Path | None, typer.Option(help="Policy file (default: TASK's expert).", metavar="FILE")
]

app = typer.Typer(
    cls=ReadableGroup,
    add_completion=False,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Regenerate the experiments of GAIL (Ho & Ermon 2016): experts, data, BC/FEM/GTAL/GAIL.",
)


def _version(value: bool) -> None:
    if value:
        from imitate import __version__

        typer.echo(f"imitate {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version.", metavar=""
        ),
    ] = False,
) -> None:
    """Regenerate the experiments of GAIL (Ho & Ermon 2016): experts, data, BC/FEM/GTAL/GAIL."""


@app.command("tasks", cls=ReadableCommand)
def tasks_cmd() -> None:
    """Print the task registry: the paper's per-task settings and our deviations.

    Example: ``imitate tasks``
    """
    from rich.console import Console
    from rich.table import Table

    table = Table(title="imitate tasks (values from docs/protocol.md and the paper's App. B)")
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


@app.command("train-expert", cls=ReadableCommand)
@clean_errors
def train_expert_cmd(
    task: TaskArg,
    iterations: Annotated[int | None, typer.Option(help="TRPO iterations.", metavar="N")] = None,
    batch_size: BatchOpt = None,
    seed: SeedOpt = 0,
    results: ResultsOpt = Path("results"),
    set_: SetOpt = None,
    force: RestartOpt = False,
    backend: BackendOpt = "gymnasium",
    tensorboard: TensorBoardOpt = None,
    experts: ExpertsOpt = "ours",
) -> None:
    """Train TASK's expert with the paper's TRPO on the true reward (resumes if interrupted).

    ``--experts paper-recipe`` trains it at the authors' expert settings (HalfCheetah, Hopper,
    Walker: 1x50 leaky-ReLU nets on 2000-step episodes) into results/paper-recipe/.

    Example: ``imitate train-expert hopper``
    """
    t = task_with_budget(task, iterations, batch_size)
    task = t.name  # the registry's spelling (HalfCheetah -> halfcheetah)
    non_negative("--seed", seed)
    if experts.lower() == "authors":
        raise ImitateError(
            f"the authors' experts are imported, not trained: `imitate import-expert {task}`"
        )
    results = expert_results(results, experts)
    from imitate.stages.expert import train_expert

    record = train_expert(t, results, seed, iterations, batch_size, set_ or [], force, backend,
                          tensorboard=tensorboard, recipe=expert_recipe(experts))  # fmt: skip
    typer.echo(
        f"{task} expert: {record['mean']:.2f} +/- {record['std']:.2f} over {record['episodes']} "
        f"deterministic rollouts -> {results / 'experts' / task}"
    )


@app.command("evaluate", cls=ReadableCommand)
@clean_errors
def evaluate_cmd(
    task: TaskArg,
    policy: PolicyOpt = None,
    episodes: Annotated[int, typer.Option(help="Rollouts.", metavar="N")] = 50,
    stochastic: Annotated[
        bool, typer.Option(help="Sample actions instead of the mode.", metavar="")
    ] = False,
    random: Annotated[
        bool, typer.Option("--random", help="Uniform random actions.", metavar="")
    ] = False,
    seed: SeedOpt = 0,
    results: ResultsOpt = Path("results"),
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Also write the record.", metavar="FILE")
    ] = None,
    backend: BackendOpt = "gymnasium",
    experts: ExpertsOpt = "ours",
) -> None:
    """Score a saved policy (or the uniform-random policy) on TASK by its true return.

    Example: ``imitate evaluate hopper --episodes 10 --stochastic``
    """
    t, results = task_and_results(task, seed, results, experts)
    task = t.name
    positive("--episodes", episodes)
    if random and policy is not None:
        raise ImitateError("--random and --policy exclude each other")
    import torch

    from imitate.sim.rollout import evaluate
    from imitate.sim.samplers import make_sampler
    from imitate.stages.expert import evaluation, load_policy
    from imitate.store.runs import provenance, write_json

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


@clean_errors
def sample_data_cmd(
    task: TaskArg,
    trajectories: Annotated[
        int | None,
        typer.Option(help="Trajectories to sample (default: the paper's count).", metavar="N"),
    ] = None,
    expert: Annotated[Path | None, typer.Option(help="Expert policy file.", metavar="FILE")] = None,
    seed: SeedOpt = 0,
    results: ResultsOpt = Path("results"),
    show: Annotated[
        bool,
        typer.Option(
            "--show", help="Only print pairs per dataset size (existing dataset).", metavar=""
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option(help="Resample even if a matching dataset exists.", metavar="")
    ] = False,
    backend: BackendOpt = "gymnasium",
    order: Annotated[
        str,
        typer.Option(
            help="finish: the paper's n + W - 1 trajectories in finishing order; "
            "start: exactly n, trajectory i the i-th started (unbiased).",
            metavar="finish|start",
        ),
    ] = "finish",
    workers: Annotated[
        int | None,
        typer.Option(
            help="W, rollouts at once (default: the task's, 7 classic, 4 MuJoCo).", metavar="N"
        ),
    ] = None,
    experts: ExpertsOpt = "ours",
) -> None:
    """Sample TASK's expert dataset (stochastic expert) and the Table 1 figures.

    Example: ``imitate sample-data hopper --show``
    """
    t, results = task_and_results(task, seed, results, experts)
    task = t.name
    positive("--trajectories", trajectories)
    from imitate.stages.demos import data_dir, pairs_per_size, sample_data

    if not show:
        positive("--workers", workers)
        meta = sample_data(t, results, trajectories, expert, seed, force, backend, order, workers)
        typer.echo(
            f"{task}: {meta.get('stored', meta['trajectories'])} trajectories "
            f"({meta['trajectories']} requested, order {meta.get('sampling', {}).get('order')}), "
            f"{meta['pairs']} pairs, expert return "
            f"{meta['return_mean']:.2f} +/- {meta['return_std']:.2f} -> {data_dir(results, task)}"
        )
    sizes = pairs_per_size(results, t)
    typer.echo(f"dataset size -> (s, a) pairs after subsampling every {t.subsample_every}:")
    typer.echo(f"{'trajectories':>12} {'ours':>6} {'paper':>6}")
    for k, paper in zip(t.dataset_sizes, t.paper_pairs, strict=True):
        typer.echo(f"{k:>12} {sizes.get(k, '-'):>6} {paper:>6}")


# Registered here in the order of the README's Commands block
app.command("import-expert", cls=ReadableCommand)(import_expert_cmd)
app.command("components", cls=ReadableCommand)(components_cmd)
app.command("sample-data", cls=ReadableCommand)(sample_data_cmd)
app.command("draws", cls=ReadableCommand)(draws_cmd)
app.command("export-data", cls=ReadableCommand)(export_data_cmd)
app.command("import-data", cls=ReadableCommand)(import_data_cmd)
app.command("run", cls=ReadableCommand)(run_cmd)
app.command("run-all", cls=ReadableCommand)(run_all_cmd)
app.command("in-flight", cls=ReadableCommand)(in_flight_cmd)
app.command("report", cls=ReadableCommand)(report_cmd)
app.command("diagnose", cls=ReadableCommand)(diagnose_cmd)


def main_entry() -> None:
    """The ``imitate`` command: the app, with a usage error as one ``error:`` line, exit 2.

    Click prints a usage error (a missing option, a bad value) in a box by default; the
    promise is one line naming the problem, as for every other bad input.
    """
    import sys

    try:
        # not standalone, click returns a command's exit status instead of exiting
        status = app(standalone_mode=False)
        sys.exit(status if isinstance(status, int) else 0)
    except typer.Exit as e:
        sys.exit(e.exit_code)
    except typer.Abort:
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except Exception as e:  # click's usage errors (typer may vendor click: matched by shape)
        message = getattr(e, "format_message", None)
        if message is None:
            raise
        ctx = getattr(e, "ctx", None)
        command = ctx.command_path if ctx is not None else "imitate"
        if message():  # no_args_is_help has printed the help and has nothing to add
            typer.echo(f"error: {message()} (see `{command} --help`)", err=True)
        sys.exit(getattr(e, "exit_code", 2))
