"""The verdict: does it reproduce the paper?  The paper's headline, per task, in one small table.

The headline of Ho & Ermon (2016) is GAIL against BC at the smallest and the largest dataset
size: BC needs much data, GAIL does not.  Per task and size, ours, the paper's, both scaled to
the paper's random and expert returns (Table 1; 0 = random, 1 = expert), and whether ours lies
in the paper's band; beside it, the same cell on the authors' own experts' data where those have
run (``--experts authors``), which tells a miss of our expert from a miss of our algorithm
(docs/differences.md).  ``imitate report`` writes it to ``verdict.md`` and, with ``--readme``,
into the README between the two marker lines, so that the first screen is generated, not typed.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

START, END = "<!-- verdict: start (imitate report --readme) -->", "<!-- verdict: end -->"


AUTHORS_COLUMN = "on the authors' experts"


Flights = dict[tuple[str, str, int], str]
"""``accounting.in_flight_cells``: per (task, algo, k), what of the cell is in flight."""


def _not_run(flights: Flights | None, task: str, algo: str, k: int) -> str:
    """The text of a cell with no finished run: "not run", and what of it is in flight."""
    now = (flights or {}).get((task, algo, k))
    return f"not run; {now}" if now else "not run"


def _on_authors(authors: pd.DataFrame, task: str, k: int, algo: str,
                flights: Flights | None = None) -> str:  # fmt: skip
    """The cell on the authors' experts' data: ``mean ± std [n], in band`` or ``**outside**``.

    "—" where the authors published no expert for the task, "not run" where none has run
    (with what is in flight, from ``flights``).
    """
    from imitate.registry.authors import AUTHORS_EXPERTS
    from imitate.report.tables import pm

    if task not in AUTHORS_EXPERTS:
        return "—"
    c = authors[(authors.task == task) & (authors.trajectories == k) & (authors.algo == algo)
                & (authors.causal_entropy.astype(float) == 0.0)]  # fmt: skip
    if not len(c) or not c.iloc[0].runs:
        return _not_run(flights, task, algo, k)
    r = c.iloc[0]
    where = "in band" if r.within_band else "**outside**"
    return f"{pm(r['mean'], r['std'])} [{int(r.runs)}], {where}"


def verdict_table(t3: pd.DataFrame, authors: pd.DataFrame | None = None,
                  flights: Flights | None = None,
                  authors_flights: Flights | None = None) -> pd.DataFrame:  # fmt: skip
    """Per task: GAIL and BC at the smallest and largest size (λ = 0), ours beside the paper's.

    ``authors``: Table 3 on the authors' experts (the same frame as ``t3``, from
    ``results/authors/``); when given, each cell's value there is a last column.
    ``flights`` / ``authors_flights``: the runs in flight of each source; a cell with no
    finished run says how far its furthest one has come (never a value of Table 3).
    """
    from imitate.report.tables import pm

    rows = []
    for task in dict.fromkeys(t3.task):
        cells = t3[(t3.task == task) & (t3.causal_entropy.astype(float) == 0.0)]
        sizes = sorted(cells.trajectories.unique())
        for k in dict.fromkeys((sizes[0], sizes[-1])) if sizes else ():  # one size: one row
            for algo in ("gail", "bc"):
                c = cells[(cells.trajectories == k) & (cells.algo == algo)]
                if c.empty:
                    continue
                r = c.iloc[0]
                ran = r.runs > 0
                rows.append({
                    "task": task, "k": int(k), "algo": algo.upper() if algo == "bc" else "GAIL",
                    "ours": (f"{pm(r['mean'], r['std'])} [{int(r.runs)}]" if ran
                             else _not_run(flights, task, algo, int(k))),
                    "paper": pm(r.paper_mean, r.paper_std),
                    "scaled (ours / paper)": (f"{r.scaled:.2f} / {r.paper_scaled:.2f}" if ran
                                              else f"— / {r.paper_scaled:.2f}"),
                    "in band": ("yes" if r.within_band else "**no**") if ran else "—",
                    **({AUTHORS_COLUMN: _on_authors(authors, task, int(k), algo, authors_flights)}
                       if authors is not None else {}),
                })  # fmt: skip
    return pd.DataFrame(rows)


def verdict_summary(t3: pd.DataFrame, authors: pd.DataFrame | None = None) -> str:
    """How many Table 3 cells have runs and how many of those are in the band (and on theirs)."""
    ran = t3[t3.runs > 0]
    inside = int(ran.within_band.astype(bool).sum())
    text = (f"{len(ran)} of the paper's {len(t3)} Table 3 cells have runs; {inside} of them "
            f"({100 * inside / max(len(ran), 1):.0f}%) lie in the paper's band.")  # fmt: skip
    if authors is None:
        return text
    theirs = authors[authors.runs > 0]
    t_in = int(theirs.within_band.astype(bool).sum())
    cells = "cell has" if len(theirs) == 1 else "cells have"
    return (f"{text} On the authors' experts' data (their published snapshots, datasets "
            f"sampled by the paper's rule), {len(theirs)} {cells} runs; {t_in} of them "
            f"({100 * t_in / max(len(theirs), 1):.0f}%) lie in the band.")  # fmt: skip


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
