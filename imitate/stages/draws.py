"""How typical is a dataset?  Other draws of its expert by the same rule (protocol §1.2).

A dataset is one draw: its expert, acting stochastically, sampled by the paper's pool of W
rollouts under one seed.  The small-k cells see only its first k trajectories (one, for the
classic tasks' k=1), so a cell can measure the draw as much as the algorithm.  ``draws``
samples the dataset again under other seeds, each exactly the dataset ``sample-data --seed S``
would write, and records every draw's trajectory returns and lengths in stored order, with the
dataset's own, in ``draws.json`` beside it.  It resumes: the draws already there are kept.
The report sets the dataset, and on the authors' experts the paper's own dataset, among them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.registry.tasks import Task
from imitate.sim.rollout import sample_as_pool
from imitate.stages.demos import data_dir, dataset_file, load_dataset
from imitate.stages.harness import load_policy
from imitate.store.pairs import PAIRS_FILE, load_pairs
from imitate.store.runs import ImitateError, file_sha256, provenance, read_json, write_json

DRAWS_FILE = "draws.json"


def dataset_returns(results: Path, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """Every stored trajectory's return and length, in order (from ``pairs.npz`` if alone)."""
    path = dataset_file(results, task.name)
    data = load_pairs(path, task) if path.name == PAIRS_FILE else load_dataset(path, task)
    return data.returns, data.lengths


def _recipe(meta: dict[str, Any]) -> dict[str, Any]:
    """What makes two draws files comparable: the expert, the rule and the dataset's seed."""
    return {k: meta.get(k) for k in ("expert_sha256", "sampling", "trajectories", "seed")}


def sample_draws(
    task: Task, results: Path, draws: int, force: bool = False,
    log: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:  # fmt: skip
    """Draw the dataset of ``results`` again ``draws`` times (seeds after its own), resumably."""
    if draws <= 0:
        raise ImitateError(f"--draws must be positive, got {draws}")
    torch.set_num_threads(1)
    out = data_dir(results, task.name)
    meta_path = out / "meta.json"
    if not meta_path.exists():
        raise ImitateError(f"no dataset for {task.name} in {out}: run `imitate sample-data "
                           f"{task.name}` first")  # fmt: skip
    meta = read_json(meta_path)
    sampling = meta.get("sampling") or {}
    if sampling.get("rule") != "pool":
        raise ImitateError(f"{meta_path} records no pool sampling to draw again "
                           f"({sampling or 'an imported dataset'})")  # fmt: skip
    expert = results / "experts" / task.name / "policy.pt"
    if not expert.exists():
        raise ImitateError(f"missing expert {expert}: the draws need the dataset's expert")
    if file_sha256(expert) != meta.get("expert_sha256"):
        raise ImitateError(f"{expert} is not the expert {meta_path} was sampled from: run "
                           f"`imitate sample-data {task.name} --force` first")  # fmt: skip
    path = out / DRAWS_FILE
    rec = read_json(path) if path.exists() and not force else {}
    if not isinstance(rec, dict):
        raise ImitateError(f"corrupt {path}: not a record of draws (--force draws again)")
    same = (
        rec.get("recipe") == _recipe(meta)
        and rec.get("dataset", {}).get("demos_sha256") == meta.get("demos_sha256")
        and len(rec.get("seeds", [])) == len(rec.get("returns", [])) == len(rec.get("lengths", []))
    )
    if rec and not same:
        log(f"note: {path} holds draws of another dataset or expert; drawing again")
        rec = {}
    returns, lengths = dataset_returns(results, task)
    rec = {
        "task": task.name,
        "recipe": _recipe(meta),
        "dataset": {"seed": meta["seed"], "demos_sha256": meta.get("demos_sha256"),
                    "returns": returns.tolist(), "lengths": lengths.tolist()},
        "seeds": rec.get("seeds", []),
        "returns": rec.get("returns", []),
        "lengths": rec.get("lengths", []),
    }  # fmt: skip
    policy, _ = load_policy(expert, task)
    actor = policy.actor(deterministic=False)  # as the dataset was sampled (protocol §1.2)
    n, workers, order = meta["trajectories"], sampling["workers"], sampling["order"]
    while len(rec["seeds"]) < draws:
        seed = meta["seed"] + 1 + len(rec["seeds"])
        batch = sample_as_pool(task, actor, (seed, 0xDA7A), n, workers, order)  # sample-data's
        rec["seeds"].append(seed)
        rec["returns"].append(batch.returns.tolist())
        rec["lengths"].append(batch.lengths.tolist())
        write_json(path, {**rec, **provenance()})  # after every draw: an interrupt loses one
        log(f"draw {len(rec['seeds'])}/{draws} (seed {seed}): return "
            f"{np.mean(rec['returns'][-1]):.2f}")  # fmt: skip
    return rec
