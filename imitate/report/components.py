"""The reward-component table of the locomotion GAIL cells, beside their expert's (no torch).

Reads the ``components.json`` that ``imitate components`` writes beside a run's ``eval.json``
and an expert's, for each expert source: ours, the authors' (``results/authors/``) and ours at
the authors' recipe (``results/paper-recipe/``).
A cell whose policy runs as fast as its expert but pays more control cost, or pushes more of
its actions past their bounds, has learned the data's actions, not only their return.
``recipe_table`` sets each task's three experts side by side: ours at the registry's recipe,
ours at the authors' (``results/paper-recipe/``) and the authors' own.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from imitate.report.tables import write_table

LOCOMOTION = ("halfcheetah", "hopper", "walker", "ant")
"""The locomotion tasks with an authors' expert (Humanoid's is not published)."""
PAPER_RECIPE_TASKS = ("halfcheetah", "hopper", "walker")
TERMS = ("reward_forward", "reward_ctrl", "reward_contact", "reward_survive")


def _row(path: Path) -> dict[str, str] | None:
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    row = {"episodes": str(rec["episodes"]), "return": f"{np.mean(rec['returns']):,.0f}"}
    for term in TERMS:
        v = rec["terms"].get(term)
        row[term.removeprefix("reward_")] = "—" if v is None else f"{np.mean(v):,.0f}"
    row["outside bounds"] = f"{100 * rec['outside_bounds']:.0f}%"
    row["mean |a|"] = f"{rec['mean_abs_action']:.2f}"
    return row


SOURCES = (("ours", ""), ("authors'", "authors"), ("paper recipe", "paper-recipe"))
"""Each expert source's label and results tree under ``results`` (``--experts``)."""


def components_table(results: Path) -> pd.DataFrame:
    """One row per expert and per GAIL seed-0 run with a ``components.json``, source by source."""
    rows = []
    for source, tree in SOURCES:
        root = results / tree if tree else results
        for task in LOCOMOTION:
            expert = _row(root / "experts" / task / "components.json")
            if expert is not None:
                rows.append({"task": task, "experts": source, "policy": "expert (stochastic)",
                             **expert})  # fmt: skip
            for run in sorted((root / "runs" / task / "gail").glob("trajs-*/seed-0"),
                              key=lambda d: int(d.parent.name.split("-")[1])):  # fmt: skip
                got = _row(run / "components.json")
                k = run.parent.name.split("-")[1]
                if got is not None:
                    rows.append({"task": task, "experts": source, "policy": f"GAIL k={k}", **got})
    return pd.DataFrame(rows)


def _net(expert: Path, task: str, source: str) -> str:
    """The expert's hidden layers and nonlinearity (``PAPER_RECIPES``' for the authors')."""
    from imitate.registry.authors import PAPER_RECIPES

    try:
        trpo = json.loads((expert / "config.json").read_text())["trpo"]
    except (OSError, ValueError, KeyError, TypeError):
        trpo = PAPER_RECIPES[task] if source == "authors'" else None
    if not trpo or "hidden" not in trpo:
        return "—"
    return f"{'-'.join(str(h) for h in trpo['hidden'])} {trpo.get('nonlin', 'tanh')}"


def recipe_table(results: Path) -> pd.DataFrame:
    """Each task's experts at the registry's recipe, at the paper's, and the authors' own.

    Per expert: its net, the deterministic return (``eval.json``, 50 episodes), the stochastic
    return it made its dataset with and how much of the deterministic it keeps
    (``components.json``), and the stochastic policy's share of action components outside the
    bounds and mean |a|.  Only tasks with a paper-recipe expert have rows.
    """
    rows = []
    for task in PAPER_RECIPE_TASKS:
        if not (results / "paper-recipe" / "experts" / task / "eval.json").exists():
            continue
        for source, tree in SOURCES:
            expert = (results / tree if tree else results) / "experts" / task
            row = {"task": task, "expert": source, "net": _net(expert, task, source)}
            try:
                det = json.loads((expert / "eval.json").read_text())
                row["deterministic"] = f"{det['mean']:,.0f} ± {det['std']:,.0f}"
            except (OSError, ValueError, KeyError):
                det, row["deterministic"] = None, "not run"
            try:
                rec = json.loads((expert / "components.json").read_text())
            except (OSError, ValueError):
                rec = None
            if rec is None or rec.get("deterministic"):
                row.update(dict.fromkeys(("stochastic", "kept", "outside bounds", "mean |a|"), "—"))
            else:
                mean = float(np.mean(rec["returns"]))
                row["stochastic"] = f"{mean:,.0f}"
                # a share of a positive return only (an untrained expert's is not one)
                row["kept"] = f"{mean / det['mean']:.0%}" if det and det["mean"] > 0 else "—"
                row["outside bounds"] = f"{100 * rec['outside_bounds']:.0f}%"
                row["mean |a|"] = f"{rec['mean_abs_action']:.2f}"
            rows.append(row)
    return pd.DataFrame(rows)


def components_sections(results: Path, out: Path) -> list[str]:
    """The report's reward-component and expert-recipe sections (none without their files)."""
    sections = (
        ("components", components_table(results),
         "Reward components of the locomotion GAIL cells, beside their expert's",
         "Per episode, the env's own reward terms (Gymnasium's `info`), summed and averaged, and "
         "the share of action components outside the action bounds (`imitate components`; the "
         "expert acts stochastically, as when it made its dataset, a run by its mean):"),
        ("expert_recipes", recipe_table(results), "Our stage 1 at the authors' recipe",
         "Each task's expert at the registry's recipe (ours), at the authors' (`--experts "
         "paper-recipe`: 1×50 leaky-ReLU nets on 2,000-step episodes) and the authors' own: the "
         "deterministic return on today's env (50 episodes), the stochastic policy's return, "
         "which made the dataset, and how much of the deterministic one it keeps, and how hard "
         "it acts (`imitate components`, 5 episodes). Whether our pipeline run their way gives "
         "their data:"),
    )  # fmt: skip
    lines: list[str] = []
    for name, table, heading, text in sections:
        if len(table):
            lines += [f"## {heading}", "", text, "", write_table(out, name, table), ""]
    return lines
