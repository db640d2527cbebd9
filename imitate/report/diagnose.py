"""``imitate diagnose``: what one Table 3 cell's runs did, for a cell outside the paper's band.

A cell outside the band gets a diagnosis, never a tuned hyperparameter.  The items the band
rule names: the cell beside the paper's (band, scaled), the true returns of the first k dataset
trajectories the algorithm saw, and per run its evaluation rollouts (how many end early), budget
curve, training-batch return and its gain over the last 100 iterations, policy entropy,
discriminator accuracies (GAIL) and how its configuration differs from the registry's today
(docs/protocol.md); and, where another expert source's tree has the task (``results/authors/``,
``results/paper-recipe/``), the cell on its data beside ours with the decision rule's verdict
(``reference.expert_verdict``).  Reads ``results`` only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.algorithms import display
from imitate.registry.tasks import ALGO_VERSIONS, Task, get_task
from imitate.report.accounting import iterations_done, time_left
from imitate.report.dataset_draws import bc_draws_lines
from imitate.report.tables import expert_gain
from imitate.report.versus import versus_text
from imitate.stages.draws import dataset_returns
from imitate.stages.imitation import run_dir
from imitate.store.lineage import describe
from imitate.store.runs import ImitateError, dataset_digest, recorded_staleness

DISC_FROM = 25  # discriminator accuracies are summarised from here on (the first ones are noise)


def _first_k(results: Path, task: Task, k: int) -> str:
    """The first k dataset trajectories' true returns and lengths, as a line."""
    try:
        rets, lens = (a[:k] for a in dataset_returns(results, task))
    except ImitateError as e:
        return f"- dataset: {e}"
    full = int((lens == lens.max()).sum())
    return (f"- dataset: the first {len(rets)} trajectories return "
            f"{', '.join(f'{r:.1f}' for r in rets)} (mean {rets.mean():.2f}); "
            f"{full} of {len(lens)} run {lens.max()} steps, the shortest {lens.min()}"
            f"{_among_draws(results, task, k)}")  # fmt: skip


def _among_draws(results: Path, task: Task, k: int, subject: str = "that mean") -> str:
    """Where the dataset's first-k mean lies among ``imitate draws``' draws, or nothing."""
    from imitate.report.dataset_draws import first_k_shares

    d = results / "data" / task.name
    try:
        rec, meta = (json.loads((d / f).read_text()) for f in ("draws.json", "meta.json"))
        if rec["dataset"]["demos_sha256"] != meta.get("demos_sha256"):
            return ""  # draws of an earlier dataset
        row = next(r for r in first_k_shares(task, rec) if r["k"] == k)
    except (OSError, ValueError, KeyError, TypeError, StopIteration):
        return ""
    return (f"; {subject} is at or above {100 * row['share']:.1f}% of {len(rec['returns'])} "
            f"draws of its expert (`imitate draws`: median {row['median']:.2f}, 95% within "
            f"{row['low']:.2f} to {row['high']:.2f})")  # fmt: skip


def _rollouts(ev: dict[str, Any], horizon: int) -> str:
    """The evaluation rollouts: their median, how many reach the horizon, the others' spread."""
    rets, lens = np.asarray(ev["returns"]), np.asarray(ev.get("lengths", []))
    # the median beside the mean: a few failed rollouts (a fall, a flip) pull the mean alone
    line = (f"eval {ev['mean']:.2f} +/- {ev['std']:.2f} over {len(rets)} rollouts"
            f" (median {np.median(rets):.1f})")  # fmt: skip
    if len(lens) != len(rets):
        return line
    full = lens >= horizon
    if full.all():
        return line + f"; all reach {horizon} steps (returns {rets.min():.1f} to {rets.max():.1f})"
    line += f"; {int(full.sum())} reach {horizon} steps"
    if full.any():
        r = rets[full]
        line += f" (returns {r.min():.1f} to {r.max():.1f}, mean {r.mean():.1f})"
    r, n = rets[~full], lens[~full]
    return line + (f", {int((~full).sum())} end early (lengths {n.min()}-{n.max()}, returns "
                   f"{r.min():.1f} to {r.max():.1f})")  # fmt: skip


def _curves(p: pd.DataFrame, gain: float | None) -> list[str]:
    """Budget curve, batch return, entropy and discriminator lines of one ``progress.csv``.

    ``gain``: the batch return's rise over the last 100 iterations (Table 1's ``expert_gain``).
    """
    out = []
    if "budget_eval_mean" in p:
        b = p.dropna(subset=["budget_eval_mean"])
        if len(b):
            pick = b.iloc[sorted({int(f * (len(b) - 1)) for f in (0, 0.2, 0.5, 0.8, 1)})]
            points = [f"it{int(r.iter)}={r.budget_eval_mean:.1f}" for r in pick.itertuples()]
            out.append("budget curve (10 deterministic episodes): " + ", ".join(points))
    if "return_mean" in p and len(p):
        marks = sorted({int(f * (len(p) - 1)) for f in (0.1, 0.25, 0.5, 0.75, 1.0)})
        line = "batch return: " + ", ".join(f"it{i}={p.return_mean.iloc[i]:.1f}" for i in marks)
        if gain is not None:
            line += f"; last 100 iterations {100 * gain:+.1f}%"
        out.append(line)
    if "val_score" in p and len(p):  # BC: the held-out score of bc.py; its best step is kept
        best = p.loc[p.val_score.idxmax()]
        out.append(f"BC validation score: {p.val_score.iloc[0]:.3f} (step 0) -> best "
                   f"{best.val_score:.3f} at step {int(best.step)} of {int(p.step.iloc[-1])}; "
                   f"train NLL {p.train_nll.iloc[-1]:.3f} at the end")  # fmt: skip
    if "entropy" in p and len(p):
        out.append(f"policy entropy: {p.entropy.iloc[0]:.2f} -> {p.entropy.iloc[-1]:.2f}")
    if "disc_acc_expert" in p:
        d = p[p.iter >= DISC_FROM] if "iter" in p else p
        if len(d):
            out.append(f"discriminator accuracy from iteration {DISC_FROM}: expert "
                       f"{d.disc_acc_expert.min():.2f}-{d.disc_acc_expert.max():.2f}, policy "
                       f"{d.disc_acc_policy.min():.2f}-{d.disc_acc_policy.max():.2f}")  # fmt: skip
    return out


def _components(run: Path, results: Path, task: Task) -> list[str]:
    """The run's reward terms beside its expert's (``imitate components``), where both exist."""
    got = []
    expert = results / "experts" / task.name / "components.json"
    for who, path in (("this run", run / "components.json"), ("its expert", expert)):
        try:
            rec = json.loads(path.read_text())
            terms = ", ".join(f"{k.removeprefix('reward_')} {sum(v) / len(v):,.0f}"
                              for k, v in rec["terms"].items())  # fmt: skip
            got.append(f"reward terms of {who} ({rec['episodes']} episodes): {terms}; "
                       f"{100 * rec['outside_bounds']:.0f}% of action components outside the "
                       f"bounds, mean |a| {rec['mean_abs_action']:.2f}")  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
            continue
    return got if len(got) == 2 else []


def registry_config(task: Task, algo: str, lam: float) -> dict[str, Any]:
    """The settings a run of ``algo`` on ``task`` gets today (registry and protocol defaults)."""
    from imitate.learn.bc import BCConfig
    from imitate.registry.config import GAILConfig, to_dict
    from imitate.sim.samplers import sampler_config
    from imitate.stages.imitation import imitation_config

    cfg: dict[str, Any] = {"env_id": task.env_id, "sampler": to_dict(sampler_config(task))}
    if algo == "bc":
        cfg["bc"] = to_dict(BCConfig(steps=task.bc_steps, eval_every=task.bc_eval_every))
    else:
        cfg["trpo"] = to_dict(imitation_config(task, causal_entropy=lam))
    if algo == "gail":
        cfg["gail"] = to_dict(GAILConfig())
    return json.loads(json.dumps(cfg))  # as a config.json holds it (tuples as lists)


def config_differences(recorded: dict[str, Any], today: dict[str, Any]) -> list[str]:
    """``section.key: recorded (registry today)`` for every setting that differs.

    ``recorded`` is a run's ``config.json``, read as ``identity.comparable`` reads it (fields
    added by later revisions take the defaults those older runs ran with).
    """
    from imitate.store.identity import comparable

    recorded, out = comparable(recorded), []
    for section, want in today.items():
        got = recorded.get(section)
        if not isinstance(want, dict):
            if got != want:
                out.append(f"{section}: {got} (registry {want})")
            continue
        got = got if isinstance(got, dict) else {}
        for key in sorted(set(want) | set(got)):
            if got.get(key) != want.get(key):
                out.append(f"{section}.{key}: {got.get(key)} (registry {want.get(key)})")
    return out


def _paper_cell(task: str, algo: str, k: int, lam: float) -> pd.Series | None:
    """The paper's Table 3 cell (mean, std, band), or None where the paper has none."""
    from imitate.registry.paper import paper_cells

    p = paper_cells()
    p = p[(p.task == task) & (p.algo == algo) & (p.trajectories == k)
          & (p.causal_entropy.astype(float) == lam)]  # fmt: skip
    return p.iloc[0] if len(p) else None


def _finished_means(root: Path, task: str, algo: str, k: int, lam: float) -> list[float]:
    """The per-run means of the cell's finished runs of the current code and dataset."""
    from imitate.report.tables import collect

    runs = collect(root).runs
    sel = runs[(runs.task == task) & (runs.algo == algo) & (runs.trajectories == k)
               & (runs.causal_entropy.astype(float) == lam) & (runs.stale == "")]  # fmt: skip
    return [float(m) for m in sel.mean_return]


OTHER_SOURCES = (("authors", "the authors' experts"),
                 ("paper-recipe", "our experts at the authors' recipe"))  # fmt: skip
"""The other expert sources' trees under ``results`` and how a diagnosis names them."""


def _on_other_experts(
    results: Path, task: str, algo: str, k: int, lam: float, ours: float
) -> list[str]:
    """The cell on each other source's data beside ours, with the decision rule's verdict."""
    from imitate.report.reference import expert_verdict

    row, lines = _paper_cell(task, algo, k, lam), []
    for tree, name in OTHER_SOURCES:
        root = results / tree
        if not (root / "experts" / task).is_dir() or row is None:
            continue
        means = _finished_means(root, task, algo, k, lam)
        ours_in = abs(ours - row["mean"]) <= row["band"]
        if not means:
            lines.append(f"- on {name}: not run; verdict: {expert_verdict(None, ours_in)}")
            continue
        theirs = float(np.mean(means))
        theirs_in = abs(theirs - row["mean"]) <= row["band"]
        among = _among_draws(root, get_task(task), k, "its dataset's first-k mean")
        lines.append(f"- on {name}: {theirs:.2f} over {len(means)} run"
                     f"{'s' * (len(means) != 1)} ({root}): "
                     f"{'in band' if theirs_in else 'OUTSIDE the band'}, "
                     f"{theirs - row['mean']:+.2f}; "
                     f"verdict: {expert_verdict(theirs_in, ours_in)}{among}"
                     + (f"; its runs {vs}" if (vs := versus_text(means, task, algo, k, lam))
                        else ""))  # fmt: skip
    return lines


def _cell(results: Path, task: str, algo: str, k: int, lam: float, means: list[float],
          stds: list[float], t1: pd.DataFrame | None = None) -> str:  # fmt: skip
    """Our cell beside the paper's: band, in band, scaled (``t1``: Table 1, if already read)."""
    from imitate.registry.paper import with_scaled
    from imitate.report.tables import table1

    ours = float(np.mean(means))
    spread = (f"{np.std(means):.2f} over {len(means)} runs" if len(means) > 1
              else f"{stds[0]:.2f} over its rollouts (1 run)")  # fmt: skip
    line = f"- ours: {ours:.2f} +/- {spread}"
    row = _paper_cell(task, algo, k, lam)
    if row is None:
        return line + "; the paper has no such cell"
    cell = pd.DataFrame({"task": [task], "mean": [ours], "paper_mean": [float(row["mean"])]})
    t1 = table1(results) if t1 is None else t1
    s = with_scaled(cell, t1).iloc[0]
    inside = abs(ours - row["mean"]) <= row["band"]
    line += (f"; paper {row['mean']:.2f} +/- {row['std']:.2f} (band +/- {row['band']:.1f}): "
             f"{'in band' if inside else 'OUTSIDE the band'}, {ours - row['mean']:+.2f}; scaled "
             f"{s.scaled:.2f} (paper's {s.paper_scaled:.2f})")  # fmt: skip
    mine = t1.set_index("task").loc[task]
    if not np.isnan(mine.expert_mean - mine.random_mean) and mine.expert_mean != mine.random_mean:
        # Against our own expert: tells a weaker expert apart from a weaker imitation.
        own = (ours - mine.random_mean) / (mine.expert_mean - mine.random_mean)
        line += f"; {own:.2f} on our expert dataset's scale"
    return line


def diagnose(results: Path, task: Task, algo: str, k: int, lam: float = 0.0,
             t1: pd.DataFrame | None = None, bc: pd.DataFrame | None = None) -> str:  # fmt: skip
    """The cell (task, algo, k, lam)'s diagnosis in Markdown; ``t1``, ``bc``: prebuilt tables."""
    cell = run_dir(results, task.name, algo, k, 0, lam).parent
    runs = sorted(cell.glob("seed-*"), key=lambda d: int(d.name.removeprefix("seed-")))
    if not runs:
        raise ImitateError(f"no runs of {algo} {task.name} k={k}"
                           f"{f' causal entropy {lam:g}' if lam else ''} under {cell}")  # fmt: skip
    name = f"{display(algo)}{f' λ={lam:g}' if lam else ''}"
    lines, means, stds = [f"# {name} {task.name} k={k} ({cell})", ""], [], []
    lines.append(_first_k(results, task, k))
    today = registry_config(task, algo, lam)
    digest = dataset_digest(results, task.name)
    for run in runs:
        try:
            cfg = json.loads((run / "config.json").read_text())
        except (OSError, ValueError):
            lines.append(f"- {run.name}: no readable config.json")
            continue
        try:
            p = pd.read_csv(run / "progress.csv")
        except (OSError, ValueError, pd.errors.EmptyDataError):
            p = pd.DataFrame()
        if not (run / "eval.json").exists():  # in flight: how far, and its curves so far
            left = time_left(run, cfg, p) if "trpo" in cfg else ""  # BC: no iteration budget
            pace = f"; {left} left at its latest pace" if left else ""  # "" without a timing.csv
            of = f" ({iterations_done(cfg, p)}{pace})" if "trpo" in cfg else ""
            lines += [f"- {run.name}: not finished{of}", *(f"  - {x}" for x in _curves(p, None))]
            continue
        try:
            ev = json.loads((run / "eval.json").read_text())
            float(ev["mean"]), float(ev["std"])
        except (OSError, ValueError, KeyError, TypeError):
            lines.append(f"- {run.name}: unreadable eval.json")
            continue
        why = recorded_staleness(cfg, ALGO_VERSIONS.get(algo), digest)
        if why is None:  # a stale run is not in the cell (Table 3 leaves it out too)
            means.append(float(ev["mean"]))
            stds.append(float(ev["std"]))
        by = describe(cfg.get("trained_by") or [])
        lines.append(f"- {run.name}{f' [STALE: {why}]' if why else ''}"
                     f"{f' (trained by {by})' if by else ''}: "
                     f"{_rollouts(ev, task.horizon)}")  # fmt: skip
        lines += [f"  - {line}" for line in _curves(p, expert_gain(run / "progress.csv"))]
        lines += [f"  - {line}" for line in _components(run, results, task)]
        diffs = config_differences(cfg, today)
        lines.append("  - configuration: " + ("as the registry gives today (protocol)" if not diffs
                                              else "differs from the registry: "
                                              + "; ".join(diffs)))  # fmt: skip
    lines.insert(2, _cell(results, task.name, algo, k, lam, means, stds, t1) if means
                 else "- ours: no finished run of the current code and dataset")  # fmt: skip
    if means:
        vs = versus_text(means, task.name, algo, k, lam)
        lines[3:3] = ([f"- ours {vs}"] if vs else []) + _on_other_experts(
            results, task.name, algo, k, lam, float(np.mean(means)))  # fmt: skip
    if algo == "bc":
        lines += bc_draws_lines(results, task.name, k, bc)
    return "\n".join(lines)


def diagnose_all(results: Path) -> tuple[str, int]:
    """Every Table 3 cell outside the paper's band, diagnosed, as one Markdown document.

    The cells are the report's (``bands.outside_band``: finished runs of the current code and
    dataset only), in Table 3's order.  Returns the document and how many cells it has.
    """
    from imitate.registry.paper import with_scaled
    from imitate.registry.tasks import get_task
    from imitate.report.bands import outside_band, outside_band_table
    from imitate.report.dataset_draws import bc_draws_table
    from imitate.report.tables import collect, markdown_table, table1, table3
    from imitate.store.runs import git_revision

    got = collect(results)
    runs = got.runs[got.runs.stale == ""].reset_index(drop=True)
    t1 = table1(results)
    t3 = with_scaled(table3(runs), t1)
    cells, bc = outside_band(t3), bc_draws_table(results)
    lines = [
        "# Every Table 3 cell outside the paper's band, diagnosed",
        "",
        f"Regenerate: `imitate diagnose --all --results {results}` (git revision "
        f"{git_revision()}). {len(cells)} of the {int((t3.runs > 0).sum())} cells with runs are "
        "outside the band; each section is `imitate diagnose ALGO TASK --trajectories K` of one.",
        "",
        markdown_table(outside_band_table(t3)) if len(cells) else "None.",
    ]
    for c in cells.itertuples():
        text = diagnose(results, get_task(c.task), c.algo, int(c.trajectories),
                        float(c.causal_entropy), t1, bc)  # fmt: skip
        lines += ["", "#" + text]  # one level down: a section of this document
    return "\n".join(lines) + "\n", len(cells)
