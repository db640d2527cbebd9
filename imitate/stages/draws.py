"""How typical is a dataset?  Other draws of its expert by the same rule (protocol §1.2).

A dataset is one draw: its expert, acting stochastically, sampled by the paper's pool of W
rollouts under one seed.  The small-k cells see only its first k trajectories (one, for the
classic tasks' k=1), so a cell can measure the draw as much as the algorithm.  ``draws``
samples the dataset again under other seeds, each exactly the dataset ``sample-data --seed S``
would write, and records every draw's trajectory returns and lengths in stored order, with the
dataset's own, in ``draws.json`` beside it.  It resumes: the draws already there are kept.
The report sets the dataset, and on the authors' experts the paper's own dataset, among them.

``bc``: behavioural cloning at those sizes on the first draws too, ``seeds`` runs a draw, each
the run ``imitate run bc TASK --trajectories K --seed R`` makes on that dataset (in a scratch
results tree), its evaluation mean recorded: how far a BC cell moves from draw to draw.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.registry.tasks import ALGO_VERSIONS, Task
from imitate.sim.rollout import Batch, sample_as_pool
from imitate.stages.demos import Dataset, data_dir, dataset_file, load_dataset, save_dataset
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


def bc_on_draw(task: Task, batch: Batch, k: int, seeds: int) -> list[float]:
    """BC's evaluation means at size ``k``, run seeds 0..seeds-1, on one draw's dataset."""
    from imitate.stages.imitation import run

    truncated = (~batch.terminated) & (batch.lengths >= task.horizon)  # as sample-data's
    data = Dataset(task.name, batch.obs, batch.acts, batch.rewards, batch.lengths,
                   batch.terminated, truncated)  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="imitate-draw-") as tmp:
        (Path(tmp) / "data" / task.name).mkdir(parents=True)
        save_dataset(Path(tmp) / "data" / task.name / "demos.npz", data)  # as sample-data does
        return [float(run(task, "bc", k, r, Path(tmp))["mean"]) for r in range(seeds)]


def sample_draws(
    task: Task, results: Path, draws: int, force: bool = False,
    log: Callable[[str], None] = lambda _: None, bc: Sequence[int] = (), seeds: int = 1,
) -> dict[str, Any]:  # fmt: skip
    """Draw the dataset of ``results`` again ``draws`` times (seeds after its own), resumably.

    With ``bc`` sizes, BC's ``seeds`` runs at each size on each of the first ``draws`` draws.
    """
    if draws <= 0:
        raise ImitateError(f"--draws must be positive, got {draws}")
    if seeds <= 0:
        raise ImitateError(f"--seeds must be positive, got {seeds}")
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
    if any(not 0 < k <= meta["trajectories"] for k in bc):
        raise ImitateError(f"--bc sizes must lie in 1..{meta['trajectories']} (the trajectories "
                           f"a draw samples), got {', '.join(map(str, bc))}")  # fmt: skip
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
        "bc": rec.get("bc") or {},
    }  # fmt: skip
    kept = (rec["bc"].get("version"), rec["bc"].get("seeds")) if rec["bc"] else None
    if bc and kept not in (None, (ALGO_VERSIONS["bc"], seeds)):
        log("note: the BC runs on the draws are of another BC version or seed count; again")
        rec["bc"] = {}
    if bc:
        rec["bc"] = {"version": ALGO_VERSIONS["bc"], "seeds": seeds,
                     "cells": rec["bc"].get("cells", {})}  # fmt: skip
    policy, _ = load_policy(expert, task)
    actor = policy.actor(deterministic=False)  # as the dataset was sampled (protocol §1.2)
    n, workers, order = meta["trajectories"], sampling["workers"], sampling["order"]
    for i in range(max(draws, len(rec["seeds"]))):
        batch = None
        if i == len(rec["seeds"]):
            seed = meta["seed"] + 1 + i
            batch = sample_as_pool(task, actor, (seed, 0xDA7A), n, workers, order)
            rec["seeds"].append(seed)
            rec["returns"].append(batch.returns.tolist())
            rec["lengths"].append(batch.lengths.tolist())
        for k in bc if i < draws else ():  # BC on the first ``draws`` draws
            cells = rec["bc"]["cells"].setdefault(str(k), [])
            if len(cells) > i:
                continue
            if batch is None:  # a draw kept from before: the same dataset, sampled again
                batch = sample_as_pool(task, actor, (rec["seeds"][i], 0xDA7A), n, workers, order)
            cells.append(bc_on_draw(task, batch, k, seeds))
        if batch is not None:
            write_json(path, {**rec, **provenance()})  # after every draw: an interrupt loses one
            bcs = "; BC " + ", ".join(f"k={k} {np.mean(rec['bc']['cells'][str(k)][i]):.2f}"
                                      for k in bc) if bc and i < draws else ""  # fmt: skip
            log(f"draw {i + 1}/{max(draws, len(rec['seeds']))} (seed {rec['seeds'][i]}): "
                f"return {np.mean(rec['returns'][i]):.2f}{bcs}")  # fmt: skip
    return rec
