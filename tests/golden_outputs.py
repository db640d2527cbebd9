"""Golden outputs: tiny runs whose files must stay byte-identical across refactors.

``python tests/golden_outputs.py --record`` writes ``tests/data/golden.json``: the sha256 of
``progress.csv`` and ``eval.json`` of every run below, and the machine they were made on.
``test_golden_outputs`` reruns them and compares, on the machines listed there.  A refactor must
change none of them; a fidelity fix that does bumps the algorithm's ``algo_version`` and
re-records, saying why (which drops every other machine's record: they are stale).
``--verify`` reruns them on this machine and, where every digest matches a record, adds the
machine to it (exit 1 and the differing names otherwise).

Another CPU can give other bytes from the same code (an AMD EPYC does), so the file
holds one record per set of bytes.  ``--add`` records this machine's own set beside the others,
at the current revision, where none matches; run it only at a revision whose golden test passes
on a listed machine, so that the new set is the same code's output.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
GOLDEN = REPO / "tests" / "data" / "golden.json"
ALGOS = ("bc", "fem", "gtal", "gail")
MUJOCO = ("hopper", "halfcheetah", "walker", "ant", "reacher")


def machine() -> dict[str, str]:
    """What the bytes depend on besides the code: CPU, Python and the numeric packages."""
    from imitate.store.runs import package_versions

    v = package_versions()
    # MuJoCo 4.1.0 changes the locomotion tasks' bytes against 4.0.1, so the
    # simulator and its wrapper are part of the machine
    out = {"cpu": v.get("cpu", "unknown"), "machine": platform.machine()}
    out |= {k: v[k] for k in ("python", "torch", "numpy", "mujoco", "gymnasium")}
    # a model name can be as vague as "AMD EPYC": the microarchitecture, torch's kernel set and
    # the caches (which can set how a product is blocked) pin the hardware down
    return out | _hardware()


def _hardware() -> dict[str, str]:
    import torch

    from imitate.store.runs import cpuinfo

    out = {"isa": torch.backends.cpu.get_cpu_capability()}
    fields = cpuinfo()
    if not fields:  # not Linux: the model name and the ISA are all there is
        return out
    out["family"] = f"{fields.get('cpu family', '?')}/{fields.get('model', '?')}"
    try:
        caches = sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*"))
        sizes = [(c / "level").read_text().strip() + ":" + (c / "size").read_text().strip()
                 for c in caches]  # fmt: skip
        out["caches"] = " ".join(sizes)
    except OSError:  # no cache listing in /sys: the family and the ISA have to do
        pass
    return out


def machines(golden: dict) -> list[dict[str, str]]:
    """The machines a golden record holds (older records name one, as ``machine``)."""
    return golden.get("machines") or [golden["machine"]]


def records(golden: dict) -> list[dict]:
    """Each set of digests with the machines that give it (older files hold one, at the top)."""
    if "records" in golden:
        return golden["records"]
    return [{"machines": machines(golden), "digests": golden["digests"]}]


def same_machine(known: dict[str, str], here: dict[str, str]) -> bool:
    """Whether ``here`` is the machine ``known`` names (entries recorded before a key existed
    are matched on the keys they have)."""
    return all(here.get(k) == v for k, v in known.items())


def record_for(golden: dict, here: dict[str, str]) -> dict | None:
    """The record whose machines include ``here``, or None where there is none."""
    for rec in records(golden):
        if any(same_machine(m, here) for m in machines(rec)):
            return rec
    return None


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _job(root: Path, task: str, algo: str, k: int, seed: int) -> dict[str, str]:
    """One golden run in ``root``: its files' names -> sha256 (a worker process runs it)."""
    from imitate.registry.tasks import TASKS
    from imitate.stages.imitation import run, run_dir

    mujoco = task in MUJOCO
    iters = 50 if algo == "bc" else (3 if mujoco else 5)
    batch = None if algo == "bc" else (5000 if mujoco else 1000)
    run(TASKS[task], algo, k, seed, root, iterations=iters, batch_size=batch)
    d = run_dir(root, task, algo, k, seed, 0.0)
    return {f"{task}/{algo}/k{k}/s{seed}/{name}": _digest(d / name)
            for name in ("progress.csv", "eval.json")}  # fmt: skip


def _expert_job(root: Path) -> dict[str, str]:
    from imitate.registry.tasks import TASKS
    from imitate.stages.expert import train_expert

    train_expert(TASKS["cartpole"], root / "expert", 0, iterations=3, batch_size=500)
    d = root / "expert/experts/cartpole"
    return {f"expert/cartpole/{name}": _digest(d / name) for name in ("progress.csv", "eval.json")}


def produce(root: Path, workers: int = 2) -> dict[str, str]:
    """Run every golden job in ``root`` (a scratch results directory); name -> sha256.

    The runs are independent (each seeds itself by (seed, iteration) and writes its own
    directory), so ``workers`` processes share them: on CI's 2 cores, half the wall time.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    for task in ("cartpole", "acrobot", *MUJOCO):
        for part in (f"data/{task}", f"experts/{task}"):
            shutil.copytree(REPO / "results" / part, root / part, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("checkpoint.pt"))  # fmt: skip
    jobs = [(t, a, k, s) for t in ("cartpole", "acrobot") for a in ALGOS for k in (1, 4)
            for s in (0, 1)]  # fmt: skip
    # every MuJoCo task with runs to do: their env steps (rollout.Sampler's) must not change
    jobs += [(t, "gail", 4, 0) for t in MUJOCO]
    # spawn: a fresh interpreter per worker, so no state of the caller's (pytest's) leaks in
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_job, root, *j) for j in jobs]
        futures.append(pool.submit(_expert_job, root))
        out: dict[str, str] = {}
        for f in futures:  # in job order, as the digests were always listed
            out |= f.result()
    return out


def _revision() -> str:
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def main() -> None:
    """``--record``: rewrite ``golden.json``; ``--verify``: check this machine; ``--add``: or
    record its own digests beside the others."""
    modes = [m for m in ("--record", "--verify", "--add") if m in sys.argv]
    if len(modes) != 1:
        raise SystemExit("usage: python tests/golden_outputs.py --record | --verify | --add")
    with tempfile.TemporaryDirectory() as tmp:
        digests = produce(Path(tmp))
    here = machine()
    own = {"machines": [here], "revision": _revision(), "digests": digests}
    if modes == ["--record"]:
        GOLDEN.write_text(json.dumps({"records": [own]}, indent=2) + "\n")
        print(f"{len(digests)} digests -> {GOLDEN}")
        return
    golden = json.loads(GOLDEN.read_text())
    recs = records(golden)
    match = next((r for r in recs if r["digests"] == digests), None)
    if match is None:
        if modes == ["--verify"]:
            changed = [k for k in digests if digests[k] != recs[0]["digests"].get(k)]
            raise SystemExit(
                f"{len(changed)} of {len(digests)} outputs differ here from every record "
                f"(against the first: {changed}); --add records this machine's own"
            )
        recs = [*recs, own]
        print(f"a new record of {len(digests)} digests for {here}")
    elif not any(same_machine(m, here) for m in machines(match)):
        match["machines"] = [*machines(match), here]
    GOLDEN.write_text(json.dumps({"records": recs}, indent=2) + "\n")
    print(f"all {len(digests)} digests match a record on {here}")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
