"""Stage 1: train an expert with TRPO on the true reward (paper App. B, Table 1; protocol §8).

``train_expert`` writes ``results/experts/TASK/``: ``config.json`` first, ``progress.csv`` and
``timing.csv`` as it goes, ``checkpoint.pt`` after every iteration (so a killed run resumes where
it stopped, bit-identically), then ``policy.pt`` and, last, ``eval.json`` (the completion marker).
``save_policy`` / ``load_policy`` are the one policy file format, used by every later stage.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from imitate.learn.costs import EnvReward
from imitate.learn.nets import ValueNet, make_policy
from imitate.learn.trpo import TrainState
from imitate.registry.authors import paper_recipe
from imitate.registry.config import TRPOConfig, apply_overrides, to_dict
from imitate.registry.tasks import Task
from imitate.sim.samplers import sampler_config
from imitate.stages.harness import (
    BUDGET_EVAL_EPISODES,
    BUDGET_EVAL_EVERY,
    BUDGET_KEYS,
    RUN_FILES,
    TIMING_KEYS,
    RunStopped,
    TensorBoardLog,
    budget_eval,
    evaluation,
    load_policy,
    run_trpo,
    save_policy,
)
from imitate.store.runs import (
    expert_dir,
)

__all__ = [
    "BUDGET_EVAL_EPISODES",
    "BUDGET_EVAL_EVERY",
    "BUDGET_KEYS",
    "RUN_FILES",
    "TIMING_KEYS",
    "RunStopped",
    "TensorBoardLog",
    "budget_eval",
    "evaluation",
    "expert_config",
    "load_policy",
    "run_trpo",
    "save_policy",
    "train_expert",
]


def expert_config(
    task: Task,
    iterations: int | None = None,
    batch_size: int | None = None,
    overrides: list[str] | None = None,
    recipe: str = "",
) -> TRPOConfig:
    """The registry's expert TRPO settings for ``task`` (protocol §8), optionally changed.

    ``recipe="paper"``: the authors' own expert settings where they differ from the registry's
    (``registry.authors.PAPER_RECIPES``: HalfCheetah, Hopper, Walker), before ``iterations``,
    ``batch_size`` and ``overrides``.
    """
    settings: dict[str, Any] = {
        "iterations": task.expert_iters, "batch_size": task.expert_batch,
        "hidden": task.expert_hidden, "lam": task.expert_lam,
        "cg_damping": task.expert_cg_damping, "vf_cg_damping": task.expert_cg_damping,
    }  # fmt: skip
    if recipe == "paper":
        settings.update(paper_recipe(task.name))
    elif recipe:
        raise ValueError(f"unknown expert recipe {recipe!r} (paper, or none: the registry's)")
    if iterations is not None:
        settings["iterations"] = iterations
    if batch_size is not None:
        settings["batch_size"] = batch_size
    return apply_overrides(TRPOConfig(**settings), overrides or [])


def train_expert(
    task: Task,
    results: Path,
    seed: int = 0,
    iterations: int | None = None,
    batch_size: int | None = None,
    overrides: list[str] | None = None,
    force: bool = False,
    backend: str = "gymnasium",
    stop: Callable[[], bool] | None = None,
    tensorboard: Path | None = None,
    recipe: str = "",
) -> dict[str, Any]:
    """Train (or resume, or skip if done) ``task``'s expert; returns its ``eval.json`` record.

    ``stop`` is asked after every iteration (``run_trpo``); experts keep their checkpoints.
    ``tensorboard``: a root directory; the expert's scalars go to ``ROOT/experts/TASK``.
    ``recipe``: ``expert_config``'s (``paper``: the authors' settings).
    """
    torch.set_num_threads(1)
    cfg = expert_config(task, iterations, batch_size, overrides, recipe)
    sampling = sampler_config(task, backend)
    config = {
        "task": task.name,
        "algo": "expert",
        "seed": seed,
        "env_id": task.env_id,
        "trpo": to_dict(cfg),
        "sampler": to_dict(sampling),
        "task_spec": dataclasses.asdict(task),
    }
    out = expert_dir(results, task.name)
    torch.manual_seed(seed)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, cfg.hidden, cfg.nonlin)
    state = TrainState(policy, ValueNet(task.obs_dim, cfg.hidden, cfg.nonlin), EnvReward())
    board = tensorboard / out.relative_to(results) if tensorboard is not None else None
    return run_trpo(out, task, state, cfg, sampling, seed, config, f"expert {task.name}", force,
                    stop=stop, tensorboard=board)  # fmt: skip
