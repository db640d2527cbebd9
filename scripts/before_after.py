"""Table 3 before and after a change: ``python scripts/before_after.py REV [--tasks ...]``.

Reads ``results/report/table3.csv`` as committed at REV (``git show``) and as it is now, and
writes ``results/report/before_after.md``: each cell's mean +/- std and run count before and
after, the paper's value, and whether each lies in the paper's band.
"""

from __future__ import annotations

import argparse
import io
import subprocess
from pathlib import Path

import pandas as pd

from imitate.report.tables import markdown_table
from imitate.store.runs import atomic_write_bytes


def _cell(r: pd.Series) -> str:
    if not r["runs"] or pd.isna(r["mean"]):
        return "not run"
    return f"{r['mean']:.2f} ± {r['std']:.2f} (n={int(r['runs'])})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("rev", help="git revision of the 'before' table3.csv")
    ap.add_argument("--tasks", default="cartpole,acrobot,mountaincar")
    ap.add_argument("--results", type=Path, default=Path("results"))
    args = ap.parse_args()
    rel = (args.results / "report" / "table3.csv").as_posix()
    old = pd.read_csv(io.StringIO(subprocess.run(["git", "show", f"{args.rev}:{rel}"],
                      capture_output=True, text=True, check=True).stdout))  # fmt: skip
    new = pd.read_csv(args.results / "report" / "table3.csv")
    keys = ["task", "trajectories", "algo", "causal_entropy"]
    m = old.merge(new, on=keys, suffixes=("_before", "_after"))
    m = m[m.task.isin(args.tasks.split(","))]
    rows = []
    for _, r in m.iterrows():
        b = {k: r[f"{k}_before"] for k in ("runs", "mean", "std")}
        a = {k: r[f"{k}_after"] for k in ("runs", "mean", "std")}
        rows.append(
            {
                "task": r.task,
                "k": int(r.trajectories),
                "algo": r.algo.upper(),
                "before": _cell(pd.Series(b)),
                "after": _cell(pd.Series(a)),
                "paper": f"{r.paper_mean_after:.2f} ± {r.paper_std_after:.2f}",
                "in band before": r.within_band_before,
                "in band after": r.within_band_after,
            }
        )
    df = pd.DataFrame(rows)
    text = (f"# Table 3 before ({args.rev}) and after\n\n"
            f"Regenerate: `python scripts/before_after.py {args.rev} --tasks {args.tasks}`.\n\n"
            + markdown_table(df) + "\n")  # fmt: skip
    atomic_write_bytes(args.results / "report" / "before_after.md", text.encode())
    print(text)


if __name__ == "__main__":
    main()
