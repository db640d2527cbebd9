"""The commands on experts and data from elsewhere: the authors' experts, reward terms, Minari."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from imitate.cli.options import (
    ExpertsOpt,
    ResultsOpt,
    SeedOpt,
    TaskArg,
    TrajectoriesOpt,
    clean_errors,
    expert_results,
    non_negative,
    parse_sizes,
    positive,
    task_and_results,
)
from imitate.registry.tasks import get_task
from imitate.store.runs import ImitateError


@clean_errors
def import_expert_cmd(
    task: TaskArg,
    results: ResultsOpt = Path("results"),
    force: Annotated[
        bool, typer.Option(help="Import again over an imported expert.", metavar="")
    ] = False,
    episodes: Annotated[
        int, typer.Option(help="Rollouts of its eval.json, each mode.", metavar="N")
    ] = 50,
    seed: SeedOpt = 0,
) -> None:
    """Import the authors' expert for TASK (their published snapshot) into results/authors/.

    Example: ``imitate import-expert halfcheetah``
    """
    t = get_task(task)
    task = t.name
    positive("--episodes", episodes)
    non_negative("--seed", seed)
    from imitate.stages.authors import import_expert
    from imitate.store.runs import expert_dir

    rec = import_expert(t, results, force, episodes, seed)
    sto = rec["stochastic"]
    typer.echo(
        f"{task}: the authors' expert, {rec['episodes']} episodes: deterministic "
        f"{rec['mean']:.2f} +/- {rec['std']:.2f}, stochastic {sto['mean']:.2f} +/- "
        f"{sto['std']:.2f} -> {expert_dir(expert_results(results, 'authors'), task)}"
    )


@clean_errors
def components_cmd(
    task: TaskArg,
    algo: Annotated[
        str | None, typer.Option(help="A run's method (default: TASK's expert).", metavar="ALGO")
    ] = None,
    trajectories: TrajectoriesOpt = None,
    seed: SeedOpt = 0,
    episodes: Annotated[int, typer.Option(help="Episodes through env.step.", metavar="N")] = 5,
    results: ResultsOpt = Path("results"),
    experts: ExpertsOpt = "ours",
) -> None:
    """Split a policy's return into the env's reward terms; write components.json beside it.

    The expert acts stochastically (as it made its dataset), a run's policy by its mean (as
    its eval.json).  Example: imitate components halfcheetah --algo gail --trajectories 25
    """
    t, results = task_and_results(task, seed, results, experts)
    task = t.name
    positive("--episodes", episodes)
    from imitate.stages.components import components, write_components
    from imitate.stages.expert import load_policy
    from imitate.stages.imitation import run_dir
    from imitate.store.runs import expert_dir

    if algo is None:
        if trajectories is not None:
            raise ImitateError("--trajectories goes with --algo (a run's policy)")
        out, deterministic = expert_dir(results, task), False
    else:
        if trajectories is None:
            raise ImitateError("--algo needs --trajectories K (which run)")
        from imitate.registry.algorithms import resolve

        out, deterministic = (
            run_dir(results, task, resolve(algo).name, trajectories, seed, 0.0),
            True,
        )
    policy, _ = load_policy(out / "policy.pt", t)
    rec = components(t, policy, episodes, seed, deterministic)
    path = write_components(out, rec)
    terms = ", ".join(
        f"{k.removeprefix('reward_')} {np.mean(v):,.1f}" for k, v in rec["terms"].items()
    )
    typer.echo(f"{task} {algo or 'expert'}: return {np.mean(rec['returns']):,.1f} = {terms}; "
               f"{100 * rec['outside_bounds']:.1f}% of action components outside the bounds, "
               f"mean |a| {rec['mean_abs_action']:.2f} -> {path}")  # fmt: skip


@clean_errors
def draws_cmd(
    task: TaskArg,
    draws: Annotated[
        int, typer.Option(help="Datasets to draw (those kept count).", metavar="N")
    ] = 20,
    results: ResultsOpt = Path("results"),
    experts: ExpertsOpt = "ours",
    force: Annotated[bool, typer.Option(help="Drop the draws already made.", metavar="")] = False,
    bc: Annotated[
        str | None, typer.Option(help="BC at these sizes on the first N draws too.", metavar="LIST")
    ] = None,
    seeds: Annotated[
        int | None, typer.Option(help="BC runs a draw (default: the task's).", metavar="N")
    ] = None,
) -> None:
    """Draw TASK's dataset again under other seeds: where its returns lie among theirs.

    Each draw is the dataset ``sample-data --seed S`` would write, for S after the dataset's
    own; ``draws.json`` beside it keeps every draw's trajectory returns and lengths, and the
    report sets the dataset (and the paper's, on the authors' experts) among them.  With
    ``--bc``, BC's runs on every draw too (each what ``imitate run bc`` makes on it).  Resumes.
    Example: ``imitate draws mountaincar --experts authors --draws 20 --bc 1,4``
    """
    t, results = task_and_results(task, 0, results, experts)
    positive("--draws", draws)
    positive("--seeds", seeds)
    sizes = parse_sizes(bc, "--bc") if bc is not None else []
    from imitate.report.dataset_draws import first_k_shares
    from imitate.stages.draws import sample_draws

    rec = sample_draws(t, results, draws, force, typer.echo, sizes, seeds or t.seeds)
    path = results / "data" / t.name / "draws.json"
    typer.echo(f"{t.name}: {len(rec['seeds'])} draws beside the dataset (seed "
               f"{rec['dataset']['seed']}) -> {path}")  # fmt: skip
    for row in first_k_shares(t, rec):
        typer.echo(f"  first {row['k']:>4}: draws {row['median']:.2f} (95% of draws "
                   f"{row['low']:.2f} to {row['high']:.2f}); the dataset's {row['dataset']:.2f}, "
                   f"at or above {100 * row['share']:.1f}% of draws")  # fmt: skip


@clean_errors
def export_data_cmd(
    task: TaskArg,
    minari: Annotated[
        bool, typer.Option("--minari", help="Write a local Minari dataset.", metavar="")
    ] = False,
    dataset_id: Annotated[
        str | None,
        typer.Option(help="Minari dataset id (default imitate/TASK/expert-v0).", metavar="ID"),
    ] = None,
    results: ResultsOpt = Path("results"),
    force: Annotated[
        bool, typer.Option(help="Replace an existing Minari dataset.", metavar="")
    ] = False,
) -> None:
    """Export TASK's expert dataset (full episodes, reference scores) as a Minari dataset.

    Example: ``imitate export-data hopper --minari``
    """
    t = get_task(task)
    task = t.name
    if not minari:
        raise ImitateError("choose a format: --minari")
    from imitate.stages.minari_io import export_minari

    out = export_minari(t, results, dataset_id, force)
    typer.echo(f"{task}: Minari dataset {out['id']}: {out['episodes']} episodes, "
               f"{out['steps']} steps; minari.load_dataset({out['id']!r}) reads it")  # fmt: skip


@clean_errors
def import_data_cmd(
    task: TaskArg,
    minari: Annotated[
        str, typer.Option("--minari", help="Local Minari dataset id to import.", metavar="ID")
    ],
    results: ResultsOpt = Path("results"),
    force: Annotated[bool, typer.Option(help="Replace an existing dataset.", metavar="")] = False,
) -> None:
    """Import a local Minari dataset of TASK's env as results/data/TASK (same contract).

    Example: ``imitate import-data hopper --minari imitate/hopper/expert-v0``
    """
    t = get_task(task)
    task = t.name
    from imitate.stages.minari_io import import_minari

    meta = import_minari(t, results, minari, force)
    typer.echo(f"{task}: imported {minari}: {meta['trajectories']} trajectories, "
               f"{meta['pairs']} pairs, return {meta['return_mean']:.2f} -> "
               f"{results / 'data' / task}")  # fmt: skip
