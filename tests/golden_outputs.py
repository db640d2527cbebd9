"""Golden outputs (issue 16): tiny runs whose files must stay byte-identical across refactors.

``python tests/golden_outputs.py --record`` writes ``tests/data/golden.json``: the sha256 of
``progress.csv`` and ``eval.json`` of every run below, and the machine they were made on.
``test_golden_outputs`` reruns them and compares, on the machines listed there.  A refactor must
change none of them; a fidelity fix that does bumps the algorithm's ``algo_version`` and
re-records, saying why.  ``--verify`` reruns them on this machine and, where every digest
matches, adds the machine to the list (exit 1 and the differing names otherwise).
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
GOLDEN = REPO / "tests" / "data" / "golden.json"
ALGOS = ("bc", "fem", "gtal", "gail")


def machine() -> dict[str, str]:
    """What the bytes depend on besides the code: CPU, Python and the numeric packages."""
    from imitate.runs import package_versions

    v = package_versions()
    # MuJoCo 4.1.0 changes the locomotion tasks' bytes against 4.0.1 (session 10), so the
    # simulator and its wrapper are part of the machine
    out = {"cpu": v.get("cpu", "unknown"), "machine": platform.machine()}
    return out | {k: v[k] for k in ("python", "torch", "numpy", "mujoco", "gymnasium")}


def machines(golden: dict) -> list[dict[str, str]]:
    """The machines a golden record holds (older records name one, as ``machine``)."""
    return golden.get("machines") or [golden["machine"]]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def produce(root: Path) -> dict[str, str]:
    """Run every golden job in ``root`` (a scratch results directory); name -> sha256."""
    from imitate.expert import train_expert
    from imitate.imitation import run, run_dir
    from imitate.tasks import TASKS

    mujoco = ("hopper", "halfcheetah", "walker", "ant", "reacher")
    for task in ("cartpole", "acrobot", *mujoco):
        for part in (f"data/{task}", f"experts/{task}"):
            shutil.copytree(REPO / "results" / part, root / part, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("checkpoint.pt"))  # fmt: skip
    out: dict[str, str] = {}
    jobs = [(t, a, k, s) for t in ("cartpole", "acrobot") for a in ALGOS for k in (1, 4)
            for s in (0, 1)]  # fmt: skip
    # every MuJoCo task with runs to do: their env steps (rollout.Sampler's) must not change
    jobs += [(t, "gail", 4, 0) for t in mujoco]
    for task, algo, k, seed in jobs:
        iters = 50 if algo == "bc" else (3 if task in mujoco else 5)
        batch = None if algo == "bc" else (5000 if task in mujoco else 1000)
        run(TASKS[task], algo, k, seed, root, iterations=iters, batch_size=batch)
        d = run_dir(root, task, algo, k, seed, 0.0)
        for name in ("progress.csv", "eval.json"):
            out[f"{task}/{algo}/k{k}/s{seed}/{name}"] = _digest(d / name)
    expert_root = root / "expert"
    train_expert(TASKS["cartpole"], expert_root, 0, iterations=3, batch_size=500)
    for name in ("progress.csv", "eval.json"):
        out[f"expert/cartpole/{name}"] = _digest(expert_root / "experts/cartpole" / name)
    return out


def main() -> None:
    """``--record``: write ``tests/data/golden.json``; ``--verify``: check this machine, add it."""
    if "--record" not in sys.argv and "--verify" not in sys.argv:
        raise SystemExit("usage: python tests/golden_outputs.py --record | --verify")
    with tempfile.TemporaryDirectory() as tmp:
        digests = produce(Path(tmp))
    if "--record" in sys.argv:
        record = {"machines": [machine()], "digests": digests}
        GOLDEN.write_text(json.dumps(record, indent=2) + "\n")
        print(f"{len(digests)} digests -> {GOLDEN}")
        return
    golden = json.loads(GOLDEN.read_text())
    changed = [k for k in digests if digests[k] != golden["digests"].get(k)]
    if changed or digests.keys() != golden["digests"].keys():
        raise SystemExit(f"{len(changed)} of {len(digests)} outputs differ here: {changed}")
    known = machines(golden)
    if machine() not in known:
        golden = {"machines": [*known, machine()], "digests": golden["digests"]}
        GOLDEN.write_text(json.dumps(golden, indent=2) + "\n")
    print(f"all {len(digests)} digests match on {machine()}")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
