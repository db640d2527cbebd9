"""Minari datasets out and in: the Farama standard for sharing offline RL data.

``export_minari`` writes a task's expert dataset as a local Minari dataset (full episodes: every
observation including each episode's final one, actions, rewards, terminations, truncations,
and reference scores: our random and expert returns), so ``minari.load_dataset(ID)`` and
``minari.get_normalized_score`` work offline.  ``import_minari`` turns a local Minari dataset of
the same env into ``results/data/TASK/`` (``demos.npz`` + ``meta.json`` + ``table1.json``, the
contract every algorithm reads), refusing another env or other spaces with one clear line.
Datasets live where Minari looks: ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``.

Final observations are not in ``demos.npz`` (its hash is what every run records), so they live
beside it in ``final_obs.npy``.  A dataset sampled before that file existed gets it by replaying
its sampling (same expert, seed and rule) and checking that the replay equals the stored arrays.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from imitate.registry.tasks import Task
from imitate.sim.envs import make_env
from imitate.sim.rollout import sample_as_pool
from imitate.sim.samplers import make_sampler
from imitate.stages.demos import (
    Dataset,
    data_dir,
    dataset_sha256,
    load_dataset,
    save_dataset,
    save_final_obs,
    write_pairs,
)
from imitate.store.runs import ImitateError, corrupt, provenance, read_json, write_json


def _minari() -> Any:
    try:
        import minari
    except ImportError:
        raise ImitateError("Minari datasets need `pip install 'imitate[minari]'`") from None
    return minari


def default_id(task: Task) -> str:
    """``imitate/TASK/expert-v0``."""
    return f"imitate/{task.name}/expert-v0"


def final_observations(task: Task, results: Path) -> np.ndarray:
    """(K, obs_dim) observation after each stored trajectory's last action.

    Read from ``final_obs.npy``, or made by replaying the dataset's sampling from its
    ``meta.json`` (expert, seed, rule) and checked against the stored arrays.
    """
    d = data_dir(results, task.name)
    data = load_dataset(d / "demos.npz", task)
    path = d / "final_obs.npy"
    if path.exists():
        try:
            final = np.load(path, allow_pickle=False)
        except Exception as e:  # garbage raises ValueError, EOFError, OSError...
            raise corrupt(path, e) from None
        if final.shape != (len(data.lengths), task.obs_dim):
            raise ImitateError(f"{path} has shape {final.shape}, expected "
                               f"({len(data.lengths)}, {task.obs_dim})")  # fmt: skip
        return final
    from imitate.stages.harness import load_policy

    meta = read_json(d / "meta.json")
    sampling = meta.get("sampling") or {}
    if sampling.get("rule") != "pool":
        raise ImitateError(f"{d} has no final_obs.npy and was not sampled by imitate's pool "
                           "rule, so its final observations cannot be replayed")  # fmt: skip
    expert = results / "experts" / task.name / "policy.pt"
    policy, _ = load_policy(expert if expert.exists() else Path(meta["expert"]), task)
    actor = policy.actor(deterministic=False)
    batch = sample_as_pool(task, actor, (meta["seed"], 0xDA7A), meta["trajectories"],
                           sampling["workers"], sampling["order"])  # fmt: skip
    replay = Dataset(task.name, batch.obs, batch.acts, batch.rewards, batch.lengths,
                     batch.terminated,
                     (~batch.terminated) & (batch.lengths >= task.horizon))  # fmt: skip
    if dataset_sha256(replay) != dataset_sha256(data):
        raise ImitateError(f"replaying the sampling of {d} did not reproduce it (another machine "
                           "or expert?); its final observations are unknown")  # fmt: skip
    save_final_obs(path, batch.final_obs)
    return batch.final_obs


def export_minari(task: Task, results: Path, dataset_id: str | None = None,
                  force: bool = False) -> dict[str, Any]:  # fmt: skip
    """Write ``results/data/TASK`` as the local Minari dataset ``dataset_id``; returns a summary."""
    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    dataset_id = dataset_id or default_id(task)
    d = data_dir(results, task.name)
    data = load_dataset(d / "demos.npz", task)
    final = final_observations(task, results)
    t1 = read_json(d / "table1.json")
    if dataset_id in minari.list_local_datasets():
        if not force:
            raise ImitateError(f"Minari dataset {dataset_id} exists; --force replaces it")
        minari.delete_dataset(dataset_id)
    episodes = []
    for i, (start, n) in enumerate(zip(data.starts, data.lengths, strict=True)):
        end = np.zeros(n, bool)
        end[-1] = True
        episodes.append(EpisodeBuffer(
            id=i, observations=np.concatenate([data.obs[start:start + n], final[i:i + 1]]),
            actions=data.acts[start:start + n], rewards=data.rewards[start:start + n],
            terminations=end & bool(data.terminated[i]), truncations=end & bool(data.truncated[i]),
            infos={}))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari asks for an author, e-mail and permalink
        minari.create_dataset_from_buffers(
            dataset_id, episodes, env=make_env(task), algorithm_name="TRPO expert (imitate)",
            ref_min_score=float(t1["random"]["mean"]), ref_max_score=float(t1["expert"]["mean"]),
            description=f"imitate's {task.name} expert dataset (stochastic expert, the paper's "
                        f"sampling rule; {d}/meta.json)", data_format="hdf5")  # fmt: skip
    return {"id": dataset_id, "episodes": len(episodes), "steps": int(data.lengths.sum())}


def import_minari(task: Task, results: Path, dataset_id: str,
                  force: bool = False) -> dict[str, Any]:  # fmt: skip
    """Make ``results/data/TASK`` from the local Minari dataset ``dataset_id``; returns meta."""
    minari = _minari()
    if dataset_id not in minari.list_local_datasets():
        raise ImitateError(f"no local Minari dataset {dataset_id!r} (MINARI_DATASETS_PATH or "
                           "~/.minari/datasets)")  # fmt: skip
    ds = minari.load_dataset(dataset_id)
    env_id = ds.spec.env_spec.id if ds.spec.env_spec is not None else None
    if env_id != task.env_id:
        raise ImitateError(f"Minari dataset {dataset_id} is of {env_id}, not {task.name}'s "
                           f"{task.env_id}")  # fmt: skip
    obs_shape, act = ds.observation_space.shape, ds.action_space
    act_ok = (int(getattr(act, "n", -1)) == task.act_dim if task.discrete
              else getattr(act, "shape", None) == (task.act_dim,))  # fmt: skip
    if obs_shape != (task.obs_dim,) or not act_ok:
        raise ImitateError(f"Minari dataset {dataset_id} has spaces {obs_shape} / {act}, not "
                           f"{task.name}'s ({task.obs_dim},) / {task.act_dim} actions")  # fmt: skip
    d = data_dir(results, task.name)
    if (d / "demos.npz").exists() and not force:
        raise ImitateError(f"{d} already holds a dataset; --force replaces it")
    obs, acts, rewards, lengths, term, trunc, final = [], [], [], [], [], [], []
    for ep in ds.iterate_episodes():
        n = len(ep.rewards)
        obs.append(np.asarray(ep.observations[:n], np.float32))
        final.append(np.asarray(ep.observations[n], np.float32))
        acts.append(np.asarray(ep.actions, np.int64 if task.discrete else np.float64))
        rewards.append(np.asarray(ep.rewards, np.float64))
        lengths.append(n)
        term.append(bool(ep.terminations[-1]))
        trunc.append(bool(ep.truncations[-1]))
    data = Dataset(task.name, np.concatenate(obs), np.concatenate(acts), np.concatenate(rewards),
                   np.array(lengths, np.int64), np.array(term), np.array(trunc))  # fmt: skip
    d.mkdir(parents=True, exist_ok=True)
    save_dataset(d / "demos.npz", data)
    load_dataset(d / "demos.npz", task)  # the same checks as any dataset: shapes, finiteness
    save_final_obs(d / "final_obs.npy", np.stack(final))
    write_pairs(d, task, data)  # a dataset too large to commit keeps its training pairs
    returns = data.returns
    sampler = make_sampler(task)
    rand = sampler.sample(sampler.random_actor(), seed=(0, 0x2A4D), episodes=50)
    source = {
        "minari": dataset_id,
        "algorithm_name": ds.storage.metadata.get("algorithm_name"),
        "minari_version": minari.__version__,
    }
    meta = {"task": task.name, "env_id": task.env_id, "source": source,
            "trajectories": len(lengths), "stored": len(lengths), "sampling": {"rule": "minari"},
            "pairs": int(data.lengths.sum()), "demos_sha256": dataset_sha256(data),
            "return_mean": float(returns.mean()), "return_std": float(returns.std()),
            **provenance()}  # fmt: skip
    write_json(d / "table1.json", {
        "task": task.name, "obs_dim": task.obs_dim, "act_dim": task.act_dim,
        "discrete": task.discrete,
        "expert": {"mean": meta["return_mean"], "std": meta["return_std"],
                   "trajectories": len(lengths)},
        "random": {"mean": float(rand.returns.mean()), "std": float(rand.returns.std()),
                   "episodes": 50, "returns": rand.returns.tolist()}})  # fmt: skip
    write_json(d / "meta.json", meta)
    return meta
