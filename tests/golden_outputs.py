"""Golden outputs (issue 16): tiny runs whose files must stay byte-identical across refactors.

``python tests/golden_outputs.py --record`` writes ``tests/data/golden.json``: the sha256 of
``progress.csv`` and ``eval.json`` of every run below, and the machine they were made on.
``test_golden_outputs`` reruns them and compares.  A refactor must change none of them; a
fidelity fix that does bumps the algorithm's ``algo_version`` and re-records, saying why.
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
    import numpy
    import torch

    from imitate.runs import cpu_model

    cpu = cpu_model() or "unknown"
    return {"cpu": cpu, "machine": platform.machine(), "python": platform.python_version(),
            "torch": torch.__version__, "numpy": numpy.__version__}  # fmt: skip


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
    """``--record``: write ``tests/data/golden.json`` from this checkout."""
    if "--record" not in sys.argv:
        raise SystemExit("usage: python tests/golden_outputs.py --record")
    with tempfile.TemporaryDirectory() as tmp:
        digests = produce(Path(tmp))
    GOLDEN.write_text(json.dumps({"machine": machine(), "digests": digests}, indent=2) + "\n")
    print(f"{len(digests)} digests -> {GOLDEN}")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
