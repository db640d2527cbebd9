"""The sampler at an earlier revision against the working tree: rate, and the same bytes or not.

Usage::

    python benchmarks/sampler_ab.py REV [--tasks hopper,walker,halfcheetah,reacher,ant]
                                        [--steps 10000] [--repeats 3]
                                        [--out results/benchmarks/sampler_ab.md]

A speed-up of the sampler must change no number (docs/speed.md).  This checks both halves at
once: ``git archive REV imitate`` is unpacked into a temporary folder, and each repeat samples
``--steps`` pairs from 16 envs with the task's committed expert, once with REV's ``imitate``
and once with the working tree's, each in a fresh process with one torch thread (the order
alternates repeat by repeat, so that a change in the machine's load falls on both).  Every
batch of REV is compared with the working tree's of the same seed by the sha256 of its fields.
Prints median env steps per second; not a test.  REV must have ``imitate.rollout.Sampler`` and
``imitate.harness.load_policy``.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FIELDS = ("obs", "acts", "rewards", "time", "lengths", "terminated", "final_obs")


def worker(task_name: str, steps: int, seed: int, policy: Path) -> None:
    """Sample one batch (after a warm-up one) and print its rate and digest as JSON."""
    import time

    import torch

    # The flat paths, which every revision answers: REV's own modules, or the layer folders'
    # through imitate._moved's aliases.
    from imitate.harness import load_policy
    from imitate.rollout import Sampler
    from imitate.tasks import get_task

    import imitate

    torch.set_num_threads(1)
    task = get_task(task_name)
    actor = load_policy(policy, task)[0].actor()
    sampler = Sampler(task, 16)
    sampler.sample(actor, seed=(seed, 99), min_steps=2000)
    t0 = time.perf_counter()
    batch = sampler.sample(actor, seed=(seed, 5), min_steps=steps)
    rate = batch.num_steps / (time.perf_counter() - t0)
    digest = hashlib.sha256(b"".join(getattr(batch, f).tobytes() for f in FIELDS)).hexdigest()
    print(json.dumps({"rate": rate, "digest": digest, "imitate": imitate.__file__}))


def _run(root: Path, task: str, steps: int, seed: int, policy: Path) -> dict:
    # root first on the path, so this process imports that tree's imitate, not the installed one
    env = os.environ | {"PYTHONPATH": str(root), "OMP_NUM_THREADS": "1",
                        "OPENBLAS_NUM_THREADS": "1", "IMITATE_QUIET": "1"}  # fmt: skip
    cmd = [sys.executable, __file__, "--worker", task, "--steps", str(steps),
           "--seed", str(seed), "--policy", str(policy)]  # fmt: skip
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=root)
    if proc.returncode:
        raise SystemExit(f"error: the sampler at {root} failed on {task}: "
                         f"{(proc.stderr.strip().splitlines() or ['?'])[-1]}")  # fmt: skip
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    if not Path(out["imitate"]).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"error: imported {out['imitate']}, not the tree at {root}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", nargs="?", help="git revision of the baseline sampler")
    ap.add_argument("--tasks", default="hopper,walker,halfcheetah,reacher,ant")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--results", type=Path, default=REPO / "results")
    ap.add_argument("--out", type=Path, default=REPO / "results/benchmarks/sampler_ab.md")
    ap.add_argument("--worker", metavar="TASK", help=argparse.SUPPRESS)
    ap.add_argument("--policy", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args.worker, args.steps, args.seed, args.policy)
    if not args.rev:
        raise SystemExit("error: name the baseline revision (e.g. HEAD~1)")
    sys.path.insert(0, str(REPO))
    from imitate.store.runs import atomic_write_bytes, cpu_model, git_revision, package_versions

    git = ["git", "-C", str(REPO)]
    try:
        cmd = [*git, "rev-parse", "--verify", f"{args.rev}^{{commit}}"]
        base = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()
    except subprocess.CalledProcessError:
        raise SystemExit(f"error: unknown revision {args.rev!r}") from None
    revision, versions = git_revision(), package_versions()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp)
        archive = subprocess.run([*git, "archive", base, "imitate"], capture_output=True,
                                 check=True).stdout  # fmt: skip
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(old, filter="data")
        for task in args.tasks.split(","):
            policy = (args.results / "experts" / task / "policy.pt").resolve()
            if not policy.exists():
                raise SystemExit(f"error: no committed expert for {task} ({policy})")
            rates: dict[str, list[float]] = {"base": [], "tree": []}
            same = True
            for rep in range(args.repeats):
                seed = args.seed + rep
                order = (("base", old), ("tree", REPO))
                got = {k: _run(root, task, args.steps, seed, policy)
                       for k, root in (order if rep % 2 == 0 else order[::-1])}  # fmt: skip
                for k in rates:
                    rates[k].append(got[k]["rate"])
                same &= got["base"]["digest"] == got["tree"]["digest"]
            b, t = (statistics.median(rates[k]) for k in ("base", "tree"))
            rows.append(f"| {task} | {b:,.0f} | {t:,.0f} | {t / b:.2f} | "
                        f"{'yes' if same else 'NO'} |")  # fmt: skip
            print(rows[-1], flush=True)
    text = "\n".join([
        "# The sampler at an earlier revision against the working tree (env steps per second)",
        "",
        f"Command: `python benchmarks/sampler_ab.py {args.rev} --tasks {args.tasks} --steps "
        f"{args.steps} --repeats {args.repeats}`; medians of {args.repeats} repeats, each side "
        "in a fresh process, alternated.",
        f"Machine: {cpu_model() or 'unknown CPU'}, {platform.platform()}.",
        f"Versions: {versions}; working tree at git revision {revision}; baseline {base}.",
        "Policy: each task's committed expert, 16 envs.", "",
        f"| task | {base[:7]} | working tree | speed-up | batches byte-identical |",
        "|---|---|---|---|---|", *rows, ""])  # fmt: skip
    atomic_write_bytes(args.out, text.encode())
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
