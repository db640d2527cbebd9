"""Tables 1-3 from the run files (no torch), and the Markdown / CSV / LaTeX writers.

A Table 3 cell is, as in the camera-ready appendix, the mean over runs of each run's mean
return, +/- the population std across runs of those per-run means (a cell of one run: that
run's std over its evaluation rollouts, marked so).  Cells run with fewer runs or a
smaller budget than the paper are flagged; cells not run say so, never zero.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.algorithms import BUILTIN, display
from imitate.registry.paper import paper_cells, paper_results
from imitate.registry.tasks import ALGO_VERSIONS, TASKS
from imitate.store.runs import (
    atomic_write_bytes,
    dataset_digest,
    file_sha256,
    recorded_staleness,
)

RUN_KEYS = ("task", "algo", "trajectories", "seed", "causal_entropy")


ALGO_NAMES = {n: spec.display for n, spec in BUILTIN.items()}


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
        if not (run / "eval.json").exists():
            continue  # in progress (its config.json may be mid-rewrite: not read)
        try:
            cfg = json.loads(cfg_path.read_text())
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
            return_std=float(returns.std()),  # over this run's rollouts, population (ddof 0)
            episodes=len(returns),
            iterations=trpo.get("iterations", cfg.get("bc", {}).get("steps")),
            batch_size=trpo.get("batch_size"),
            env_steps=float(ev.get("env_steps", 0)),
            wall_s=_wall_seconds(run, ev),
            path=str(run),
        )
        rows.append(row)
    cols = [*RUN_KEYS, "stale", "mean_return", "return_std", "episodes", "iterations", "batch_size",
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
            row[f"{who} (ours)"] = pm(mine["mean"], mine["std"]) if mine else "not run"
            row[f"{who} (paper)"] = pm(p["mean"], p["std"])
            row[f"{who}_mean"] = mine["mean"] if mine else np.nan
        # (our expert - our random) / (paper expert - paper random).
        span = paper.loc[(name, "expert")]["mean"] - paper.loc[(name, "random")]["mean"]
        scaled = (row["expert_mean"] - row["random_mean"]) / span
        row["expert scaled (ours vs paper)"] = "not run" if np.isnan(scaled) else f"{scaled:.3f}"
        row["expert (authors', today's env)"] = _authors_expert(results / "authors", name)
        training, stale = _expert_training(results, name)
        row["expert training (ours)"] = training
        gain = expert_gain(results / "experts" / name / "progress.csv")
        row["expert gain, last 100 its"] = "—" if gain is None else f"{100 * gain:+.1f}%"
        if ours and stale:
            row["expert (ours)"] += " (dataset of an earlier expert)"
        rows.append(row)
    return pd.DataFrame(rows)


def _authors_expert(root: Path, task: str) -> str:
    """The authors' imported expert: its dataset's return, else its 50 stochastic episodes."""
    for path, key in ((root / "data" / task / "table1.json", "expert"),
                      (root / "experts" / task / "eval.json", "stochastic")):  # fmt: skip
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            rec = json.loads(path.read_text())[key]
            return pm(rec["mean"], rec["std"])
    return "not imported"


def expert_gain(progress: Path, span: int = 100, window: int = 20) -> float | None:
    """Relative rise of an expert's training-batch return over its last ``span`` iterations.

    The mean ``return_mean`` of the last ``window`` iterations against that of the ``window``
    iterations ``span`` earlier, over the latter's magnitude (the expert-training rule: train on
    while this exceeds 3% per 100 iterations).  None: no progress, or too few rows.
    """
    try:
        r = pd.read_csv(progress)["return_mean"].to_numpy(dtype=float)
    except (OSError, ValueError, KeyError, pd.errors.EmptyDataError):
        return None
    if len(r) < span + window:
        return None
    late, early = r[-window:].mean(), r[-span - window : -span].mean()
    return float((late - early) / abs(early)) if early else None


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


def table3(runs: pd.DataFrame) -> pd.DataFrame:
    """Every Table 3 cell of the paper: ours (mean +/- std across runs), the paper's, flags.

    A plug-in algorithm with runs gets a row per task and dataset size too, with no paper value.
    """
    rows = []
    for p in paper_cells().itertuples():
        rows.append(
            _table3_cell(
                runs,
                p.task,
                int(p.trajectories),
                p.algo,
                float(p.causal_entropy),
                float(p.mean),
                float(p.std) if pd.notna(p.std) else np.nan,
                p.band,
            )
        )
    for algo in sorted(set(runs.algo) - set(BUILTIN)):
        for task in dict.fromkeys(runs[runs.algo == algo].task):
            for k in TASKS[task].dataset_sizes:
                rows.append(_table3_cell(runs, task, k, algo, 0.0, np.nan, np.nan, np.nan))
    return pd.DataFrame(rows)


def _table3_cell(runs: pd.DataFrame, task: str, k: int, algo: str, lam: float,
                 paper_mean: float, paper_std: float, band: float) -> dict[str, Any]:  # fmt: skip
    t = TASKS[task]
    sel = runs[(runs.task == task) & (runs.algo == algo) & (runs.trajectories == k)
               & np.isclose(runs.causal_entropy.astype(float), lam)]  # fmt: skip
    means = sel.mean_return.to_numpy(dtype=float)
    paper_budget = t.bc_steps if algo == "bc" else t.imitation_iters
    flags = []
    if len(means) and len(means) < t.seeds:
        flags.append(f"{len(means)}/{t.seeds} runs")
    if len(sel) and (
        (sel.iterations < paper_budget).any()
        or (algo != "bc" and (sel.batch_size < t.steps_per_iter).any())
    ):
        flags.append("smaller budget")  # fmt: skip
    inside = bool(abs(means.mean() - paper_mean) <= band) if len(means) and band == band else None
    # The ± is the population std across runs of the per-run means (protocol §7; the
    # camera-ready's 7 or 5 runs a cell). A cell of one run has no such spread, and "± 0.00" would
    # read as a perfectly repeatable cell; it shows that run's std over its evaluation rollouts
    # instead, marked "± over N rollouts" (not the same quantity as the paper's ±).
    if len(means) == 1:
        n = int(sel.episodes.iloc[0])
        std, std_over = float(sel.return_std.iloc[0]), f"{n} rollout{'s' * (n != 1)}"
    else:
        std, std_over = (float(means.std()), "runs") if len(means) else (np.nan, "")
    return {
        "task": task, "trajectories": k, "algo": algo, "causal_entropy": lam, "runs": len(means),
        "mean": float(means.mean()) if len(means) else np.nan,
        "std": std, "std_over": std_over,
        "paper_mean": paper_mean, "paper_std": paper_std,
        "flags": "; ".join(flags) if len(means) else "not run",
        "band": band, "within_band": inside,
    }  # fmt: skip


def stale_reasons(stale: pd.DataFrame) -> str:
    """How many stale runs, by reason, in words."""
    counts = stale.stale.value_counts()
    return ", ".join(f"{n} {why}" for why, n in counts.items()) or "none"


def pm(mean: float, std: float) -> str:
    """``mean ± std``, or "not run"."""
    if pd.isna(mean):
        return "not run"
    return f"{mean:.2f}" if pd.isna(std) else f"{mean:.2f} ± {std:.2f}"


def table3_wide(t3: pd.DataFrame) -> pd.DataFrame:
    """The appendix layout: one row per task and size, ours | paper per algorithm."""
    rows = []
    for (task, k), g in t3.groupby(["task", "trajectories"], sort=False):
        row: dict[str, Any] = {"task": task, "dataset size": k}
        for r in g.itertuples():
            name = display(r.algo) + (f" λ={r.causal_entropy:g}" if task == "reacher"
                                         and r.algo == "gail" else "")  # fmt: skip
            ours = pm(r.mean, r.std) + (
                f" (n={r.runs})" if r.runs > 1 else f" (n=1; ± over {r.std_over})" if r.runs else ""
            )
            ours += f" [{r.flags}]" if r.flags and r.flags != "not run" else ""
            ours += (" ✓" if r.within_band else " ✗") if r.runs and r.algo in BUILTIN else ""
            row[f"{name} (ours)"] = ours
            row[f"{name} (paper)"] = (pm(r.paper_mean, r.paper_std) if r.algo in BUILTIN
                                      else "—")  # a plug-in: no paper number  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def write_table(out: Path, name: str, df: pd.DataFrame) -> str:
    """Write ``df`` as NAME.md, .csv and .tex in ``out``; returns the Markdown."""
    md = df.to_markdown(index=False) if _has_tabulate() else markdown_table(df)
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


def markdown_table(df: pd.DataFrame) -> str:
    """A Markdown table of ``df`` without the optional ``tabulate``."""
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
