"""BC with one ingredient changed, against the authors' BC: ``python scripts/bc_ablation.py``.

On the authors' own experts our BC scores above the authors' BC runs in 9 of the 15 classic and
Reacher cells (``results/report/versus_authors_same_experts.md``), with the same expert behind
both and, as far as their code reads, the same split, optimiser, steps, snapshot choice and
evaluation (docs/differences.md).  This script measures which change to our BC brings it to
theirs.  Each variant trains and evaluates BC exactly as ``imitate run bc`` does
(``stages.imitation.train_and_evaluate_bc``: the same seeds, dataset, steps, snapshot choice and
deterministic evaluation) with one ingredient changed, for the chosen cells and seeds, and its
runs are tested against the authors' runs of the cell (their raw results; Mann-Whitney U,
two-sided, as in the report's tables against the authors).  Variants:

- ``committed``: the committed runs of the cell as they are (their ``eval.json``; nothing is
  trained).
- ``standard``: BC trained again as the committed runs were.  A check on this harness: on the
  CPU that trained a committed run (its ``config.json``'s ``cpu_id``) it must repeat that run's
  ``eval.json`` mean exactly; on another CPU float32 training may round differently.
- ``raw-obs``: the policy's standardiser is never fitted, so it stays the identity and the net
  sees the env's raw observations (the runs fit it to the expert observations, Ho's
  ``--obsnorm_mode expertdata``).
- ``authors-obs``: the net sees the observation the authors' 2016 env gave, through the map
  their imported expert reads it with (Acrobot-v0's two angles, where Acrobot-v1 gives their
  cosines and sines; the other tasks' observations differ from theirs only by constant zeros,
  so the variant is refused there).  ``authors-raw-obs``: that, with the standardiser unfitted.
- ``steps=N``: N minibatch steps instead of the task's (validation at the task's interval and
  at the last step, as always).

Writes ``results/report/bc_ablation.md`` (``--out``) and, run by run as they finish, ``.csv``
beside it, from which an interrupted invocation resumes; nothing there feeds Table 3.
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from imitate.learn.bc import BCConfig, kept_step
from imitate.learn.nets import make_policy
from imitate.registry.authors import AUTHORS_EXPERTS, source_results
from imitate.registry.paper import paper_cells
from imitate.registry.tasks import UnknownTaskError, get_task
from imitate.report.reference import authors_runs
from imitate.report.tables import markdown_table
from imitate.report.versus import versus_authors
from imitate.sim.samplers import sampler_config
from imitate.stages.demos import Demos, dataset_file, load_demos
from imitate.stages.imitation import train_and_evaluate_bc
from imitate.store.runs import atomic_write_bytes, cpu_id, dataset_digest

DEFAULT_CELLS = "mountaincar:10,cartpole:4,acrobot:10"


def parse_cells(text: str) -> list[tuple[str, int]]:
    """``"mountaincar:10,cartpole:4"`` -> [("mountaincar", 10), ("cartpole", 4)]."""
    cells = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        task, sep, k = item.partition(":")
        if not sep or not k.isdigit() or int(k) <= 0:
            raise SystemExit(f"--cells: {item!r} is not TASK:K with K a positive integer")
        try:
            get_task(task)
        except UnknownTaskError as e:
            raise SystemExit(f"--cells: {e.args[0]}") from None
        cells.append((task, int(k)))
    if not cells:
        raise SystemExit("--cells names no cell")
    return cells


def parse_variant(name: str) -> tuple[str, int | None]:
    """A variant's name (``committed``, ``standard``, ``raw-obs``, ``authors-obs``,
    ``authors-raw-obs`` or ``steps=N``) -> (kind, N or None)."""
    if name in ("committed", "standard", "raw-obs", "authors-obs", "authors-raw-obs"):
        return name, None
    kind, _, n = name.partition("=")
    if kind == "steps" and n.isdigit() and int(n) > 0:
        return "steps", int(n)
    raise SystemExit(
        f"--variants: unknown variant {name!r} (committed, standard, raw-obs, authors-obs, "
        "authors-raw-obs or steps=N)"
    )


def cell_demos(root: Path, task_name: str, k: int) -> Demos:
    """The cell's dataset, read once for all its variants and seeds (training never writes it).

    Read again whenever the dataset file changes (its size or modification time).
    """
    try:
        st = dataset_file(root, task_name).stat()
    except OSError:  # no file: load_demos names the problem
        return load_demos(root, get_task(task_name), k)
    return _read_demos(root, task_name, k, (st.st_size, st.st_mtime_ns))


@functools.lru_cache(maxsize=2)
def _read_demos(root: Path, task_name: str, k: int, _stamp: tuple[int, int]) -> Demos:
    return load_demos(root, get_task(task_name), k)


def authors_obs_map(task: str, variant: str) -> str | None:
    """The observation map of an ``authors-*`` variant on ``task`` (None for other variants).

    The map the authors' imported expert reads today's observation through (Acrobot-v0's
    angles).  Every other task's observation differs from theirs only by constant zeros, so
    there the variant would be the standard one: refused, in one line.
    """
    if not parse_variant(variant)[0].startswith("authors-"):
        return None
    spec = AUTHORS_EXPERTS.get(task)
    if spec is None or spec.obs_map is None:
        raise SystemExit(f"--variants {variant}: {task}'s observation is already the "
                         "authors' (bar constant zeros), or they published no expert; "
                         "nothing to map")  # fmt: skip
    return spec.obs_map


def bc_run(root: Path, task_name: str, k: int, seed: int, variant: str) -> dict[str, Any]:
    """One BC run of ``variant``: its mean return, the step of the kept snapshot, its seed."""
    kind, n = parse_variant(variant)
    if kind == "committed":
        return committed_run(root, task_name, k, seed)
    task = get_task(task_name)
    torch.set_num_threads(1)
    demos = cell_demos(root, task_name, k)
    cfg = BCConfig(steps=n if kind == "steps" else task.bc_steps, eval_every=task.bc_eval_every)
    torch.manual_seed(seed)  # the fresh policy's weights, as ``imitate run`` seeds them
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete,
                         obs_map=authors_obs_map(task_name, variant))  # fmt: skip
    if kind.endswith("raw-obs"):
        # never fitted, the standardiser is the identity (learn.layers.Standardizer)
        policy.obsnorm.update = lambda x: None
    rows: list[dict[str, float]] = []
    _, ev = train_and_evaluate_bc(task, demos, seed, cfg, sampler_config(task, "gymnasium"),
                                  rows.append, policy)  # fmt: skip
    return {"task": task_name, "trajectories": k, "algo": "bc", "causal_entropy": 0.0,
            "variant": variant, "seed": seed, "mean_return": float(np.mean(ev.returns)),
            "kept_step": kept_step(rows)}  # fmt: skip


def _run_dir(root: Path, task: str, k: int, seed: int) -> Path:
    return root / "runs" / task / "bc" / f"trajs-{k}" / f"seed-{seed}"


def committed(root: Path, task: str, k: int, seed: int) -> tuple[float, str | None] | None:
    """The committed run's ``eval.json`` mean and the CPU that trained it, or None."""
    d = _run_dir(root, task, k, seed)
    try:
        mean = float(json.loads((d / "eval.json").read_text())["mean"])
        cfg = json.loads((d / "config.json").read_text())
    except (OSError, ValueError, KeyError):
        return None
    return mean, (cfg.get("versions") or {}).get("cpu_id")


def committed_run(root: Path, task: str, k: int, seed: int) -> dict[str, Any]:
    """A committed run as ``bc_run`` reports one: its mean and kept step, nothing trained."""
    c = committed(root, task, k, seed)
    if c is None:
        raise SystemExit(f"{_run_dir(root, task, k, seed)}: no finished run to read")
    prog = pd.read_csv(_run_dir(root, task, k, seed) / "progress.csv")
    return {"task": task, "trajectories": k, "algo": "bc", "causal_entropy": 0.0,
            "variant": "committed", "seed": seed, "mean_return": c[0],
            "kept_step": kept_step(prog.to_dict("records"))}  # fmt: skip


def check(runs: pd.DataFrame, root: Path, here: str | None) -> str:
    """How the ``standard`` runs of one cell compare with the committed runs, and on what CPU.

    Raises ``SystemExit`` if a run committed on this CPU is not repeated exactly: then this
    harness is not the runs' BC, and no variant of it says anything about theirs.
    """
    same = n = 0
    cpus = set()
    for r in runs.itertuples():
        c = committed(root, r.task, r.trajectories, r.seed)
        if c is None:
            continue
        mean, cpu = c
        if here is not None and cpu == here and mean != r.mean_return:
            raise SystemExit(f"{_run_dir(root, r.task, r.trajectories, r.seed)}: trained again "
                             f"on its own CPU it scores {r.mean_return}, not {mean}")  # fmt: skip
        cpus.add(cpu or "an unrecorded CPU")
        same, n = same + int(mean == r.mean_return), n + 1
    if not n:
        return "no committed runs"
    where = "this CPU" if cpus == {here} else ", ".join(sorted(cpus))
    return f"{same} of {n} repeated exactly (committed on {where})"


def table(runs: pd.DataFrame, root: Path) -> pd.DataFrame:
    """Per cell and variant: runs, mean +/- population std, the authors' cell, the test."""
    ref = authors_runs()
    paper = paper_cells()
    here = cpu_id()
    out = []
    for (task, k, variant), g in runs.groupby(["task", "trajectories", "variant"], sort=False):
        vs = versus_authors(g, ref, paper)
        theirs = ref[(ref.task == task) & (ref.trajectories == k) & (ref.algo == "bc")]
        m = g.mean_return
        out.append({
            "task": task, "k": k, "variant": variant, "runs": len(g),
            "ours": f"{m.mean():.2f} ± {m.std(ddof=0):.2f}",
            "kept snapshot (steps)": " ".join(str(s) for s in g.kept_step),
            "authors": (f"{theirs.mean_return.mean():.2f} ± {theirs.mean_return.std(ddof=0):.2f}"
                        f" [{len(theirs)}]") if len(theirs) else "none",  # fmt: skip
            "p (Mann-Whitney)": (f"{vs['p (Mann-Whitney)'].iloc[0]:.3f}" if len(vs) else "—"),
            "verdict": vs["verdict"].iloc[0] if len(vs) else "no authors' runs",
            "against the committed runs": check(g, root, here) if variant == "standard" else "",
        })  # fmt: skip
    return pd.DataFrame(out)


KEY = ["task", "trajectories", "variant", "seed"]


def collect(root: Path, cells: list[tuple[str, int]], variants: list[str], seeds: int,
            csv: Path) -> pd.DataFrame:  # fmt: skip
    """Every requested run: those ``csv`` holds already are reused, the others trained.

    ``csv`` is rewritten (atomically) after each trained run, so an interrupted invocation
    resumes where it stopped.  A row is reused only while its dataset is the one it ran on (its
    ``data_sha256``); rows of other cells stay in the file.  ``committed`` rows are read afresh.
    """
    try:
        old = pd.read_csv(csv).to_dict("records")
    except (OSError, ValueError):  # none yet, or unreadable: every run is trained
        old = []
    store = {tuple(r[c] for c in KEY): r for r in old
             if set(KEY) <= set(r) and r["variant"] != "committed"}  # fmt: skip
    digests = {t: dataset_digest(root, t) for t, _ in cells}
    plan = [(t, k, v, s) for t, k in cells for v in variants for s in range(seeds)]
    csv.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, (t, k, v, s) in enumerate(plan, 1):
        r = store.get((t, k, v, s))
        if r is None or r.get("data_sha256") != digests[t]:
            r = bc_run(root, t, k, s, v) | {"data_sha256": digests[t]}
            if v != "committed":
                store[(t, k, v, s)] = r
                atomic_write_bytes(csv, pd.DataFrame(list(store.values())).to_csv(
                    index=False).encode())  # fmt: skip
            print(f"[{i}/{len(plan)}] {t} k={k} {v} seed {s}: {r['mean_return']:.2f}",
                  flush=True)  # fmt: skip
        rows.append(r)
    committed_rows = [r for r in rows if r["variant"] == "committed"]
    atomic_write_bytes(csv, pd.DataFrame([*store.values(), *committed_rows]).to_csv(
        index=False).encode())  # fmt: skip
    return pd.DataFrame(rows)


def main() -> None:
    """Run the variants over the cells and seeds; write the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--experts", default="authors", choices=("ours", "authors", "paper-recipe"))
    ap.add_argument("--cells", default=DEFAULT_CELLS, help="TASK:K,... (default %(default)s)")
    ap.add_argument("--variants", default="committed,raw-obs")
    ap.add_argument("--seeds", type=int, default=7, help="seeds 0..N-1 (the paper's 7 runs)")
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--out", type=Path, default=None, help="default RESULTS/report/bc_ablation.md")
    args = ap.parse_args()
    if args.seeds <= 0:
        raise SystemExit(f"--seeds must be positive, got {args.seeds}")
    cells = parse_cells(args.cells)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        for task, _ in cells:
            authors_obs_map(task, v)  # also parses v
    root = source_results(args.results, args.experts)
    for task, _ in cells:
        if not (root / "data" / task).is_dir():
            raise SystemExit(f"{root / 'data' / task} does not exist: no {task} dataset there")
    out = args.out or args.results / "report" / "bc_ablation.md"
    runs = collect(root, cells, variants, args.seeds, out.with_suffix(".csv"))
    df = table(runs, root)
    cmd = (f"python scripts/bc_ablation.py --experts {args.experts} --cells {args.cells} "
           f"--variants {args.variants} --seeds {args.seeds}")  # fmt: skip
    text = (f"# BC with one ingredient changed, against the authors' BC\n\nRegenerate: `{cmd}` "
            f"(CPU {cpu_id() or 'unrecorded'}). Experts and data: `{root}`. ± is the population"
            " std of the per-run means, as Table 3's.\n\n" + markdown_table(df) + "\n")  # fmt: skip
    atomic_write_bytes(out, text.encode())
    print(text)


if __name__ == "__main__":
    main()
