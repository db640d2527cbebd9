"""Compute accounting: measured training time per run and per paper block, and sweep records."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from imitate.registry.algorithms import display
from imitate.registry.tasks import ALGOS, TASKS, table3_variants
from imitate.store.lineage import cpu_of, describe
from imitate.store.runs import unfinished_checkpoints
from imitate.store.timings import recent_seconds_per_iteration


def cost_table(results: Path, runs: pd.DataFrame) -> pd.DataFrame:
    """Measured training time per run, and what each task's ``paper`` block costs at that rate.

    One row per task and algorithm of the paper grid (and per expert): the runs measured at the
    paper's budget, their mean training seconds and env steps per second (one core each), the
    grid's number of runs, the core-hours the measured runs took, and the projected core-hours
    of the whole block (grid runs x mean seconds).  Blocks with no measured run say "not
    measured" rather than borrow another task's rate.
    """
    rows: list[dict[str, Any]] = []

    def add(task: str, what: str, n_grid: int, secs: pd.Series, steps: pd.Series) -> None:
        n = len(secs)
        mean = float(secs.mean()) if n else float("nan")
        rate = float(steps.sum() / secs.sum()) if n and secs.sum() > 0 else float("nan")
        na = "not measured"
        # runs of one block differ up to 3x across the machines that ran them, so
        # the range shows how far the mean can be trusted for a projection
        rows.append({"task": task, "run": what, "runs_measured": n, "grid_runs": n_grid,
                     "mean_s_per_run": round(mean, 1) if n else na,
                     "range_s_per_run": f"{secs.min():.0f}-{secs.max():.0f}" if n else "",
                     "env_steps_per_s": round(rate) if rate > 0 else "",
                     "measured_core_h": round(float(secs.sum()) / 3600, 2),
                     "block_core_h": round(n_grid * mean / 3600, 2) if n else na})  # fmt: skip

    for name, t in TASKS.items():
        expert = _expert_cost(results / "experts" / name)
        if expert:
            add(name, "expert", 1, pd.Series([expert[0]]), pd.Series([expert[1]]))
        variants = table3_variants(name, ALGOS)
        mine = runs[(runs.task == name) & (runs.wall_s > 0)]
        for algo in ALGOS:
            # the paper grid: every dataset size x the appendix's runs, per variant
            n_grid = sum(a == algo for a, _ in variants) * len(t.dataset_sizes) * t.seeds
            if not n_grid:
                continue
            full = (mine.algo == algo) & (
                mine.iterations == (t.bc_steps if algo == "bc" else t.imitation_iters)
            )
            if algo != "bc":
                full &= mine.batch_size == t.steps_per_iter
            add(name, display(algo), n_grid, mine.wall_s[full], mine.env_steps[full])
    return pd.DataFrame(rows)


def cost_by_cpu(runs: pd.DataFrame, others: dict[str, pd.DataFrame] | None = None) -> pd.DataFrame:
    """Measured seconds per paper-budget TRPO imitation run, per task, algorithm and CPU model.

    ``cost_table``'s range mixes machines (one CPU model ran about twice as fast as another),
    so this splits each block's runs by the CPU that trained them
    (``lineage.cpu_of``: a run resumed on another model counts as ``several``).  ``others``:
    the runs of other expert sources by label (the same algorithms and budgets on other data,
    so the same cost), each in rows of its own.
    """
    rows: list[dict[str, Any]] = []
    sources = {"ours": runs, **(others or {})}
    for name, t in TASKS.items():
        for source, got in sources.items():
            mine = got[(got.task == name) & (got.wall_s > 0) & (got.algo != "bc")
                       & (got.iterations == t.imitation_iters)
                       & (got.batch_size == t.steps_per_iter)]  # fmt: skip
            if mine.empty:
                continue
            mine = mine.assign(cpu=[cpu_of(_config(Path(p))) for p in mine.path])
            for algo in ALGOS:
                for cpu, g in sorted(mine[mine.algo == algo].groupby("cpu")):
                    secs, rate = g.wall_s, float(g.env_steps.sum() / g.wall_s.sum())
                    rows.append({"task": name, "run": display(algo), "experts": source,
                                 "cpu": cpu, "runs": len(g),
                                 "mean_s_per_run": round(float(secs.mean()), 1),
                                 "range_s_per_run": f"{secs.min():.0f}-{secs.max():.0f}",
                                 "env_steps_per_s": round(rate)})  # fmt: skip
    return pd.DataFrame(rows)


def _config(run: Path) -> dict[str, Any]:
    """A finished run's ``config.json`` (empty where it cannot be read)."""
    try:
        return json.loads((run / "config.json").read_text())
    except (OSError, ValueError):
        return {}


def sweeps_table(results: Path, root: str = "runs") -> tuple[pd.DataFrame, float]:
    """Every recorded ``run-all`` invocation on ``results/root`` and their wall time together.

    The wall time counts each second once when sweeps overlapped (two processes on one
    directory), so it is the elapsed time the runs took on this machine.
    """
    rows = []
    for path in sorted((results / root / "sweeps").glob("*.json")):
        try:
            r = json.loads(path.read_text())
            opts = r.get("options", {})
            rows.append({"started": r["started"], "updated": r["updated"],
                         "wall_h": round(float(r["wall_s"]) / 3600, 2), "status": r["status"],
                         "git_revision": str(r["git_revision"])[:10],
                         "tasks": ",".join(opts.get("tasks", [])), "jobs": opts.get("jobs"),
                         "ran": r["counts"].get("done", 0),
                         "failed": r["counts"].get("failed", 0)})  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError, AttributeError, json.JSONDecodeError):
            continue
    df = pd.DataFrame(rows)
    if df.empty:
        return df, 0.0
    pairs = zip(df.started, df.updated, strict=True)
    spans = sorted((pd.Timestamp(a), pd.Timestamp(b)) for a, b in pairs)
    total, (cur_a, cur_b) = 0.0, spans[0]
    for a, b in spans[1:]:
        if a > cur_b:
            total += (cur_b - cur_a).total_seconds()
            cur_a, cur_b = a, b
        else:
            cur_b = max(cur_b, b)
    return df, total + (cur_b - cur_a).total_seconds()


def _expert_cost(d: Path) -> tuple[float, float] | None:
    """(training seconds, env steps) of a finished expert, or None."""
    if not (d / "eval.json").exists():
        return None
    try:
        if (d / "wall.json").exists():
            w = json.loads((d / "wall.json").read_text())
            return float(w["train_s"]), float(w["env_steps"])
        t, p = pd.read_csv(d / "timing.csv"), pd.read_csv(d / "progress.csv")
        return float(t.sample_s.sum() + t.update_s.sum()), float(p.env_steps.iloc[-1])
    except (OSError, ValueError, KeyError, AttributeError, IndexError, json.JSONDecodeError):
        return None


def _config_and_progress(d: Path) -> tuple[dict[str, Any], pd.DataFrame]:
    """A run's ``config.json`` and ``progress.csv``, each empty where it cannot be read.

    A run in flight is being written to: an unreadable file still lists its checkpoint.
    """
    try:
        cfg = json.loads((d / "config.json").read_text())
    except (OSError, ValueError):
        cfg = {}
    try:
        prog = pd.read_csv(d / "progress.csv")
    except (OSError, ValueError, pd.errors.EmptyDataError):
        prog = pd.DataFrame()
    return cfg, prog


def iterations_done(cfg: dict[str, Any], prog: pd.DataFrame) -> str:
    """``"N of M iterations"``: a run's progress rows against its budget (``?`` if unrecorded)."""
    return f"{len(prog)} of {cfg.get('trpo', {}).get('iterations', '?')} iterations"


def time_left(d: Path, cfg: dict[str, Any], prog: pd.DataFrame) -> str:
    """About how long a run in flight still needs, at the pace of its latest iterations.

    The iterations left of the budget at ``recent_seconds_per_iteration`` (the median of its
    latest ``RECENT_ITERATIONS``, as the dry run projects it): the pace of the machine, and of
    whatever ran beside it, that ran its latest stretch.  Empty where either is unknown.
    """
    budget = cfg.get("trpo", {}).get("iterations")
    per = recent_seconds_per_iteration(d)
    if not isinstance(budget, int) or per is None:
        return ""
    s = max(budget - len(prog), 0) * per
    return f"{s / 3600:.1f} h" if s >= 5400 else f"{s / 60:.0f} min"


def in_flight_cells(results: Path, root: str = "runs") -> dict[tuple[str, str, int], str]:
    """Per Table 3 cell (λ = 0) with imitation runs in flight: ``(task, algo, k) -> text``.

    The text names how many runs are in flight, the furthest one's iterations done of its
    budget and its last budget-curve score (a few deterministic episodes, not Table 3's 50),
    for the verdict to say of a cell with no finished run that one is on its way.
    """
    runs: dict[tuple[str, str, int], list[tuple[int, str]]] = {}
    for ckpt in unfinished_checkpoints(results, root):
        cfg, prog = _config_and_progress(ckpt.parent)
        if cfg.get("causal_entropy") or not {"task", "algo", "trajectories"} <= set(cfg):
            continue
        last = prog["budget_eval_mean"].dropna() if "budget_eval_mean" in prog else []
        episodes = cfg.get("budget_eval", {}).get("episodes")
        over = f" ({episodes} episodes)" if episodes else ""
        score = f", last budget-curve score {float(last.iloc[-1]):.2f}{over}" if len(last) else ""
        key = (str(cfg["task"]), str(cfg["algo"]), int(cfg["trajectories"]))
        runs.setdefault(key, []).append((len(prog), f"{iterations_done(cfg, prog)}{score}"))
    out = {}
    for key, each in runs.items():
        text = max(each, key=lambda r: r[0])[1]  # the furthest; the first of equals
        out[key] = (
            f"in flight: {text}"
            if len(each) == 1
            else f"{len(each)} in flight, the furthest {text}"
        )
    return out


def in_flight_table(results: Path, root: str = "runs") -> pd.DataFrame:
    """Every imitation run and expert stopped with a checkpoint and no ``eval.json`` yet.

    What ``run-all`` resumes next (``imitate in-flight`` lists the same runs' checkpoints): the
    iterations done of the budget, the last score (a run's last budget-curve evaluation; an
    expert's last training-batch return), the time left at its latest pace (``time_left``)
    and the revisions that trained it (``trained_by``).
    """
    rows: list[dict[str, Any]] = []
    experts = [c for c in sorted((results / "experts").glob("*/checkpoint.pt"))
               if not (c.parent / "eval.json").exists()]  # fmt: skip
    for ckpt in [*experts, *unfinished_checkpoints(results, root)]:
        d = ckpt.parent
        cfg, prog = _config_and_progress(d)
        expert = ckpt in experts
        col = "return_mean" if expert else "budget_eval_mean"
        last = prog[col].dropna() if col in prog else pd.Series(dtype=float)
        lam = cfg.get("causal_entropy") or 0.0
        what = "expert" if expert else (
            f"{display(cfg.get('algo', d.parts[-3]))}{f' λ={lam:g}' if lam else ''} "
            f"k={cfg.get('trajectories', d.parts[-2].removeprefix('trajs-'))} "
            f"seed {cfg.get('seed', d.name.removeprefix('seed-'))}")  # fmt: skip
        rows.append({
            "task": cfg.get("task", d.name if expert else d.parts[-4]), "run": what,
            "iterations done": iterations_done(cfg, prog).removesuffix(" iterations"),
            "last score": round(float(last.iloc[-1]), 2) if len(last) else "",
            "time left": time_left(d, cfg, prog),
            "trained by": describe(cfg.get("trained_by") or [], "{rev} (from {it})"),
        })  # fmt: skip
    return pd.DataFrame(rows)
