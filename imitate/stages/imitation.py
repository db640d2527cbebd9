"""Stage 3: BC, FEM, GTAL and GAIL on the expert dataset (paper section 6; protocol §4-7).

FEM, GTAL and GAIL are one call of the expert's TRPO harness (``expert.run_trpo``) with a
different cost learner; BC is ``bc.train_bc``.  Each run writes
``results/runs/TASK/ALGO/trajs-K/seed-S/``: ``config.json`` (with the keys ``task``, ``algo``,
``trajectories``, ``seed``, ``causal_entropy``), ``progress.csv``, ``policy.pt`` and, last,
``eval.json`` (50 deterministic rollouts of the last snapshot; BC: the best-validation one).
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.learn.bc import BCConfig, train_bc
from imitate.learn.nets import Policy, ValueNet, make_policy
from imitate.learn.trpo import TrainState
from imitate.registry.algorithms import UnknownAlgorithm, resolve
from imitate.registry.config import GAILConfig, SamplerConfig, TRPOConfig, apply_overrides, to_dict
from imitate.registry.tasks import Task
from imitate.sim.rollout import Batch, evaluate
from imitate.sim.samplers import make_sampler, sampler_config
from imitate.stages.demos import Demos, dataset_file, load_demos
from imitate.stages.harness import (
    BUDGET_EVAL_EPISODES,
    BUDGET_EVAL_EVERY,
    TensorBoardLog,
    evaluation,
    run_trpo,
    save_policy,
)
from imitate.store.identity import is_done, refuse_to_replace
from imitate.store.runs import (
    CSVLog,
    ImitateError,
    dataset_digest,
    ensure_writable,
    provenance,
    read_json,
    run_lock,
    write_json,
)


def run_dir(
    results: Path,
    task: str,
    algo: str,
    k: int,
    seed: int,
    causal_entropy: float,
    root: str = "runs",
) -> Path:
    """``results/ROOT/TASK/ALGO[-entL]/trajs-K/seed-S`` (ROOT: ``runs``, or a preset's)."""
    name = algo if causal_entropy == 0 else f"{algo}-ent{causal_entropy:g}"
    return results / root / task / name / f"trajs-{k}" / f"seed-{seed}"


def imitation_config(
    task: Task,
    iterations: int | None = None,
    batch_size: int | None = None,
    causal_entropy: float = 0.0,
    overrides: list[str] | None = None,
) -> TRPOConfig:
    """The Table 2 budget and the imitation TRPO settings (100-100 tanh, protocol §2-3)."""
    cfg = TRPOConfig(
        iterations=task.imitation_iters if iterations is None else iterations,
        batch_size=task.steps_per_iter if batch_size is None else batch_size,
        causal_entropy=causal_entropy,
    )
    return apply_overrides(cfg, overrides or [])


def run(
    task: Task,
    algo: str,
    trajectories: int,
    seed: int,
    results: Path,
    iterations: int | None = None,
    batch_size: int | None = None,
    causal_entropy: float = 0.0,
    overrides: list[str] | None = None,
    force: bool = False,
    root: str = "runs",
    backend: str = "gymnasium",
    stop: Callable[[], bool] | None = None,
    tensorboard: Path | None = None,
) -> dict[str, Any]:
    """Run (resume, or skip if done) one imitation run; returns its ``eval.json`` record.

    For BC, ``iterations`` is the number of minibatch steps.  ``root`` is the directory under
    ``results`` that holds the run (presets other than ``paper`` keep theirs apart).  ``stop``
    (TRPO runs) is asked after every iteration; when it says so the run keeps its checkpoint
    and raises ``expert.RunStopped`` (``run-all --until``).  ``tensorboard``: a root directory;
    the run's ``progress.csv`` rows also go there as scalars, under the run's results path.
    """
    try:
        spec = resolve(algo)
    except UnknownAlgorithm as e:
        raise ImitateError(str(e)) from None
    algo = spec.name
    if trajectories <= 0:
        raise ImitateError(f"--trajectories must be positive, got {trajectories}")
    if causal_entropy < 0 or not np.isfinite(causal_entropy):
        raise ImitateError(f"--causal-entropy must be a finite number >= 0, got {causal_entropy}")
    if spec.trainer == "direct" and causal_entropy:
        raise ImitateError(f"--causal-entropy applies to TRPO methods, not {algo}")
    torch.set_num_threads(1)
    demos = load_demos(results, task, trajectories)
    demos_file = dataset_file(results, task.name)
    out = run_dir(results, task.name, algo, trajectories, seed, causal_entropy, root)
    config: dict[str, Any] = {
        "task": task.name,
        "algo": algo,
        "trajectories": trajectories,
        "seed": seed,
        "causal_entropy": causal_entropy,
        "algo_version": spec.version,
        **({"algo_ref": spec.ref} if spec.ref and spec.ref != algo else {}),
        "env_id": task.env_id,
        "dataset": {
            "path": str(demos_file),
            # the demos.npz's hash, whichever file was read (a pairs.npz records its source)
            "sha256": dataset_digest(results, task.name),
            "pairs": len(demos.obs),
        },  # fmt: skip
        "task_spec": dataclasses.asdict(task),
    }
    sampling = sampler_config(task, backend)
    torch.manual_seed(seed)
    board = tensorboard / out.relative_to(results) if tensorboard is not None else None
    if spec.trainer == "direct":  # BC, the one direct trainer
        bc = BCConfig(steps=iterations or task.bc_steps, eval_every=task.bc_eval_every)
        config = {**config, "bc": to_dict(bc), "sampler": to_dict(sampling)}
        return _run_bc(out, task, demos, seed, config, bc, sampling, force, board)
    cfg = imitation_config(task, iterations, batch_size, causal_entropy, overrides)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, cfg.hidden, cfg.nonlin)
    policy.update_obsnorm(demos.obs)  # --obsnorm_mode expertdata (protocol §2)
    if algo == "gail":  # its discriminator's settings, recorded whole
        config["gail"] = to_dict(GAILConfig())
    try:
        cost = spec.load()(task, demos, seed)
    except TypeError as e:  # a plug-in whose constructor is not (task, demos, seed)
        raise ImitateError(f"cannot build {spec.ref or algo} as CLASS(task, demos, seed): "
                           f"{e}") from None  # fmt: skip
    if not spec.in_paper:  # a plug-in: its every reward is checked before TRPO uses it
        cost = CheckedCost(cost, spec.ref or algo)
    value = ValueNet(task.obs_dim, cfg.hidden, cfg.nonlin)
    # Ho's imitate_mj.py seeds the value function's obs-norm with the expert observations too
    # (``vf.update_obsnorm``, --obsnorm_mode expertdata).
    value.obsnorm.update(demos.obs)
    state = TrainState(policy, value, cost)
    config["trpo"] = to_dict(cfg)
    config["sampler"] = to_dict(sampling)
    # Informational (identity.comparable ignores it): the budget curve changes no training number.
    config["budget_eval"] = {"every": BUDGET_EVAL_EVERY, "episodes": BUDGET_EVAL_EPISODES}
    title = f"{algo} {task.name} k={trajectories} seed={seed}"
    # Only in-flight checkpoints are committed; a finished run keeps policy.pt and eval.json.
    try:
        record = run_trpo(out, task, state, cfg, sampling, seed, config, title, force,
                          budget_every=BUDGET_EVAL_EVERY, stop=stop, keep_checkpoint=False,
                          tensorboard=board)  # fmt: skip
        (out / "failed.json").unlink(missing_ok=True)
        if not record.get("reused"):
            _record_components(out, task, state.policy, seed)
        return record
    except BadReward as e:  # under `run` as under `run-all`: failed.json, no eval.json
        write_json(out / "failed.json", {"error": str(e), "traceback": traceback.format_exc()})
        raise ImitateError(str(e)) from None


class BadReward(ImitateError):
    """A plug-in's ``reward`` returned what TRPO cannot use."""


class CheckedCost:
    """A plug-in's cost learner, its ``reward`` checked every call: shape (N,), finite.

    A NaN reward would otherwise stop learning silently (KL 0) and still land in Table 3.
    Everything else passes through unchanged, so the numbers are the plug-in's own.
    """

    def __init__(self, inner: Any, label: str):
        self.inner, self.label = inner, label

    def reward(self, batch: Any) -> np.ndarray:
        """The inner reward, refused unless it is ``(batch.num_steps,)`` and finite."""
        r = np.asarray(self.inner.reward(batch))
        n = batch.num_steps
        if r.shape != (n,):
            raise BadReward(f"{self.label}: reward() returned shape {r.shape} for a batch of "
                            f"{n} pairs; it must be ({n},)")  # fmt: skip
        bad = ~np.isfinite(r)
        if bad.any():
            first = int(np.argmax(bad))
            raise BadReward(f"{self.label}: reward() returned {int(bad.sum())} non-finite "
                            f"values (the first at pair {first}: {r[first]})")  # fmt: skip
        return r

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _run_bc(out: Path, task: Task, demos: Demos, seed: int, config: dict[str, Any],
            cfg: BCConfig, sampling: SamplerConfig, force: bool,
            board: Path | None = None) -> dict[str, Any]:  # fmt: skip
    ensure_writable(out)
    with run_lock(out):
        if not force and is_done(out, config):
            return {**read_json(out / "eval.json"), "reused": True}
        if not force:
            refuse_to_replace(out, config)
        (out / "eval.json").unlink(missing_ok=True)
        write_json(out / "config.json", {**config, **provenance()})
        progress = CSVLog(out / "progress.csv", [])
        tb = TensorBoardLog(board) if board is not None else None

        def log(row: dict[str, Any]) -> None:
            progress.append(row)
            if tb is not None:
                tb.append(row, int(row["step"]))

        t0 = time.perf_counter()
        try:
            best, ev = train_and_evaluate_bc(task, demos, seed, cfg, sampling, log)
        finally:
            if tb is not None:
                tb.close()
        save_policy(out / "policy.pt", best, task)
        write_json(out / "wall.json", {"train_s": time.perf_counter() - t0, "env_steps": 0})
        record = evaluation(ev.returns, ev.lengths, deterministic=True, seed=seed, env_steps=0)
        _record_components(out, task, best, seed)
        write_json(out / "eval.json", record)
        return record


def train_and_evaluate_bc(
    task: Task,
    demos: Demos,
    seed: int,
    cfg: BCConfig,
    sampling: SamplerConfig,
    log: Callable[[dict[str, float]], None],
    policy: Policy | None = None,
) -> tuple[Policy, Batch]:
    """BC's training and evaluation as a run makes them: (the kept snapshot, its evaluation).

    Call it after ``torch.manual_seed(seed)``, as ``run`` does: the fresh policy's weights come
    from torch's generator.  ``policy``: a policy to train instead (``scripts/bc_ablation.py``
    passes one with an ingredient changed).
    """
    if policy is None:
        policy = make_policy(task.obs_dim, task.act_dim, task.discrete)
    best = train_bc(policy, demos.obs, demos.acts, cfg, np.random.default_rng([seed, 0xBC]), log)
    sampler = make_sampler(task, sampling.num_envs, sampling.backend)
    return best, evaluate(sampler, best.actor(deterministic=True), task.eval_trajs, seed)


COMPONENT_EPISODES = 5
"""Episodes of every finished MuJoCo run's ``components.json`` (its reward terms)."""


def _record_components(out: Path, task: Task, policy: Any, seed: int) -> None:
    """The run's reward terms and action statistics (``stages.components``), MuJoCo tasks only.

    Informational: its own env and RNG, so no number of the run changes.
    """
    if task.is_mujoco:
        from imitate.stages.components import components, write_components

        write_components(out, components(task, policy, COMPONENT_EPISODES, seed, True))
