"""The Table 3 cells outside the paper's band: the cells owed a diagnosis.

The band is ``paper.paper_cells``'s: the paper's mean +/- the wider of 2 of its std and 5% of its
expert - random range.  ``imitate report`` lists these cells and ``imitate diagnose --all``
diagnoses each.  Light: no torch.
"""

from __future__ import annotations

import pandas as pd

from imitate.registry.algorithms import display
from imitate.report.tables import pm


def outside_band(t3: pd.DataFrame) -> pd.DataFrame:
    """Table 3's cells with runs whose mean is outside the paper's band, in Table 3's order.

    ``t3`` is ``with_scaled(table3(runs), table1(results))``.  Each such cell is owed a diagnosis
    (the band rule): ``imitate diagnose --all`` writes them, ``imitate report`` lists
    the cells.  A cell the paper has no number for (a plug-in's) is never outside.
    """
    sel = t3[(t3.runs > 0) & t3.within_band.eq(False)]
    return sel.reset_index(drop=True)


def outside_band_table(t3: pd.DataFrame) -> pd.DataFrame:
    """``outside_band`` as the report prints it: ours, the paper's, the band and scaled."""
    rows = []
    for r in outside_band(t3).itertuples():
        lam = f" λ={r.causal_entropy:g}" if r.task == "reacher" and r.algo == "gail" else ""
        rows.append({
            "task": r.task, "dataset size": r.trajectories, "algorithm": display(r.algo) + lam,
            "runs": r.runs, "ours": pm(r.mean, r.std), "paper": pm(r.paper_mean, r.paper_std),
            "band": f"± {r.band:.2f}", "ours - paper": f"{r.mean - r.paper_mean:+.2f}",
            "scaled (ours)": round(float(r.scaled), 3),
            "scaled (paper)": round(float(r.paper_scaled), 3),
        })  # fmt: skip
    return pd.DataFrame(rows)
