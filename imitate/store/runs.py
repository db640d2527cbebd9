"""Run directories on disk: paths, atomic writes, provenance (package versions, git revision).

Every write goes to a temporary file in the same directory and is then renamed over the target
(``os.replace`` is atomic on POSIX), so a killed process never leaves a half-written file.  No
torch or gym imports here: the report reads results through this module alone.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import hashlib
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)
os.umask(_UMASK)


class ImitateError(Exception):
    """A problem with the user's input or files; the CLI prints it as one line and exits 1."""


def corrupt(path: Path, e: BaseException, what: str = "file") -> ImitateError:
    """One line for a file a loader could not read: path, error type, first sentence."""
    first = (str(e).splitlines() or [""])[0].split(". ")[0]
    return ImitateError(f"corrupt {what} {path}: {type(e).__name__}: {first}")


class RunLocked(ImitateError):
    """Another live process is working on this run directory."""


@contextlib.contextmanager
def run_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``out/.lock`` while a run works in ``out``.

    Two processes never work on one run; a process that dies drops its lock with it (the
    kernel releases ``flock`` locks of closed descriptors), so no lock outlives its holder.
    """
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunLocked(f"{out} is being worked on by another process") from None
        clean_stale_tmp(out)  # we hold the lock: any temp file here is a dead writer's
        yield
    finally:
        os.close(fd)


def clean_stale_tmp(directory: Path) -> None:
    """Remove temp files that a killed writer left in ``directory``."""
    for p in directory.glob(".*.tmp"):
        p.unlink(missing_ok=True)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for sharing
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def json_default(obj: Any) -> Any:
    """What ``json.dumps`` writes for numpy scalars and arrays, and for paths."""
    if hasattr(obj, "item"):
        return obj.item()
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: Path, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    text = json.dumps(obj, indent=2, default=json_default, allow_nan=True)
    atomic_write_bytes(path, (text + "\n").encode())


def read_json(path: Path) -> Any:
    """Read a JSON file, raising ``ImitateError`` naming the file if it is missing or corrupt."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ImitateError(f"missing file: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ImitateError(f"corrupt JSON in {path}: {e}") from None


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Atomically write ``rows`` (dicts with the same keys) as CSV."""
    if not rows:
        atomic_write_bytes(path, b"")
        return
    lines = [",".join(rows[0])]
    lines += [",".join(_fmt(r[k]) for k in rows[0]) for r in rows]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


class CSVLog:
    """An append-only CSV, flushed after every row, so a half-finished run can be plotted.

    Not synced to disk row by row: a run's durable record is its checkpoint, from whose rows
    the file is rewritten when the run resumes.
    """

    def __init__(self, path: Path, rows: list[dict[str, Any]]):
        """Start ``path`` afresh (atomically) with the rows already done."""
        write_csv(path, rows)
        self.path = path
        self.keys = list(rows[0]) if rows else None

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to disk."""
        with self.path.open("a") as f:
            if self.keys is None:
                self.keys = list(row)
                f.write(",".join(self.keys) + "\n")
            f.write(",".join(_fmt(row[k]) for k in self.keys) + "\n")


def read_csv(path: Path) -> list[dict[str, str]]:
    """Read a CSV into a list of string dicts."""
    with path.open() as f:
        return list(csv.DictReader(f))


def git_revision() -> str:
    """The git revision of the source tree, with ``-dirty`` if it has uncommitted changes."""
    root = Path(__file__).resolve().parents[2]  # the checkout: imitate/store/runs.py
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "imitate"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict[str, str]:
    """Versions of Python, of the packages that change numbers, and the CPU (which can too)."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    info = cpuinfo()  # read once for both
    out |= {k: v for k, v in (("cpu", cpu_model(info)), ("cpu_id", cpu_id(info))) if v}
    for name in ("imitate", "torch", "numpy", "gymnasium", "mujoco", "envpool"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def cpuinfo() -> dict[str, str]:
    """The first processor's fields in ``/proc/cpuinfo`` (empty where there is none)."""
    try:
        block = Path("/proc/cpuinfo").read_text().split("\n\n")[0]
    except OSError:
        return {}
    pairs = (line.split(":", 1) for line in block.splitlines() if ":" in line)
    return {k.strip(): v.strip() for k, v in pairs}


def cpu_model(info: dict[str, str] | None = None) -> str | None:
    """The CPU's model name from ``/proc/cpuinfo`` (or ``info``), or None where there is none."""
    return (cpuinfo() if info is None else info).get("model name")


def cpu_id(info: dict[str, str] | None = None) -> str | None:
    """Family/model and widest vector ISA (``25/17 avx512f``): what a model name can hide."""
    info = cpuinfo() if info is None else info
    if "cpu family" not in info:
        return None
    flags = info.get("flags", "").split()
    isa = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in flags), "")
    return f"{info['cpu family']}/{info.get('model', '?')} {isa}".strip()


def provenance() -> dict[str, Any]:
    """What every ``config.json`` records besides the config: versions and git revision."""
    return {"git_revision": git_revision(), "versions": package_versions()}


def ensure_writable(directory: Path) -> None:
    """Create ``directory`` and check that files can be written in it."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".probe.", suffix=".tmp")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise ImitateError(f"results directory {directory} is not writable: {e.strerror}") from None


def file_sha256(path: Path) -> str:
    """Content hash of a file, read in 1 MiB pieces (Humanoid's dataset is 250 MB)."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        while piece := f.read(1 << 20):
            h.update(piece)
    return h.hexdigest()


_DIGESTS: dict[tuple[str, int, int], str] = {}


def cached_digest(path: Path) -> str | None:
    """A dataset file's hash, remembered by path, size and mtime; None if missing or unreadable.

    ``demos.npz``: its ``file_sha256``; a pairs file: the ``demos.npz`` hash it records.
    """
    from imitate.store.pairs import source_sha256

    try:
        st = path.stat()
    except OSError:
        return None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        digest = file_sha256(path) if path.name == "demos.npz" else source_sha256(path)
        if digest is None:
            return None
        _DIGESTS[key] = digest
    return _DIGESTS[key]


def dataset_digest(results: Path, task: str) -> str | None:
    """sha256 of the task's ``demos.npz`` (cached by path, size and mtime; None if missing).

    Without ``demos.npz``, the hash its committed ``pairs.npz`` was cut from (``pairs``).
    """
    from imitate.store.pairs import PAIRS_FILE

    d = results / "data" / task
    for path in (d / "demos.npz", d / PAIRS_FILE):
        if path.exists():
            return cached_digest(path)
    return None


def recorded_staleness(
    config: dict[str, Any], algo_version: int | None, digest: str | None
) -> str | None:
    """Why a finished run's ``config`` is out of date, or None: the one rule of sweep and report.

    ``older algorithm``: its ``algo_version`` (none recorded: version 1) is not
    ``algo_version``, the algorithm's current one.  ``dataset resampled``: it trained on
    another ``demos.npz`` than the file whose sha256 is ``digest`` (None: nothing to compare,
    e.g. a dataset regenerated on demand and not on disk).
    """
    if algo_version is not None and config.get("algo_version", 1) != algo_version:
        return "older algorithm"
    if digest is not None and (config.get("dataset") or {}).get("sha256") != digest:
        return "dataset resampled"
    return None


def expert_dir(results: Path, task: str) -> Path:
    """Directory of a task's expert."""
    return results / "experts" / task


def unfinished_checkpoints(results: Path, root: str = "runs*") -> list[Path]:
    """Checkpoints of the imitation runs under ``results/ROOT`` (a glob) with no ``eval.json``.

    The runs a sweep resumes next; ``results/ROOT/TASK/ALGO/trajs-K/seed-S/checkpoint.pt``.
    """
    return [c for c in sorted(results.glob(f"{root}/*/*/*/*/checkpoint.pt"))
            if not (c.parent / "eval.json").exists()]  # fmt: skip
