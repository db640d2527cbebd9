"""Stage 2: expert datasets, and the paper's subsampling (protocol §1.2-1.3; App. B).

``sample_data`` rolls out the *stochastic* expert for N complete trajectories and stores them
unsubsampled in ``results/data/TASK/demos.npz`` (numpy alone can read it), with ``meta.json``
(provenance) and ``table1.json`` (the expert's and the random policy's returns, for the report).
``load_demos`` is the one loader every algorithm uses: the first k trajectories, a start offset
per trajectory from ``RandomState(0)`` (the same for every k, algorithm and run seed), then every
f-th pair.  Every defect of a dataset file is an ``ImitateError`` naming it; nothing is truncated
silently.
"""

from __future__ import annotations

import hashlib
import io
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.registry.tasks import Task
from imitate.sim.rollout import ORDERS, sample_as_pool
from imitate.sim.samplers import make_sampler
from imitate.stages.harness import load_policy
from imitate.store.pairs import (
    COMMIT_LIMIT,
    PAIRS_FILE,
    Pairs,
    load_pairs,
    save_pairs,
    source_sha256,
)
from imitate.store.runs import (
    ImitateError,
    atomic_write_bytes,
    cached_digest,
    clean_stale_tmp,
    corrupt,
    ensure_writable,
    file_sha256,
    provenance,
    read_json,
    write_json,
)

ARRAYS = ("obs", "acts", "rewards", "lengths", "terminated", "truncated")
RANDOM_EPISODES = 50  # print_env_randreturn.py (protocol §7)
SAMPLING_VERSION = 2
"""Version of the rule that makes a dataset, recorded in ``meta.json``; a dataset made by an
older one is resampled by ``run-all``.  1: up to 16 episodes at once, exactly n stored.  2: the
paper's pool of W rollouts, n + W - 1 stored in finishing order (``sample_as_pool``)."""


@dataclass(frozen=True, slots=True)
class Dataset:
    """Stored expert trajectories, concatenated.  N pairs in K trajectories."""

    task: str
    obs: np.ndarray
    """(N, obs_dim) float32."""
    acts: np.ndarray
    """(N, act_dim) float64, or (N,) int64 for discrete actions."""
    rewards: np.ndarray
    """(N,) float64 true rewards."""
    lengths: np.ndarray
    """(K,) int64."""
    terminated: np.ndarray
    """(K,) bool: the env ended the episode."""
    truncated: np.ndarray
    """(K,) bool: the task's cap ended it."""

    @property
    def starts(self) -> np.ndarray:
        """(K,) index of each trajectory's first pair."""
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @property
    def returns(self) -> np.ndarray:
        """(K,) true return of each trajectory."""
        return np.add.reduceat(self.rewards, self.starts)


@dataclass(frozen=True, slots=True)
class Demos:
    """The subsampled expert pairs an algorithm sees."""

    obs: np.ndarray
    """(M, obs_dim) float32."""
    acts: np.ndarray
    """(M, act_dim) float64, or (M,) int64."""
    time: np.ndarray
    """(M,) step index of each pair in its trajectory (Ho's ``ext``; unused by the pipelines)."""
    trajectories: int
    """k, the dataset size."""


def subsample_offsets(k: int, every: int) -> np.ndarray:
    """Start offsets of the first k trajectories: ``RandomState(0).randint(0, f, k)``.

    Ho's ``imitate_mj.py:30-40``.  The stream's prefix property makes the first k offsets the
    same for every k.
    """
    return np.random.RandomState(0).randint(0, every, size=k)


def subsample(data: Dataset, k: int, every: int) -> Demos:
    """The first ``k`` trajectories of ``data``, each kept at steps start_i, start_i + f, ..."""
    if not 0 < k <= len(data.lengths):
        raise ImitateError(
            f"dataset for {data.task} holds {len(data.lengths)} trajectories; {k} requested"
        )
    offsets = subsample_offsets(k, every)
    idx, time = [], []
    for start, n, off in zip(data.starts[:k], data.lengths[:k], offsets, strict=True):
        t = np.arange(off, n, every)
        idx.append(start + t)
        time.append(t)
    sel = np.concatenate(idx).astype(np.int64)
    return Demos(data.obs[sel], data.acts[sel], np.concatenate(time).astype(np.int64), k)


def data_dir(results: Path, task: str) -> Path:
    """Directory of a task's dataset."""
    return results / "data" / task


def save_dataset(path: Path, data: Dataset) -> None:
    """Atomically write ``data`` as a compressed ``.npz`` (plus the task name).

    numpy stamps every zip entry 1980-01-01, so the file's bytes (and the ``dataset.sha256``
    each run records) depend on the data alone: a dataset regenerated from the committed expert
    (Humanoid's) matches the runs made on the original (tested).
    """
    buf = io.BytesIO()
    np.savez_compressed(buf, task=np.array(data.task), **{a: getattr(data, a) for a in ARRAYS})
    atomic_write_bytes(path, buf.getvalue())


def save_final_obs(path: Path, final: np.ndarray) -> None:
    """Atomically write each trajectory's final observation (K, obs_dim) beside ``demos.npz``.

    Kept apart from the arrays whose hash every run records, so adding it changes no run; it
    is what a Minari export needs (``minari_io``).
    """
    buf = io.BytesIO()
    np.save(buf, np.asarray(final, np.float32))
    atomic_write_bytes(path, buf.getvalue())


def load_dataset(path: Path, task: Task) -> Dataset:
    """Read and validate a dataset file for ``task``; every defect is an ``ImitateError``."""
    if not path.is_file() and (path.parent / PAIRS_FILE).is_file():
        raise ImitateError(f"missing dataset {path}: only its training pairs, {PAIRS_FILE}, are "
                           f"here; `imitate sample-data {task.name} --force` regenerates the "
                           "whole file, with other trajectories on other hardware")  # fmt: skip
    if not path.is_file():
        raise ImitateError(f"missing dataset {path}; run `imitate sample-data {task.name}`")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {a: z[a] for a in ARRAYS}
            name = str(z["task"])
    except Exception as e:  # a damaged zip member also raises zlib.error or tokenize.TokenError
        raise corrupt(path, e, "dataset") from None
    if name != task.name:
        raise ImitateError(f"dataset {path} is for {name!r}, not {task.name!r}")
    obs, acts, lengths = arrays["obs"], arrays["acts"], arrays["lengths"]
    n = int(lengths.sum()) if lengths.ndim == 1 else -1
    want_acts = (n,) if task.discrete else (n, task.act_dim)
    if obs.shape != (n, task.obs_dim) or acts.shape != want_acts or arrays["rewards"].shape != (n,):
        raise ImitateError(
            f"dataset {path} has the wrong shapes for {task.name}: obs {obs.shape}, acts "
            f"{acts.shape}, {n} pairs (expected obs (N, {task.obs_dim}), acts {want_acts[1:]})"
        )
    for a in ("obs", "acts", "rewards"):
        if not np.isfinite(arrays[a]).all():
            raise ImitateError(f"dataset {path} contains non-finite values in {a}")
    if (lengths <= 0).any() or len(arrays["terminated"]) != len(lengths):
        raise ImitateError(f"dataset {path} has inconsistent trajectory lengths or flags")
    if task.discrete and ((acts < 0) | (acts >= task.act_dim)).any():
        raise ImitateError(f"dataset {path} has actions outside 0..{task.act_dim - 1}")
    return Dataset(task.name, **arrays)


def load_demos(results: Path, task: Task, k: int) -> Demos:
    """The paper's expert pairs for dataset size ``k`` (protocol §1.3).

    From ``demos.npz``, or where only its ``pairs.npz`` is at hand (Humanoid's in a fresh
    checkout), from that: the same arrays.
    """
    path = dataset_file(results, task.name)
    if path.name == PAIRS_FILE:
        return Demos(*load_pairs(path, task).first(k), k)
    return subsample(load_dataset(path, task), k, task.subsample_every)


def dataset_file(results: Path, task: str) -> Path:
    """The file a run reads its pairs from: ``demos.npz``, else its ``pairs.npz`` if present."""
    d = data_dir(results, task)
    return d / PAIRS_FILE if not (d / "demos.npz").exists() and (d / PAIRS_FILE).exists() \
        else d / "demos.npz"  # fmt: skip


def pairs_per_size(results: Path, task: Task) -> dict[int, int]:
    """Pairs after subsampling for each of the task's dataset sizes the dataset holds."""
    path = dataset_file(results, task.name)
    if path.name == PAIRS_FILE:
        counts = load_pairs(path, task).counts
        return {k: int(counts[:k].sum()) for k in task.dataset_sizes if k <= len(counts)}
    data = load_dataset(path, task)
    return {k: len(subsample(data, k, task.subsample_every).obs)
            for k in task.dataset_sizes if k <= len(data.lengths)}  # fmt: skip


def write_pairs(out: Path, task: Task, data: Dataset) -> None:
    """``pairs.npz`` beside a ``demos.npz`` over ``pairs.COMMIT_LIMIT``; none beside a smaller."""
    demos_path, path = out / "demos.npz", out / PAIRS_FILE
    if demos_path.stat().st_size <= COMMIT_LIMIT:
        path.unlink(missing_ok=True)
        return
    source = cached_digest(demos_path)  # the hash a run of this process records too
    if path.exists() and source_sha256(path) == source:
        return
    k = min(max(task.dataset_sizes), len(data.lengths))
    every = task.subsample_every
    sub = subsample(data, k, every)
    # len(range(offset, n, f)) per trajectory: how many of its pairs ``subsample`` keeps
    counts = np.maximum(0, -(-(data.lengths[:k] - subsample_offsets(k, every)) // every))
    save_pairs(path, Pairs(task.name, sub.obs, sub.acts, sub.time, counts, data.lengths,
                           data.returns, every, source))  # fmt: skip


def dataset_sha256(data: Dataset) -> str:
    """Content hash of a dataset's arrays, whatever zlib compressed its ``.npz`` with."""
    h = hashlib.sha256()
    for name in ARRAYS:
        arr = np.ascontiguousarray(getattr(data, name))
        h.update(f"{name}:{arr.dtype.str}:{arr.shape};".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def sample_data(
    task: Task,
    results: Path,
    trajectories: int | None = None,
    expert: Path | None = None,
    seed: int = 0,
    force: bool = False,
    backend: str = "gymnasium",
    order: str = "finish",
    workers: int | None = None,
) -> dict[str, Any]:
    """Sample (or reuse) ``task``'s expert dataset and its Table 1 figures; returns meta.

    ``n`` requested trajectories are sampled by the paper's pool of ``workers`` rollouts (the
    task's ``sampling_workers`` by default), which stores n + W - 1 in finishing order, or with
    ``order="start"`` exactly n in start order (``rollout.sample_as_pool``).
    """
    torch.set_num_threads(1)
    n = task.full_dataset_trajs if trajectories is None else trajectories
    if n <= 0:
        raise ImitateError(f"--trajectories must be positive, got {n}")
    workers = task.sampling_workers if workers is None else workers
    if workers <= 0:
        raise ImitateError(f"--workers must be positive, got {workers}")
    if order not in ORDERS:
        raise ImitateError(f"unknown --order {order!r}; choose one of: {', '.join(ORDERS)}")
    if backend != "gymnasium":
        raise ImitateError("sample-data runs the paper's rollout pool on the gymnasium backend "
                           f"only, not {backend!r}")  # fmt: skip
    sampling = {"rule": "pool", "order": order, "workers": workers, "version": SAMPLING_VERSION}
    expert = expert or results / "experts" / task.name / "policy.pt"
    policy, _ = load_policy(expert, task)
    out = data_dir(results, task.name)
    ensure_writable(out)
    meta_path, demos_path = out / "meta.json", out / "demos.npz"
    digest = file_sha256(expert)
    try:
        old = read_json(meta_path) if meta_path.exists() else {}
    except ImitateError:  # a corrupt meta.json is rewritten below, with the data it describes
        old = {}
    same_recipe = (
        old.get("expert_sha256"),
        old.get("seed"),
        old.get("trajectories"),
        old.get("sampling"),
    ) == (digest, seed, n, sampling)
    if not force and same_recipe and demos_path.exists():
        write_pairs(out, task, load_dataset(demos_path, task))  # still valid? its pairs too
        return old
    if not force and same_recipe and (out / PAIRS_FILE).exists():
        load_pairs(out / PAIRS_FILE, task)  # the committed pairs stand in for demos.npz
        return old
    clean_stale_tmp(out)
    sampler = make_sampler(task, backend=backend)
    # The stochastic expert (deterministic_expert: false, protocol §1.2).
    batch = sample_as_pool(task, policy.actor(deterministic=False), (seed, 0xDA7A), n, workers,
                           order)  # fmt: skip
    data = Dataset(
        task.name, batch.obs, batch.acts, batch.rewards, batch.lengths, batch.terminated,
        (~batch.terminated) & (batch.lengths >= task.horizon),
    )  # fmt: skip
    rand = sampler.sample(sampler.random_actor(), seed=(seed, 0x2A4D), episodes=RANDOM_EPISODES)
    save_dataset(demos_path, data)
    save_final_obs(out / "final_obs.npy", batch.final_obs)
    write_pairs(out, task, data)
    returns = data.returns
    meta = {
        "task": task.name,
        "env_id": task.env_id,
        "expert": str(expert),
        "expert_sha256": digest,
        "seed": seed,
        "backend": backend,
        "trajectories": n,
        "stored": len(data.lengths),
        "sampling": sampling,
        "pairs": int(data.lengths.sum()),
        "demos_sha256": dataset_sha256(data),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "pairs_per_size": {str(k): len(subsample(data, k, task.subsample_every).obs)
                           for k in task.dataset_sizes if k <= len(data.lengths)},
        **provenance(),
    }  # fmt: skip
    write_json(out / "table1.json", {
        "task": task.name,
        "obs_dim": task.obs_dim,
        "act_dim": task.act_dim,
        "discrete": task.discrete,
        # Table 1's expert column is the statistics of the dataset's trajectories (protocol §7).
        # Over all n + W - 1 stored trajectories, as the paper's (protocol §7).
        "expert": {"mean": meta["return_mean"], "std": meta["return_std"],
                   "trajectories": len(data.lengths)},
        "random": {"mean": float(rand.returns.mean()), "std": float(rand.returns.std()),
                   "episodes": RANDOM_EPISODES, "returns": rand.returns.tolist()},
    })  # fmt: skip
    if same_recipe and old.get("demos_sha256") not in (None, meta["demos_sha256"]):
        # A dataset regenerated from the committed expert (one too large to commit, e.g.
        # Humanoid's) on another machine: MuJoCo and torch may round differently there.
        meta["recorded_demos_sha256"] = old["demos_sha256"]
        print(f"note: the regenerated {task.name} dataset differs from the one recorded in "
              f"{meta_path} (other hardware rounds differently); its meta.json keeps both "
              "hashes", file=sys.stderr)  # fmt: skip
    write_json(meta_path, meta)
    return meta
