"""Figure 1 (a) classic, (b) MuJoCo; Reacher's study; learning and expert curves (no torch)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from imitate.registry.algorithms import BUILTIN, color, display
from imitate.registry.paper import (
    CLASSIC,
    LOCOMOTION,
    paper_results,
    paper_scale,
    table3_scale,
    to_table3,
)
from imitate.registry.tasks import TASKS
from imitate.report.curves import budget_figure


def scaled_points(runs: pd.DataFrame, scale: tuple[float, float]) -> pd.DataFrame:
    """Per dataset size of ``runs`` (one task and method): scaled mean, std and run count.

    ``scale``: Table 3's (zero, span) of the task (``table3_scale``).

    The std is the population std across runs (ddof 0), the same spread as Table 3's ± (protocol
    section 7); one run has none (0).
    """
    s = pd.Series(to_table3(runs.mean_return.to_numpy(dtype=float), scale), index=runs.index)
    g = s.groupby(runs.trajectories)
    return pd.DataFrame({"mean": g.mean(), "std": g.std(ddof=0), "count": g.count()})


def save_figure(fig: Any, out: Path, name: str) -> list[Path]:
    """Save ``fig`` as ``out/NAME.png`` and ``.pdf``; returns the paths."""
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

    # a hyphen, not U+2212, which the default font may lack: "-0.2" must not read "0.2"
    matplotlib.rcParams["axes.unicode_minus"] = False
    out.mkdir(parents=True, exist_ok=True)
    scale = table3_scale(t1)
    colors = _colors(runs)
    written = _figure1(runs, t3, scale, colors, out, "figure1", "solid: ours, x: paper", plt)
    reacher = runs[runs.task == "reacher"]
    if len(reacher) and "reacher" in scale:  # Reacher's causal-entropy study
        fig, ax = plt.subplots(figsize=(4, 3))
        paper = t3[t3.task == "reacher"]
        for i, ((algo, lam), g) in enumerate(reacher.groupby(["algo", "causal_entropy"])):
            m = scaled_points(g, scale["reacher"])
            label = "BC" if algo == "bc" else f"GAIL λ={lam:g}"
            c = f"C{i}"
            ax.errorbar(m.index, m["mean"], m["std"], marker="o", capsize=2, label=label, color=c)
            pp = paper[(paper.algo == algo) & (paper.causal_entropy.astype(float) == float(lam))]
            ax.plot(pp.trajectories, to_table3(pp.paper_mean.to_numpy(), paper_scale("reacher")),
                    "x--", color=c, alpha=0.6, ms=5)  # fmt: skip
        ax.set(xlabel="expert trajectories", title="reacher",
               ylabel="scaled as Table 3 (0 random, 1 the paper's expert)")  # fmt: skip
        ax.legend(fontsize=7, title="o: ours, x: paper", title_fontsize=7)
        written += save_figure(fig, out, "figure_reacher")
        plt.close(fig)
    written += _learning_curves(runs, out, plt)
    written += _expert_curves(results, out, plt)
    return written


def _colors(runs: pd.DataFrame) -> dict[str, str]:
    """Each algorithm's line colour: the built-in four, then plug-ins by name."""
    return {a: color(a) for a in [*BUILTIN, *sorted(set(runs.algo) - set(BUILTIN))]}


def _figure1(runs: pd.DataFrame, t3: pd.DataFrame, scale: dict[str, tuple[float, float]],
             colors: dict[str, str], out: Path, prefix: str, legend: str,
             plt: Any) -> list[Path]:  # fmt: skip
    """``PREFIXa`` (classic control) and ``PREFIXb`` (MuJoCo locomotion), the paper's split."""
    written: list[Path] = []
    for part, group in (("a", CLASSIC), ("b", LOCOMOTION)):
        tasks = [t for t in group if t in scale and (runs.task == t).any()]
        written += _scaled_panels(runs, t3, scale, tasks, colors, out, prefix + part, plt, legend)
    return written


def source_figure1(runs: pd.DataFrame, t1: pd.DataFrame, t3: pd.DataFrame, out: Path,
                   prefix: str, label: str) -> list[Path]:  # fmt: skip
    """Figure 1 of another expert source's runs (``PREFIXa``, ``PREFIXb``), the paper's x beside.

    ``runs``, ``t1`` and ``t3`` are that source's (``results/authors/``'s, say), so every point
    is on its own Table 1's scale, which is Table 3's: (return - our random) / (the paper's
    expert - the paper's random).  ``label`` names the solid lines in the legend.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matplotlib.rcParams["axes.unicode_minus"] = False
    out.mkdir(parents=True, exist_ok=True)
    return _figure1(runs, t3, table3_scale(t1), _colors(runs), out, prefix,
                    f"solid: {label}\nx: paper", plt)  # fmt: skip


def budget_figure_files(
    curves: pd.DataFrame, bounds: dict[str, tuple[float, float]], out: Path
) -> list[Path]:
    """The budget-curve figure (``budget_curves.png/.pdf``), if any run has curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = budget_figure(curves, bounds, plt)
    if fig is None:
        return []
    written = save_figure(fig, out, "budget_curves")
    plt.close(fig)
    return written


def _scaled_panels(runs: pd.DataFrame, t3: pd.DataFrame, scale: dict[str, tuple[float, float]],
                   tasks: list[str], colors: dict[str, str], out: Path, name: str,
                   plt: Any, legend: str) -> list[Path]:  # fmt: skip
    """Scaled return against dataset size, a panel per task; points carry their run counts."""
    if not tasks:
        return []
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3), squeeze=False)
    low = -0.2
    for ax, task in zip(axes[0], tasks, strict=True):
        for algo, c in colors.items():
            sel = runs[(runs.task == task) & (runs.algo == algo)]
            if len(sel):
                g = scaled_points(sel, scale[task])  # Table 3's own scale
                low = float(np.nanmin([low, *(g["mean"] - g["std"].fillna(0)).tolist()]))
                ax.plot(g.index, g["mean"], "-o", color=c, label=display(algo), ms=3)
                ax.fill_between(g.index, g["mean"] - g["std"], g["mean"] + g["std"],
                                color=c, alpha=0.2)  # fmt: skip
                for k, r in g.iterrows():  # [n/N runs] where fewer than the paper's
                    if r["count"] < TASKS[task].seeds:
                        ax.annotate(f"{int(r['count'])}/{TASKS[task].seeds}", (k, r["mean"]),
                                    fontsize=7, color=c, xytext=(2, 2),
                                    textcoords="offset points")  # fmt: skip
            pp = t3[(t3.task == task) & (t3.algo == algo)]
            unit = to_table3(pp.paper_mean.to_numpy(), paper_scale(task))
            ax.plot(pp.trajectories, unit, "x--", color=c, alpha=0.6, ms=5)
            low = float(np.nanmin([low, *unit.tolist()]))
        # every point on the axis: FEM and GTAL on Ant fall far below random
        ax.set(title=task, xlabel="expert trajectories", ylim=(min(-0.2, low - 0.1), 1.2))
        low = -0.2
    axes[0][0].set_ylabel("scaled as Table 3 (0 random, 1 the paper's expert)")
    axes[0][0].legend(fontsize=7, title=legend, title_fontsize=7)
    written = save_figure(fig, out, name)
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
            name = display(algo) + (f" λ={lam:g}" if lam else "")
            ax.set(title=f"{task} {name}", xlabel="iteration")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        axes[0][0].set_ylabel("true return (training batch)")
        written += save_figure(fig, out, f"curves_{task}")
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
    paths = save_figure(fig, out, "experts")
    plt.close(fig)
    return paths
