"""The verdict: does it reproduce the paper?  The paper's headline, per task, in one small table.

The headline of Ho & Ermon (2016) is GAIL against BC at the smallest and the largest dataset
size: BC needs much data, GAIL does not.  Per task and size, ours, the paper's, both scaled to
the paper's random and expert returns (Table 1; 0 = random, 1 = expert), and whether ours lies
in the paper's band.  ``imitate report`` writes it to ``verdict.md`` and, with ``--readme``,
into the README between the two marker lines, so that the first screen is generated, not typed.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

START, END = "<!-- verdict: start (imitate report --readme) -->", "<!-- verdict: end -->"


def verdict_table(t3: pd.DataFrame) -> pd.DataFrame:
    """Per task: GAIL and BC at the smallest and largest size (λ = 0), ours beside the paper's."""
    from imitate.report.tables import pm

    rows = []
    for task in dict.fromkeys(t3.task):
        cells = t3[(t3.task == task) & (t3.causal_entropy.astype(float) == 0.0)]
        sizes = sorted(cells.trajectories.unique())
        for k in (sizes[0], sizes[-1]) if sizes else ():
            for algo in ("gail", "bc"):
                c = cells[(cells.trajectories == k) & (cells.algo == algo)]
                if c.empty:
                    continue
                r = c.iloc[0]
                ran = r.runs > 0
                rows.append({
                    "task": task, "k": int(k), "algo": algo.upper() if algo == "bc" else "GAIL",
                    "ours": f"{pm(r['mean'], r['std'])} [{int(r.runs)}]" if ran else "not run",
                    "paper": pm(r.paper_mean, r.paper_std),
                    "scaled (ours / paper)": (f"{r.scaled:.2f} / {r.paper_scaled:.2f}" if ran
                                              else f"— / {r.paper_scaled:.2f}"),
                    "in band": ("yes" if r.within_band else "**no**") if ran else "—",
                })  # fmt: skip
    return pd.DataFrame(rows)


def verdict_summary(t3: pd.DataFrame) -> str:
    """One line: how many Table 3 cells have runs, and how many of those are in the band."""
    ran = t3[t3.runs > 0]
    inside = int(ran.within_band.astype(bool).sum())
    return (f"{len(ran)} of the paper's {len(t3)} Table 3 cells have runs; {inside} of them "
            f"({100 * inside / max(len(ran), 1):.0f}%) lie in the paper's band.")  # fmt: skip


BLOCKS = {"classic control": ("cartpole", "acrobot", "mountaincar"),
          "MuJoCo locomotion": ("halfcheetah", "hopper", "walker", "ant"),
          "Humanoid": ("humanoid",), "Reacher": ("reacher",)}  # fmt: skip


def band_counts(t3: pd.DataFrame) -> pd.DataFrame:
    """Per block of the paper and algorithm: cells in the band / cells with runs / cells."""
    rows = []
    for block, tasks in BLOCKS.items():
        cells = t3[t3.task.isin(tasks)]
        row: dict[str, str] = {"block": block}
        for algo in dict.fromkeys(cells.algo):
            c = cells[cells.algo == algo]
            ran = c[c.runs > 0]
            row[algo.upper()] = f"{int(ran.within_band.astype(bool).sum())} / {len(ran)} / {len(c)}"
        rows.append(row)
    return pd.DataFrame(rows).fillna("—")


def write_readme_block(readme: Path, block: str) -> None:
    """Replace what lies between the verdict markers of ``readme`` with ``block``."""
    from imitate.store.runs import ImitateError, atomic_write_bytes

    text = readme.read_text()
    if START not in text or END not in text:
        raise ImitateError(f"{readme} has no verdict markers ({START} ... {END})")
    head, rest = text.split(START, 1)
    tail = rest.split(END, 1)[1]
    atomic_write_bytes(readme, f"{head}{START}\n{block.strip()}\n{END}{tail}".encode())
