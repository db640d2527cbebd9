"""The reward-component table of the locomotion GAIL cells, beside their expert's (no torch).

Reads the ``components.json`` that ``imitate components`` writes beside a run's ``eval.json``
and an expert's, for our experts and, where imported, the authors' (``results/authors/``).
A cell whose policy runs as fast as its expert but pays more control cost, or pushes more of
its actions past their bounds, has learned the data's actions, not only their return.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

LOCOMOTION = ("halfcheetah", "hopper", "walker", "ant")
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


def components_table(results: Path) -> pd.DataFrame:
    """One row per expert and per GAIL seed-0 run with a ``components.json``, ours then theirs."""
    rows = []
    for source, root in (("ours", results), ("authors'", results / "authors")):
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
