"""Our runs of a cell against the authors' own runs of it (their raw results), run by run.

``versus_authors`` gives each cell with runs on both sides a two-sided Welch t-test and a
Mann-Whitney U test of the per-run means.  The verdict is Mann-Whitney's: per-run means of
these tasks are bounded and often tied at the task's ceiling (CartPole's 200), where a t-test's
normality does not hold and its p is undefined for two constant samples; the rank test needs
neither.  With few runs it is weak (one run of ours against seven of theirs never gives
p < .05), so the band stays the first test and the p-value says whether a miss is evidence.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

KEYS = ["task", "trajectories", "algo", "causal_entropy"]


def versus_authors(ours: pd.DataFrame, ref: pd.DataFrame, paper: pd.DataFrame) -> pd.DataFrame:
    """Per cell with runs on both sides: our runs against the authors', Welch and Mann-Whitney.

    ``ours`` has a row per run of ours (``mean_return``); ``paper`` is ``paper_cells()`` (its
    band).  Rows with no scipy installed carry no p-values.
    """
    try:
        from scipy import stats
    except ImportError:  # pragma: no cover - scipy comes with the stats extra
        stats = None
    rows = []
    band = paper.set_index(KEYS)["band"]
    for key, theirs in ref.groupby(KEYS):
        mine = ours[(ours[KEYS] == pd.Series(key, index=KEYS)).all(axis=1)]
        if mine.empty:
            continue
        a, b = mine.mean_return.astype(float).to_numpy(), theirs.mean_return.to_numpy()
        welch = mwu = float("nan")
        if stats is not None:
            if len(a) > 1 and (a.std() > 0 or b.std() > 0):
                with warnings.catch_warnings():
                    # scipy warns when a sample's spread is tiny beside its mean, as when every
                    # run reaches CartPole's 200: an exact zero variance, and a right p-value
                    warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
                    welch = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
            if not (np.all(a == a[0]) and np.all(b == a[0])):  # two identical constants: no test
                mwu = float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
            else:
                mwu = 1.0
        cut = band.get(key, float("nan"))
        rows.append(dict(zip(KEYS, key, strict=True)) | {
            "runs (ours)": len(a), "ours": a.mean(), "runs (authors)": len(b),
            "authors": b.mean(), "in band": bool(abs(a.mean() - b.mean()) <= cut),
            "p (Welch)": welch, "p (Mann-Whitney)": mwu,
            "verdict": _verdict(mwu),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _verdict(p: float) -> str:
    """Mann-Whitney's reading: differ at p < .05, or no evidence of a difference."""
    if np.isnan(p):
        return "no test"
    return "differ (p < .05)" if p < 0.05 else "no evidence of a difference"


def fmt_pvalues(df: pd.DataFrame) -> pd.DataFrame:
    """``versus_authors``'s table for print: p-values to 3 places ("—": none), means to 2."""
    out = df.copy()
    for c in out.columns:
        if c.startswith("p ("):
            out[c] = [("—" if np.isnan(v) else f"{v:.3f}") for v in out[c]]
        elif c in ("ours", "authors", "mean", "std", "mean_paper", "std_paper"):
            out[c] = [f"{v:,.2f}" for v in out[c]]
    return out


def versus_text(means: list[float], task: str, algo: str, k: int, lam: float) -> str | None:
    """These per-run means of a cell against the authors' own runs of it, for a diagnosis.

    None where the authors' raw results have no run of the cell (the locomotion tasks).
    """
    from imitate.registry.paper import paper_cells
    from imitate.report.reference import authors_runs

    key = dict(zip(KEYS, (task, k, algo, float(lam)), strict=True))
    ref = authors_runs()
    ref = ref[(ref[KEYS] == pd.Series(key)).all(axis=1)]
    if not means or ref.empty:
        return None
    ours = pd.DataFrame([key | {"mean_return": m} for m in means])
    row = versus_authors(ours, ref, paper_cells()).iloc[0]
    p = {c: "—" if np.isnan(row[c]) else f"{row[c]:.3f}" for c in ("p (Mann-Whitney)", "p (Welch)")}
    return (f"against the authors' own {len(ref)} runs of the cell (their raw results; their mean "
            f"{row['authors']:.2f}): Mann-Whitney p = {p['p (Mann-Whitney)']}, Welch p = "
            f"{p['p (Welch)']}: {row['verdict']}")  # fmt: skip
