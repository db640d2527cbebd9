"""The pairs every run trains on, kept for a dataset too large to commit (Humanoid's).

A run sees only ``demos.subsample``'s pairs, never the whole ``demos.npz``.  Humanoid's
``demos.npz`` (240 trajectories of 348-d observations, about 250 MB) stays out of git, and
regenerating it on other hardware gives other trajectories: MuJoCo and torch round differently
there, and the divergence grows over 1,000 steps.  Without a committed copy a new machine would
turn every finished Humanoid run stale and restart the ones in flight.  So ``sample-data``
writes ``pairs.npz`` beside any ``demos.npz`` over ``COMMIT_LIMIT``: the subsample of the
largest dataset size (sizes are nested, so it holds every smaller size's pairs as a prefix),
each trajectory's length and return, and the sha256 of the ``demos.npz`` it was cut from, which
a run records whichever of the two files it read.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imitate.registry.tasks import Task
from imitate.store.runs import ImitateError, atomic_write_bytes, corrupt

PAIRS_FILE = "pairs.npz"
COMMIT_LIMIT = 25 * 2**20
"""A ``demos.npz`` larger than this (bytes) also gets ``pairs.npz``: ``results/`` commits no
dataset over about 25 MB (docs/protocol.md, "Stage 2")."""
_ARRAYS = ("obs", "acts", "time", "counts", "lengths", "returns")


@dataclass(frozen=True, slots=True)
class Pairs:
    """The subsample of a dataset's first ``len(counts)`` trajectories, in their order."""

    task: str
    obs: np.ndarray
    """(M, obs_dim) float32, as in ``demos.npz``."""
    acts: np.ndarray
    """(M, act_dim) float64, or (M,) int64."""
    time: np.ndarray
    """(M,) step index of each pair in its trajectory."""
    counts: np.ndarray
    """(k_max,) pairs kept from each of the first k_max trajectories."""
    lengths: np.ndarray
    """(K,) every stored trajectory's length."""
    returns: np.ndarray
    """(K,) every stored trajectory's true return."""
    every: int
    """The subsampling period f the pairs were cut with."""
    source_sha256: str
    """sha256 of the ``demos.npz`` file they were cut from (what runs record)."""

    def first(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(obs, acts, time) of the first ``k`` trajectories' pairs."""
        if not 0 < k <= len(self.counts):
            raise ImitateError(f"{PAIRS_FILE} of {self.task} holds the pairs of "
                               f"{len(self.counts)} trajectories; {k} requested")  # fmt: skip
        m = int(self.counts[:k].sum())
        return self.obs[:m], self.acts[:m], self.time[:m]


def save_pairs(path: Path, pairs: Pairs) -> None:
    """Atomically write ``pairs`` as a compressed ``.npz`` (numpy alone can read it)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, task=np.array(pairs.task), every=np.array(pairs.every),
                        source_sha256=np.array(pairs.source_sha256),
                        **{a: getattr(pairs, a) for a in _ARRAYS})  # fmt: skip
    atomic_write_bytes(path, buf.getvalue())


def load_pairs(path: Path, task: Task) -> Pairs:
    """Read and validate ``path`` for ``task``; every defect is an ``ImitateError`` naming it."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {a: z[a] for a in _ARRAYS}
            name, every, source = str(z["task"]), int(z["every"]), str(z["source_sha256"])
    except Exception as e:  # a damaged zip member also raises zlib.error
        raise corrupt(path, e, "pairs file") from None
    if name != task.name:
        raise ImitateError(f"pairs file {path} is for {name!r}, not {task.name!r}")
    if every != task.subsample_every:
        raise ImitateError(f"pairs file {path} was cut every {every} steps; {task.name} "
                           f"subsamples every {task.subsample_every}")  # fmt: skip
    obs, acts, counts = arrays["obs"], arrays["acts"], arrays["counts"]
    m = int(counts.sum()) if counts.ndim == 1 and (counts >= 0).all() else -1
    want_acts = (m,) if task.discrete else (m, task.act_dim)
    if (obs.shape != (m, task.obs_dim) or acts.shape != want_acts or arrays["time"].shape != (m,)
            or len(counts) > len(arrays["lengths"])
            or arrays["returns"].shape != arrays["lengths"].shape):  # fmt: skip
        raise ImitateError(f"pairs file {path} has the wrong shapes for {task.name}: obs "
                           f"{obs.shape}, acts {acts.shape}, {m} pairs counted")  # fmt: skip
    for a in ("obs", "acts", "returns"):
        if not np.isfinite(arrays[a]).all():
            raise ImitateError(f"pairs file {path} contains non-finite values in {a}")
    return Pairs(name, every=every, source_sha256=source, **arrays)


def source_sha256(path: Path) -> str | None:
    """The ``demos.npz`` hash recorded in a pairs file; None if it is missing or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return str(z["source_sha256"])
    except Exception:  # unreadable: nothing to compare (``load_pairs`` names the defect)
        return None
