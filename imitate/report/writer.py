"""Stage 4: Tables 1-3 and Figure 1 of the paper, ours beside theirs (App. B; protocol §7).

Reads files only (``config.json``, ``eval.json``, ``progress.csv``, ``table1.json``) and never
imports torch, so it runs in seconds anywhere.  A Table 3 cell is, as in the camera-ready
appendix, the mean over runs of each run's mean return, +/- the population std across runs of
those per-run means; a cell of one run (no spread across runs yet), that run's std over its
evaluation rollouts, marked so.  Cells run with fewer runs or a smaller budget than the paper are
flagged; cells not run say so, and are never shown as zero.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from imitate.registry.paper import (
    budget_bounds,
    paper_cells,
    paper_results,
    table3_scale,
    with_scaled,
)
from imitate.registry.tasks import TASKS
from imitate.report import aggregate
from imitate.report.accounting import (
    cost_by_cpu,
    cost_table,
    in_flight_cells,
    in_flight_table,
    sweeps_table,
)
from imitate.report.bands import outside_band_table
from imitate.report.components import components_sections
from imitate.report.curves import budget_curves, budget_table
from imitate.report.dataset_draws import draws_sections
from imitate.report.figures import budget_figure_files, figures, save_figure
from imitate.report.reference import authors_sections, source_tables
from imitate.report.study import ORDERING_ROOT, entropy_test, ordering_study
from imitate.report.tables import (
    Collected,
    collect,
    markdown_table,
    stale_reasons,
    table1,
    table2,
    table3,
    table3_wide,
    write_table,
)
from imitate.report.verdict import band_counts, verdict_summary, verdict_table
from imitate.store.runs import (
    atomic_write_bytes,
    git_revision,
)

__all__ = [
    "Collected",
    "collect",
    "cost_by_cpu",
    "cost_table",
    "paper_cells",
    "paper_results",
    "sweeps_table",
    "table1",
    "table2",
    "table3",
    "table3_wide",
    "write_report",
]


def _aggregates(runs: pd.DataFrame, t1: pd.DataFrame, out: Path) -> tuple[str, list[Path]]:
    """``aggregate.md/.csv`` and ``aggregate.png`` with rliable, or a line saying why not."""
    if not aggregate.available():
        return "Not computed: `pip install 'imitate[stats]'` installs rliable.", []
    # Table 3's scale, as every figure, for the tasks whose random policy we scored
    scored = set(t1.task[~t1.random_mean.isna()])
    bounds = {t: s for t, s in table3_scale(t1).items() if t in scored}
    sc = aggregate.scores(runs, bounds, {n: t.dataset_sizes for n, t in TASKS.items()})
    if not len(sc):
        return "No run to aggregate yet.", []
    table, better = aggregate.aggregate_table(sc), aggregate.improvement_table(sc)
    atomic_write_bytes(out / "aggregate.csv", table.to_csv(index=False).encode())
    atomic_write_bytes(out / "aggregate_improvement.csv", better.to_csv(index=False).encode())
    md = (
        f"95% intervals: rliable's stratified bootstrap, {aggregate.reps():,} resamples.\n\n"
        + markdown_table(table.round(3))
        + "\n\n"
        + (markdown_table(better.round(3)) if len(better) else "No GAIL run to compare with yet.")
    )
    atomic_write_bytes(out / "aggregate.md", ("# Aggregates (rliable)\n\n" + md + "\n").encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = aggregate.aggregate_figure(sc, plt)
    figs = save_figure(fig, out, "aggregate") if fig is not None else []
    plt.close(fig)
    return md, figs


def _table_or_none(out: Path, name: str, df: pd.DataFrame, none: str) -> str:
    """``write_table`` if ``df`` has rows, else ``none``, removing an earlier report's files.

    An earlier report's table would still list what is no longer so (a run in flight, a cell
    outside the band).
    """
    if len(df):
        return write_table(out, name, df)
    for ext in ("md", "csv", "tex"):
        (out / f"{name}.{ext}").unlink(missing_ok=True)
    return none


def write_report(results: Path, out: Path | None = None, root: str = "runs") -> dict[str, Any]:
    """Write every table (Markdown, CSV, LaTeX), every figure and ``README.md`` to ``out``."""
    out = out or results / "report"
    aggregate.reps()  # a bad $IMITATE_BOOTSTRAP_REPS stops here, before any file is written
    out.mkdir(parents=True, exist_ok=True)
    got = collect(results, root)
    everything = got.runs
    runs = everything[everything.stale == ""].reset_index(drop=True)
    stale = everything[everything.stale != ""]
    t1, t2 = table1(results), table2(runs)
    t3 = with_scaled(table3(runs), t1)
    md1 = write_table(out, "table1", t1.drop(columns=["random_mean", "expert_mean"]))
    md2 = write_table(out, "table2", t2)
    atomic_write_bytes(out / "table3.csv", t3.to_csv(index=False).encode())
    md3 = write_table(out, "table3_layout", table3_wide(t3[t3.task != "reacher"]))
    md3r = write_table(out, "table3_reacher", table3_wide(t3[t3.task == "reacher"]))
    ent = entropy_test(runs)
    md_far = _table_or_none(out, "outside_band", outside_band_table(t3), "None.")
    # the other expert sources' runs, read once: their own tables, and their seconds measure
    # the code as ours do
    trees = {tree: collect(results / tree, root).runs for tree in ("authors", "paper-recipe")
             if (results / tree / root).is_dir()}  # fmt: skip
    authors = source_tables(results, trees, "authors")
    t3_authors = authors[2] if authors is not None else None
    flights = (
        in_flight_cells(results, root),
        in_flight_cells(results / "authors", root) if authors is not None else None,
    )
    verdict = (verdict_summary(t3, t3_authors) + "\n\n"
               + markdown_table(verdict_table(t3, t3_authors, *flights)))  # fmt: skip
    counts = markdown_table(band_counts(t3))
    atomic_write_bytes(out / "verdict.md", (verdict + "\n").encode())
    md_ent = write_table(out, "reacher_entropy_test", ent) if len(ent) else ""
    atomic_write_bytes(out / "runs.csv",
                       everything.drop(columns=["path"]).to_csv(index=False).encode())  # fmt: skip
    start = collect(results / ORDERING_ROOT).runs
    ordering = ordering_study(results, runs, start[start.stale == ""], t3)
    md_ordering = write_table(out, "ordering", ordering) if len(ordering) else ""
    figs = figures(runs, t1, t3, results, out)
    bounds = budget_bounds(t1)
    curves = budget_curves(runs[runs.task.isin(list(bounds))])
    budget = budget_table(curves, bounds)
    md_budget = (
        write_table(out, "budget", budget) if len(budget) else "No run has budget curves yet."
    )
    figs += budget_figure_files(curves, bounds, out)
    md_aggregate, agg_figs = _aggregates(runs, t1, out)
    figs += agg_figs
    cost = cost_table(results, runs)
    md_cost = write_table(out, "cost", cost)
    others = {label: trees[tree] for label, tree in (("authors'", "authors"),
              ("paper recipe", "paper-recipe")) if tree in trees}  # fmt: skip
    by_cpu = cost_by_cpu(runs, {k: v for k, v in others.items() if len(v)})
    md_by_cpu = write_table(out, "cost_by_cpu", by_cpu) if len(by_cpu) else "No run measured."
    md_in_flight = _table_or_none(out, "in_flight", in_flight_table(results, root),
                                  "Nothing in flight.")  # fmt: skip
    sweeps, sweep_s = sweeps_table(results, root)
    md_sweeps = write_table(out, "sweeps", sweeps) if len(sweeps) else "No sweep recorded."
    core_h = runs.wall_s.sum() / 3600
    cells = int((t3.runs > 0).sum())
    lines = [
        "# imitate report: the paper's Tables 1-3 and Figure 1, ours beside theirs",
        "",
        f"Regenerate: `imitate report --results {results}` (git revision {git_revision()}).",
        f"{len(runs)} runs in {cells} of {len(t3)} Table 3 cells, "
        f"{runs.env_steps.sum():,.0f} env steps, {core_h:.2f} core-hours of training.",
        "Cells marked 'not run' were not run; '[n/7 runs]' and '[smaller budget]' mark cells "
        "with fewer runs or a smaller budget than the paper.",
        f"{len(stale)} finished runs are stale and left out of every table and figure "
        f"({stale_reasons(stale)}); `imitate run-all` reruns them.",
        "",
        "## The verdict: the paper's headline, GAIL against BC at the end sizes",
        "",
        "Scaled as Table 3: (return - random) / (the paper's expert - the paper's random), ours "
        "from our random policy, the paper's from its own (Table 1). [n]: runs. 'On the "
        "authors' experts': the same cell on datasets of the authors' own expert snapshots "
        "(`--experts authors`; — where they published none). In band there and not here, the "
        "miss is our expert's; outside on both, it lies in our algorithms or today's envs. "
        "A cell with no finished run names its runs in flight: iterations done and the last "
        "budget-curve score (a few episodes; not a value of Table 3).",
        "",
        verdict,
        "",
        "Per block and algorithm, Table 3's cells in the paper's band / with runs / in all:",
        "",
        counts,
        "",
        "## Figure 1: scaled return against dataset size (solid: ours, x: the paper)",
        "",
        *[f"![{p.stem}]({p.name})" for p in figs if p.stem in ("figure1a", "figure1b")],
        "",
        "## Table 3: learned policy performance (mean ± std across runs of per-run means; "
        "a one-run cell: ± over its rollouts; ✓ in the paper's band, ✗ outside it)",
        "",
        md3,
        "",
        "Reacher, GAIL at each causal-entropy weight λ:",
        "",
        md3r,
        "",
        *(
            [
                "The paper's test of the causal-entropy term (its section 6; docs/protocol.md "
                "§4): a one-sided Wilcoxon rank-sum test over the runs' means of whether GAIL at "
                "λ scores higher than at λ = 0 (p exact over every split of the runs; ties at "
                "their mean rank). The paper reports λ = 1e-3 beating λ = 0 at 4 trajectories, "
                "p < .05:",
                "",
                md_ent,
                "",
            ]
            if md_ent
            else []
        ),
        "## Cells outside the paper's band",
        "",
        "A cell is inside when |ours - paper| is at most its band: 2 of the paper's std or 5% "
        "of the paper's expert - random (Table 1), whichever is wider. Each "
        "cell outside it gets a diagnosis, never a tuned hyperparameter: `imitate diagnose "
        f"--all --results {results}` writes every one's to `diagnoses.md` beside this file (its "
        "learning curve, discriminator accuracies, entropy, the dataset's first-k returns and "
        "the configuration against the registry); the project's docs/differences.md gives "
        "the verdicts.",
        "",
        md_far,
        "",
        *authors_sections(results, t3, runs, out, trees),
        *components_sections(results, out),
        "## Table 1: environments, random and expert performance",
        "",
        "As in the paper, the expert column is the return of the stored dataset's trajectories "
        "(the stochastic expert); 'expert scaled' is (ours - our random) / (paper expert - "
        "paper random), and 'expert training' is how long our expert trained.",
        "",
        md1,
        "",
        *draws_sections(results, out),
        "## Table 2: budgets of FEM, GTAL and GAIL",
        "",
        md2,
        "",
        *(
            [
                "## Not in the paper: how much of the small-data cells the dataset order explains",
                "",
                "The paper's datasets store trajectories in the order they finished (a pool of W "
                "rollouts, protocol §1.2), so its first k favour episodes that ended early. "
                "'finish' cells are Table 3's (our datasets, sampled the same way); 'start' cells "
                "train on `sample-data --order start` datasets (`results/ordering/`), where "
                "trajectory i is the i-th episode started. 'first-k return' is the mean true "
                "return of the k trajectories the algorithm sees.",
                "",
                md_ordering,
                "",
            ]
            if md_ordering
            else []
        ),
        "## Budget curves: the scaled score at 20%, 50% and 100% of the budget (MuJoCo)",
        "",
        "Every 25 iterations each TRPO run scores its deterministic policy on 10 episodes "
        "(`progress.csv`); scaled is (return - our random) / (paper expert - paper random). "
        "What a user with a fifth or half of the compute can expect:",
        "",
        md_budget,
        "",
        "## Aggregates over tasks, with 95% stratified-bootstrap intervals (rliable)",
        "",
        "Each run's score is Table 3's, (return - our random) / (paper expert - paper random). "
        "Mean, median, interquartile mean and optimality gap over runs x tasks, per block and "
        "dataset-size level, and the probability that GAIL improves on each other algorithm "
        "(`aggregate.md`, `aggregate.png`).",
        "",
        md_aggregate,
        "",
        "## In flight: runs and experts stopped with a checkpoint",
        "",
        "Not in any table yet. `imitate run-all` resumes them where they stopped (bit-identical "
        "to an uninterrupted run); 'last score' is a run's last budget-curve evaluation (10 "
        "deterministic episodes) or an expert's last training-batch return.",
        "",
        md_in_flight,
        "",
        "## Compute: measured time per run, and the paper blocks at that rate",
        "",
        "Training seconds on one core per run at the paper's budget (the machines of the runs, "
        "which differ up to 3x: hence the range; see `results/benchmarks/`), the core-hours the "
        "measured runs took, and the core-hours a whole `run-all --preset paper` block of that "
        "task and algorithm takes at the mean rate.",
        "",
        md_cost,
        "",
        "The same paper-budget TRPO imitation runs by the CPU model that trained them "
        "(`config.json`'s `trained_by`; `several`: resumed on another model; `unrecorded`: "
        "before runs recorded it). Most runs ran two side by side on two cores.",
        "",
        md_by_cpu,
        "",
        f"`run-all` invocations recorded in `{root}/sweeps/` (wall time, overlaps counted "
        f"once: {sweep_s / 3600:.2f} h; `running` means still running, or ended without a "
        "chance to say so, e.g. by SIGKILL, and then its span ends at its last update):",
        "",
        md_sweeps,
        "",
        "## Figures",
        "",
        *[
            f"![{p.stem}]({p.name})"
            for p in figs
            if p.suffix == ".png" and p.stem not in ("figure1a", "figure1b")
        ],
        "",
    ]
    if got.problems:
        lines += ["## Skipped runs", "", *[f"- {p}" for p in got.problems], ""]
    atomic_write_bytes(out / "README.md", "\n".join(lines).encode())
    return {
        "runs": len(runs),
        "cells": cells,
        "problems": got.problems,
        "out": out,
        "verdict": verdict,
    }
