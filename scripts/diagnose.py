"""What a Table 3 cell's runs did: ``python scripts/diagnose.py TASK ALGO K [--lam L]``.

For a cell outside the paper's band (issues 13 and 14 ask for a diagnosis, never a tuned
hyperparameter): each run's evaluation, its training-batch return at a few points of the
budget, the final policy entropy and (GAIL) discriminator accuracies, and the true returns of
the first k dataset trajectories the algorithm saw.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from imitate.runs import dataset_digest, recorded_staleness
from imitate.tasks import ALGO_VERSIONS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("task")
    ap.add_argument("algo")
    ap.add_argument("k", type=int)
    ap.add_argument("--lam", type=float, default=0.0)
    ap.add_argument("--results", type=Path, default=Path("results"))
    args = ap.parse_args()
    name = args.algo if not args.lam else f"{args.algo}-ent{args.lam:g}"
    cell = args.results / "runs" / args.task / name / f"trajs-{args.k}"
    with np.load(args.results / "data" / args.task / "demos.npz") as z:
        lengths, rewards = z["lengths"], z["rewards"]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    rets = np.add.reduceat(rewards, starts)[: args.k]
    print(
        f"{args.task} {name} k={args.k}: first-k dataset returns {np.round(rets, 1).tolist()} "
        f"(mean {rets.mean():.2f}), lengths {lengths[: args.k].tolist()}"
    )
    for run in sorted(cell.glob("seed-*")):
        if not (run / "eval.json").exists():
            print(f"  {run.name}: not finished")
            continue
        ev = json.loads((run / "eval.json").read_text())
        cfg = json.loads((run / "config.json").read_text())
        digest = dataset_digest(args.results, args.task)
        why = recorded_staleness(cfg, ALGO_VERSIONS.get(args.algo), digest)
        stale = f" [STALE: {why}]" if why else ""
        line = f"  {run.name}{stale}: eval {ev['mean']:.2f} +/- {ev['std']:.2f}"
        p = pd.read_csv(run / "progress.csv")
        if "return_mean" in p:
            marks = sorted({int(f * (len(p) - 1)) for f in (0.1, 0.25, 0.5, 0.75, 1.0)})
            line += "; batch return " + ", ".join(
                f"it{i}={p.return_mean.iloc[i]:.1f}" for i in marks
            )
            last = p.iloc[-1]
            line += f"; entropy {last.entropy:.3f}"
            if "disc_acc_expert" in p:
                line += (
                    f"; disc acc expert {last.disc_acc_expert:.2f} "
                    f"policy {last.disc_acc_policy:.2f}"
                )
        elif "val_score" in p:
            line += f"; best validation score {p.best_val_score.iloc[-1]:.4f}"
        print(line)


if __name__ == "__main__":
    main()
