"""Stage 4: Tables 1-3 and Figure 1 of the paper, ours beside theirs (App. B; SPEC.md section 7).

Reads files only (``config.json``, ``eval.json``, ``progress.csv``, ``table1.json``) and never
imports torch, so it runs in seconds anywhere.  A Table 3 cell is, as in the camera-ready
appendix, the mean over runs of each run's mean return, +/- the population std across runs of
those per-run means.  Cells run with fewer runs or a smaller budget than the paper are flagged;
cells not run say so, and are never shown as zero.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate import aggregate
from imitate.curves import budget_curves, budget_figure, budget_table
from imitate.runs import (
    atomic_write_bytes,
    dataset_digest,
    file_sha256,
    git_revision,
    recorded_staleness,
)
from imitate.study import ORDERING_ROOT, ordering_study
from imitate.tasks import ALGO_VERSIONS, ALGOS, TASKS, table3_variants

RUN_KEYS = ("task", "algo", "trajectories", "seed", "causal_entropy")
CLASSIC = ("cartpole", "acrobot", "mountaincar")
LOCOMOTION = ("halfcheetah", "hopper", "walker", "ant", "humanoid")
ALGO_NAMES = {"bc": "BC", "fem": "FEM", "gtal": "GTAL", "gail": "GAIL"}


def paper_results() -> pd.DataFrame:
    """The paper's Tables 1 and 3, transcribed from the camera-ready appendix."""
    with resources.files("imitate").joinpath("paper_results.csv").open() as f:
        return pd.read_csv(f, dtype={"trajectories": "Int64"})


@dataclass
class Collected:
    """Every readable run, and a line for each one that was skipped."""

    runs: pd.DataFrame
    problems: list[str] = field(default_factory=list)


def collect(results: Path, root: str = "runs") -> Collected:
    """One row per finished run under ``results/root``: keys, budget, per-run mean return.

    ``stale`` says why a run is out of date (an older algorithm version, or a dataset that has
    since been resampled: ``runs.recorded_staleness``, the rule ``run-all`` reruns by), or is
    empty; the tables and figures use only current runs.
    """
    rows, problems = [], []
    for cfg_path in sorted((results / root).glob("*/*/*/*/config.json")):
        run = cfg_path.parent
        try:
            cfg = json.loads(cfg_path.read_text())
            if not (run / "eval.json").exists():
                continue  # in progress
            ev = json.loads((run / "eval.json").read_text())
            returns = ev["returns"]
            if not isinstance(returns, list) or not returns:
                raise ValueError("returns is not a non-empty list")
            returns = np.asarray(returns, dtype=float)
            if not np.isfinite(returns).all():
                raise ValueError("non-finite returns")
            row = {k: cfg[k] for k in RUN_KEYS}
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            problems.append(f"skipped {run}: {type(e).__name__}: {e}")
            continue
        trpo = cfg.get("trpo", {})
        digest = dataset_digest(results, row["task"])
        row.update(
            stale=recorded_staleness(cfg, ALGO_VERSIONS.get(row["algo"]), digest) or "",
            mean_return=float(returns.mean()),
            episodes=len(returns),
            iterations=trpo.get("iterations", cfg.get("bc", {}).get("steps")),
            batch_size=trpo.get("batch_size"),
            env_steps=float(ev.get("env_steps", 0)),
            wall_s=_wall_seconds(run, ev),
            path=str(run),
        )
        rows.append(row)
    cols = [*RUN_KEYS, "stale", "mean_return", "episodes", "iterations", "batch_size",
            "env_steps", "wall_s", "path"]  # fmt: skip
    return Collected(pd.DataFrame(rows, columns=cols), problems)


def _wall_seconds(run: Path, ev: dict[str, Any]) -> float:
    """Training wall time: ``wall.json``, else the sum of ``timing.csv``, else 0."""
    try:
        if (run / "wall.json").exists():
            return float(json.loads((run / "wall.json").read_text())["train_s"])
        if (run / "timing.csv").exists():
            t = pd.read_csv(run / "timing.csv")
            return float(t.sample_s.sum() + t.update_s.sum())
    except (ValueError, KeyError, json.JSONDecodeError):
        pass
    return float(ev.get("train_s", 0.0))


def table1(results: Path) -> pd.DataFrame:
    """Task, spaces, random and expert returns: ours (from ``table1.json``) beside the paper's."""
    paper = paper_results()
    paper = paper[paper.source == "Table 1"].set_index(["task", "algo"])
    rows = []
    for name, t in TASKS.items():
        path = results / "data" / name / "table1.json"
        ours = json.loads(path.read_text()) if path.exists() else None
        # A task without a dataset yet may have its random policy scored on its own
        # (``imitate evaluate TASK --random --json data/TASK/random.json``).
        rand_path = results / "data" / name / "random.json"
        rand = json.loads(rand_path.read_text()) if not ours and rand_path.exists() else None
        row: dict[str, Any] = {
            "task": name,
            "env": f"{t.env_id} ({t.paper_env_id})",
            "observation space": f"{t.obs_dim} (continuous)",
            "action space": f"{t.act_dim} ({'discrete' if t.discrete else 'continuous'})",
        }
        for who in ("random", "expert"):
            p = paper.loc[(name, who)]
            mine = ours[who] if ours else (rand if who == "random" else None)
            row[f"{who} (ours)"] = _pm(mine["mean"], mine["std"]) if mine else "not run"
            row[f"{who} (paper)"] = _pm(p["mean"], p["std"])
            row[f"{who}_mean"] = mine["mean"] if mine else np.nan
        # Issue 8's check: (our expert - our random) / (paper expert - paper random).
        span = paper.loc[(name, "expert")]["mean"] - paper.loc[(name, "random")]["mean"]
        scaled = (row["expert_mean"] - row["random_mean"]) / span
        row["expert scaled (ours vs paper)"] = "not run" if np.isnan(scaled) else f"{scaled:.3f}"
        training, stale = _expert_training(results, name)
        row["expert training (ours)"] = training
        if ours and stale:
            row["expert (ours)"] += " (dataset of an earlier expert)"
        rows.append(row)
    return pd.DataFrame(rows)


def _expert_training(results: Path, task: str) -> tuple[str, bool]:
    """How far the task's expert was trained, and whether its dataset came from another one.

    A dataset is stale when ``meta.json`` names an expert hash other than the current
    ``policy.pt`` (e.g. a budget was raised and the expert retrained, but not yet resampled).
    """
    d = results / "experts" / task
    try:
        progress = pd.read_csv(d / "progress.csv")
        it, steps = len(progress), float(progress.env_steps.iloc[-1])
    except (OSError, ValueError, AttributeError, IndexError, pd.errors.EmptyDataError):
        return "not run", False
    try:
        target = int(json.loads((d / "config.json").read_text())["trpo"]["iterations"])
    except (OSError, ValueError, KeyError, TypeError):
        target = it
    if (d / "eval.json").exists():
        text = f"{steps / 1e6:.1f}M steps ({it} iterations)"
        if TASKS[task].expert_iters > it:  # the registry's budget was raised since
            text += f"; the registry now asks for {TASKS[task].expert_iters}"
    else:
        text = f"in training: {steps / 1e6:.1f}M steps ({it} of {target} iterations)"
    stale = False
    meta = results / "data" / task / "meta.json"
    if (d / "policy.pt").exists() and meta.exists():
        try:
            recorded = json.loads(meta.read_text()).get("expert_sha256")
        except ValueError:
            recorded = None
        digest = file_sha256(d / "policy.pt")
        stale = recorded is not None and recorded != digest
    return text, stale


def cost_table(results: Path, runs: pd.DataFrame) -> pd.DataFrame:
    """Measured training time per run, and what each task's ``paper`` block costs at that rate.

    One row per task and algorithm of the paper grid (and per expert): the runs measured at the
    paper's budget, their mean training seconds and env steps per second (one core each), the
    grid's number of runs, and the projected core-hours (runs x mean seconds).  Blocks with no
    measured run say "not measured" rather than borrow another task's rate.
    """
    rows: list[dict[str, Any]] = []

    def add(task: str, what: str, n_grid: int, secs: pd.Series, steps: pd.Series) -> None:
        n = len(secs)
        mean = float(secs.mean()) if n else float("nan")
        rate = float(steps.sum() / secs.sum()) if n and secs.sum() > 0 else float("nan")
        na = "not measured"
        rows.append({"task": task, "run": what, "runs_measured": n, "grid_runs": n_grid,
                     "mean_s_per_run": round(mean, 1) if n else na,
                     "env_steps_per_s": round(rate) if rate > 0 else "",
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
            add(name, ALGO_NAMES[algo], n_grid, mine.wall_s[full], mine.env_steps[full])
    return pd.DataFrame(rows)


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


def table2(runs: pd.DataFrame) -> pd.DataFrame:
    """Training iterations and pairs per iteration actually used (TRPO runs) beside Table 2."""
    rows = []
    trpo = runs[(runs.algo != "bc") & runs.iterations.notna() & runs.batch_size.notna()]
    for name, t in TASKS.items():
        mine = trpo[trpo.task == name]
        used = sorted({(int(i), int(b)) for i, b in zip(mine.iterations, mine.batch_size,
                                                          strict=True)})  # fmt: skip
        rows.append({
            "task": name,
            "iterations (ours)": ", ".join(str(i) for i, _ in used) or "not run",
            "pairs per iteration (ours)": ", ".join(str(b) for _, b in used) or "not run",
            "iterations (paper)": t.paper_iters,
            "pairs per iteration (paper)": t.steps_per_iter,
        })  # fmt: skip
    return pd.DataFrame(rows)


def paper_cells() -> pd.DataFrame:
    """The paper's Table 3 cells, each with the band a reproduction should land in.

    The band: the paper's mean +/- 2 std, or +/- 5% of the paper's expert-minus-random range
    (Table 1), whichever is wider.
    """
    paper = paper_results()
    t1 = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    paper = paper[paper.source == "Table 3"].copy()
    paper["band"] = [max(2 * (p.std if pd.notna(p.std) else 0.0),
                         0.05 * abs(t1[(p.task, "expert")] - t1[(p.task, "random")]))
                     for p in paper.itertuples()]  # fmt: skip
    return paper


def table3(runs: pd.DataFrame) -> pd.DataFrame:
    """Every Table 3 cell of the paper: ours (mean +/- std across runs), the paper's, flags."""
    rows = []
    for p in paper_cells().itertuples():
        band = p.band
        t = TASKS[p.task]
        sel = runs[(runs.task == p.task) & (runs.algo == p.algo)
                   & (runs.trajectories == p.trajectories)
                   & np.isclose(runs.causal_entropy.astype(float), p.causal_entropy)]  # fmt: skip
        means = sel.mean_return.to_numpy(dtype=float)
        paper_budget = t.bc_steps if p.algo == "bc" else t.imitation_iters
        flags = []
        if len(means) and len(means) < t.seeds:
            flags.append(f"{len(means)}/{t.seeds} runs")
        if len(sel) and (
            (sel.iterations < paper_budget).any()
            or (p.algo != "bc" and (sel.batch_size < t.steps_per_iter).any())
        ):
            flags.append("smaller budget")  # fmt: skip
        rows.append({
            "task": p.task, "trajectories": int(p.trajectories), "algo": p.algo,
            "causal_entropy": float(p.causal_entropy), "runs": len(means),
            "mean": float(means.mean()) if len(means) else np.nan,
            "std": float(means.std()) if len(means) else np.nan,  # population std (ddof 0)
            "paper_mean": float(p.mean), "paper_std": float(p.std) if pd.notna(p.std) else np.nan,
            "flags": "; ".join(flags) if len(means) else "not run",
            "band": band,
            "within_band": bool(abs(means.mean() - p.mean) <= band) if len(means) else None,
        })  # fmt: skip
    return pd.DataFrame(rows)


def _reasons(stale: pd.DataFrame) -> str:
    counts = stale.stale.value_counts()
    return ", ".join(f"{n} {why}" for why, n in counts.items()) or "none"


def _pm(mean: float, std: float) -> str:
    if pd.isna(mean):
        return "not run"
    return f"{mean:.2f}" if pd.isna(std) else f"{mean:.2f} ± {std:.2f}"


def table3_wide(t3: pd.DataFrame) -> pd.DataFrame:
    """The appendix layout: one row per task and size, ours | paper per algorithm."""
    rows = []
    for (task, k), g in t3.groupby(["task", "trajectories"], sort=False):
        row: dict[str, Any] = {"task": task, "dataset size": k}
        for r in g.itertuples():
            name = ALGO_NAMES[r.algo] + (f" λ={r.causal_entropy:g}" if task == "reacher"
                                         and r.algo == "gail" else "")  # fmt: skip
            ours = _pm(r.mean, r.std) + (f" (n={r.runs})" if r.runs else "")
            if r.flags and r.flags != "not run":
                ours += f" [{r.flags}]"
            row[f"{name} (ours)"] = ours
            row[f"{name} (paper)"] = _pm(r.paper_mean, r.paper_std)
        rows.append(row)
    return pd.DataFrame(rows)


def _write_table(out: Path, name: str, df: pd.DataFrame) -> str:
    md = df.to_markdown(index=False) if _has_tabulate() else _markdown(df)
    atomic_write_bytes(out / f"{name}.md", (md + "\n").encode())
    atomic_write_bytes(out / f"{name}.csv", df.to_csv(index=False).encode())
    atomic_write_bytes(out / f"{name}.tex", _latex(df).encode())
    return md


def _has_tabulate() -> bool:
    try:
        import tabulate  # noqa: F401
    except ImportError:
        return False
    return True


def _markdown(df: pd.DataFrame) -> str:
    cells = [[str(c) for c in df.columns]] + [["" if pd.isna(v) else _cell(v) for v in r]
                                              for r in df.itertuples(index=False)]  # fmt: skip
    lines = ["| " + " | ".join(cells[0]) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(r) + " |" for r in cells[1:]]
    return "\n".join(lines)


def _cell(v: Any) -> str:
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def _latex(df: pd.DataFrame) -> str:
    """A booktabs table (no jinja2 needed)."""
    esc = lambda s: str(s).replace("_", r"\_").replace("±", r"$\pm$").replace("λ", r"$\lambda$")  # noqa: E731
    lines = [r"\begin{tabular}{" + "l" * len(df.columns) + "}", r"\toprule",
             " & ".join(esc(c) for c in df.columns) + r" \\", r"\midrule"]  # fmt: skip
    for r in df.itertuples(index=False):
        lines.append(" & ".join(esc("" if pd.isna(v) else _cell(v)) for v in r) + r" \\")
    return "\n".join([*lines, r"\bottomrule", r"\end{tabular}", ""])


def _scaler(t1: pd.DataFrame, paper: pd.DataFrame) -> dict[str, dict[str, tuple[float, float]]]:
    """Per task: (random, expert) means, ours and the paper's, for Figure 1's scaling."""
    p = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    out: dict[str, dict[str, tuple[float, float]]] = {"ours": {}, "paper": {}}
    for r in t1.itertuples():
        out["paper"][r.task] = (float(p[(r.task, "random")]), float(p[(r.task, "expert")]))
        if not np.isnan(r.random_mean):
            out["ours"][r.task] = (float(r.random_mean), float(r.expert_mean))
    return out


def _scale(x: np.ndarray | float, bounds: tuple[float, float]) -> Any:
    lo, hi = bounds
    return (np.asarray(x) - lo) / (hi - lo) if hi != lo else np.asarray(x) * np.nan


def _save(fig: Any, out: Path, name: str) -> list[Path]:
    paths = []
    for ext in ("png", "pdf"):
        # A unique temp name: two sweeps finishing together may both write the report.
        fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.", suffix=f".{ext}.tmp")
        os.close(fd)
        # No creation date in the PDF: an unchanged figure rewrites the same bytes.
        meta = {"CreationDate": None} if ext == "pdf" else {}
        fig.savefig(tmp, format=ext, dpi=110, bbox_inches="tight", metadata=meta)
        os.replace(tmp, out / f"{name}.{ext}")
        paths.append(out / f"{name}.{ext}")
    return paths


def figures(runs: pd.DataFrame, t1: pd.DataFrame, t3: pd.DataFrame, results: Path,
            out: Path) -> list[Path]:  # fmt: skip
    """Figure 1 (a) classic, (b) MuJoCo; Reacher's study; learning and expert curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    scale = _scaler(t1, paper_results())
    written: list[Path] = []
    colors = {"bc": "tab:blue", "fem": "tab:orange", "gtal": "tab:green", "gail": "tab:red"}
    for name, group in (("figure1a", CLASSIC), ("figure1b", LOCOMOTION)):
        # Figure 1 in the paper's split: (a) classic control, (b) MuJoCo locomotion
        tasks = [t for t in group if t in scale["ours"] and (runs.task == t).any()]
        written += _scaled_panels(runs, t3, scale, tasks, colors, out, name, plt)
    reacher = runs[runs.task == "reacher"]
    if len(reacher) and "reacher" in scale["ours"]:  # Reacher's causal-entropy study
        fig, ax = plt.subplots(figsize=(4, 3))
        for (algo, lam), g in reacher.groupby(["algo", "causal_entropy"]):
            s = g.assign(s=_scale(g.mean_return.to_numpy(), scale["ours"]["reacher"]))
            m = s.groupby("trajectories").s.agg(["mean", "std"]).fillna(0)
            label = "BC" if algo == "bc" else f"GAIL λ={lam:g}"
            ax.errorbar(m.index, m["mean"], m["std"], marker="o", capsize=2, label=label)
        ax.set(xlabel="expert trajectories", ylabel="scaled return", title="reacher")
        ax.legend(fontsize=7)
        written += _save(fig, out, "figure_reacher")
        plt.close(fig)
    written += _learning_curves(runs, out, plt)
    written += _expert_curves(results, out, plt)
    return written


def _aggregates(runs: pd.DataFrame, t1: pd.DataFrame, out: Path) -> tuple[str, list[Path]]:
    """``aggregate.md/.csv`` and ``aggregate.png`` with rliable, or a line saying why not."""
    if not aggregate.available():
        return "Not computed: `pip install 'imitate[stats]'` installs rliable.", []
    p = paper_results()
    p = p[p.source == "Table 1"].set_index(["task", "algo"])["mean"]
    bounds = {r.task: (float(r.random_mean), float(p[(r.task, "expert")]))
              for r in t1.itertuples() if not np.isnan(r.random_mean)}  # fmt: skip
    sc = aggregate.scores(runs, bounds, {n: t.dataset_sizes for n, t in TASKS.items()})
    if not len(sc):
        return "No run to aggregate yet.", []
    table, better = aggregate.aggregate_table(sc), aggregate.improvement_table(sc)
    atomic_write_bytes(out / "aggregate.csv", table.to_csv(index=False).encode())
    atomic_write_bytes(out / "aggregate_improvement.csv", better.to_csv(index=False).encode())
    md = (
        _markdown(table.round(3))
        + "\n\n"
        + (_markdown(better.round(3)) if len(better) else "No GAIL run to compare with yet.")
    )
    atomic_write_bytes(out / "aggregate.md", ("# Aggregates (rliable)\n\n" + md + "\n").encode())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = aggregate.aggregate_figure(sc, plt)
    figs = _save(fig, out, "aggregate") if fig is not None else []
    plt.close(fig)
    return md, figs


def _budget_bounds(t1: pd.DataFrame) -> dict[str, tuple[float, float, float]]:
    """MuJoCo task -> (our random, paper random, paper expert), for the budget curves."""
    p = paper_results()
    p = p[p.source == "Table 1"].set_index(["task", "algo"])["mean"]
    return {r.task: (float(r.random_mean), float(p[(r.task, "random")]),
                     float(p[(r.task, "expert")]))
            for r in t1.itertuples()
            if TASKS[r.task].is_mujoco and not np.isnan(r.random_mean)}  # fmt: skip


def _budget_figure(
    curves: pd.DataFrame, bounds: dict[str, tuple[float, float, float]], out: Path
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = budget_figure(curves, bounds, plt)
    if fig is None:
        return []
    written = _save(fig, out, "budget_curves")
    plt.close(fig)
    return written


def _scaled_panels(runs: pd.DataFrame, t3: pd.DataFrame, scale: dict[str, Any],
                   tasks: list[str], colors: dict[str, str], out: Path, name: str,
                   plt: Any) -> list[Path]:  # fmt: skip
    """Scaled return against dataset size, a panel per task; points carry their run counts."""
    if not tasks:
        return []
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for algo, c in colors.items():
            sel = runs[(runs.task == task) & (runs.algo == algo)]
            if len(sel):
                sel = sel.assign(s=_scale(sel.mean_return.to_numpy(), scale["ours"][task]))
                g = sel.groupby("trajectories").s.agg(["mean", "std", "count"]).fillna(0)
                ax.plot(g.index, g["mean"], "-o", color=c, label=ALGO_NAMES[algo], ms=3)
                ax.fill_between(g.index, g["mean"] - g["std"], g["mean"] + g["std"],
                                color=c, alpha=0.2)  # fmt: skip
                for k, r in g.iterrows():  # [n/N runs] where fewer than the paper's
                    if r["count"] < TASKS[task].seeds:
                        ax.annotate(f"{int(r['count'])}/{TASKS[task].seeds}", (k, r["mean"]),
                                    fontsize=5, color=c, xytext=(2, 2),
                                    textcoords="offset points")  # fmt: skip
            pp = t3[(t3.task == task) & (t3.algo == algo)]
            ax.plot(pp.trajectories, _scale(pp.paper_mean.to_numpy(), scale["paper"][task]),
                    "x--", color=c, alpha=0.6, ms=5)  # fmt: skip
        ax.set(title=task, xlabel="expert trajectories", ylim=(-0.2, 1.2))
    axes[0][0].set_ylabel("scaled return (random 0, expert 1)")
    axes[0][0].legend(fontsize=7, title="solid: ours, x: paper", title_fontsize=7)
    written = _save(fig, out, name)
    plt.close(fig)
    return written


def _curve(run: str) -> np.ndarray | None:
    """A run's training return per iteration, or None if its progress.csv is unreadable."""
    try:
        return pd.read_csv(Path(run) / "progress.csv").return_mean.to_numpy(dtype=float)
    except (OSError, ValueError, AttributeError, pd.errors.ParserError):
        return None


def _learning_curves(runs: pd.DataFrame, out: Path, plt: Any) -> list[Path]:
    written = []
    for task, g in runs[runs.algo != "bc"].groupby("task"):
        variants = sorted({(a, lam) for a, lam in zip(g.algo, g.causal_entropy, strict=True)})
        fig, axes = plt.subplots(1, len(variants), figsize=(3.5 * len(variants), 3),
                                 squeeze=False, sharey=True)  # fmt: skip
        for ax, (algo, lam) in zip(axes[0], variants, strict=True):
            sel = g[(g.algo == algo) & (g.causal_entropy == lam)]
            for k, gk in sel.groupby("trajectories"):
                curves = [c for c in map(_curve, gk.path) if c is not None and len(c)]
                if not curves:
                    continue
                n = min(len(c) for c in curves)
                arr = np.stack([c[:n] for c in curves])
                ax.plot(arr.mean(0), label=f"k={k} ({len(arr)} runs)", lw=1)
                ax.fill_between(np.arange(n), arr.min(0), arr.max(0), alpha=0.15)
            name = ALGO_NAMES[algo] + (f" λ={lam:g}" if lam else "")
            ax.set(title=f"{task} {name}", xlabel="iteration")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        axes[0][0].set_ylabel("true return (training batch)")
        written += _save(fig, out, f"curves_{task}")
        plt.close(fig)
    return written


def _expert_curves(results: Path, out: Path, plt: Any) -> list[Path]:
    """Each expert's training curve, with the paper's expert and random returns (Table 1)."""
    tasks = [t for t in TASKS if (results / "experts" / t / "progress.csv").exists()]
    if not tasks:
        return []
    paper = paper_results()
    ref = paper[paper.source == "Table 1"].set_index(["task", "algo"])["mean"]
    cols = min(3, len(tasks))
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, task in zip(axes.flat, tasks, strict=False):
        try:
            p = pd.read_csv(results / "experts" / task / "progress.csv")
            ax.plot(p.env_steps / 1e6, p.return_mean, lw=1, label="ours (training batch)")
        except (ValueError, AttributeError, pd.errors.EmptyDataError):
            ax.text(0.5, 0.5, "unreadable progress.csv", ha="center", transform=ax.transAxes)
        for who, style in (("expert", "--"), ("random", ":")):
            ax.axhline(ref[(task, who)], color="k", ls=style, lw=0.8, label=f"paper {who}")
        ax.set(title=f"{task} expert", xlabel="env steps (M)")
    for ax in axes.flat[len(tasks) :]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("true return")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    paths = _save(fig, out, "experts")
    plt.close(fig)
    return paths


def write_report(results: Path, out: Path | None = None, root: str = "runs") -> dict[str, Any]:
    """Write every table (Markdown, CSV, LaTeX), every figure and ``README.md`` to ``out``."""
    out = out or results / "report"
    out.mkdir(parents=True, exist_ok=True)
    got = collect(results, root)
    everything = got.runs
    runs = everything[everything.stale == ""].reset_index(drop=True)
    stale = everything[everything.stale != ""]
    t1, t2, t3 = table1(results), table2(runs), table3(runs)
    md1 = _write_table(out, "table1", t1.drop(columns=["random_mean", "expert_mean"]))
    md2 = _write_table(out, "table2", t2)
    atomic_write_bytes(out / "table3.csv", t3.to_csv(index=False).encode())
    md3 = _write_table(out, "table3_layout", table3_wide(t3[t3.task != "reacher"]))
    md3r = _write_table(out, "table3_reacher", table3_wide(t3[t3.task == "reacher"]))
    atomic_write_bytes(out / "runs.csv",
                       everything.drop(columns=["path"]).to_csv(index=False).encode())  # fmt: skip
    start = collect(results / ORDERING_ROOT).runs
    ordering = ordering_study(results, runs, start[start.stale == ""], t3)
    md_ordering = _write_table(out, "ordering", ordering) if len(ordering) else ""
    figs = figures(runs, t1, t3, results, out)
    bounds = _budget_bounds(t1)
    curves = budget_curves(runs[runs.task.isin(list(bounds))])
    budget = budget_table(curves, bounds)
    md_budget = (
        _write_table(out, "budget", budget) if len(budget) else "No run has budget curves yet."
    )
    figs += _budget_figure(curves, bounds, out)
    md_aggregate, agg_figs = _aggregates(runs, t1, out)
    figs += agg_figs
    cost = cost_table(results, runs)
    md_cost = _write_table(out, "cost", cost)
    sweeps, sweep_s = sweeps_table(results, root)
    md_sweeps = _write_table(out, "sweeps", sweeps) if len(sweeps) else "No sweep recorded."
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
        f"({_reasons(stale)}); `imitate run-all` reruns them.",
        "",
        "## Table 1: environments, random and expert performance",
        "",
        "As in the paper, the expert column is the return of the stored dataset's trajectories "
        "(the stochastic expert); 'expert scaled' is (ours - our random) / (paper expert - "
        "paper random), and 'expert training' is how long our expert trained.",
        "",
        md1,
        "",
        "## Table 2: budgets of FEM, GTAL and GAIL",
        "",
        md2,
        "",
        "## Table 3: learned policy performance (mean ± std across runs of per-run means)",
        "",
        md3,
        "",
        "Reacher, GAIL at each causal-entropy weight λ:",
        "",
        md3r,
        "",
        *(
            [
                "## Not in the paper: how much of the small-data cells the dataset order explains",
                "",
                "The paper's datasets store trajectories in the order they finished (a pool of W "
                "rollouts, SPEC.md section 1.2), so its first k favour episodes that ended early. "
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
        "Each run's score is (return - our random) / (paper expert - our random). Mean, "
        "median, interquartile mean and optimality gap over runs x tasks, per block and "
        "dataset-size level, and the probability that GAIL improves on each other algorithm "
        "(`aggregate.md`, `aggregate.png`).",
        "",
        md_aggregate,
        "",
        "## Compute: measured time per run, and the paper blocks at that rate",
        "",
        "Training seconds on one core per run at the paper's budget (the machine of the runs; "
        "see `results/benchmarks/`), and the core-hours a whole `run-all --preset paper` block "
        "of that task and algorithm takes at that rate.",
        "",
        md_cost,
        "",
        f"`run-all` invocations recorded in `{root}/sweeps/` (wall time, overlaps counted "
        f"once: {sweep_s / 3600:.2f} h; `running` means still running, or ended without a "
        "chance to say so, e.g. by SIGKILL, and then its span ends at its last update):",
        "",
        md_sweeps,
        "",
        "## Figures",
        "",
        *[f"![{p.stem}]({p.name})" for p in figs if p.suffix == ".png"],
        "",
    ]
    if got.problems:
        lines += ["## Skipped runs", "", *[f"- {p}" for p in got.problems], ""]
    atomic_write_bytes(out / "README.md", "\n".join(lines).encode())
    return {"runs": len(runs), "cells": cells, "problems": got.problems, "out": out}
