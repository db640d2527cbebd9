"""The run lifecycle shared by experts and TRPO imitation runs.

lock -> done? -> config -> progress -> checkpoint -> policy -> wall -> eval: ``run_trpo`` does it
for any TRPO run (experts, FEM, GTAL, GAIL, plug-ins), with the policy file format
(``save_policy`` / ``load_policy``), the ``eval.json`` record (``evaluation``), budget-curve
evaluations, TensorBoard scalars, and the stop hook of ``run-all --until``.  Paths, atomic
writes, locks and the staleness rule live below it, in the torch-free ``runs``.
"""

from __future__ import annotations

import dataclasses
import io
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.learn.nets import Policy, make_policy, policy_spec
from imitate.learn.trpo import TrainState, train
from imitate.registry.config import (
    SamplerConfig,
    TRPOConfig,
    split_sampler,
    to_dict,
    with_trpo_defaults,
)
from imitate.registry.tasks import Task
from imitate.sim.rollout import SamplerProtocol, evaluate
from imitate.sim.samplers import make_sampler
from imitate.stages.display import ProgressDisplay
from imitate.store.identity import is_done, refuse_to_replace, same_experiment
from imitate.store.lineage import trained_by, warn_if_versions_changed
from imitate.store.runs import (
    CSVLog,
    ImitateError,
    atomic_write_bytes,
    corrupt,
    ensure_writable,
    provenance,
    read_json,
    run_lock,
    write_json,
)

TIMING_KEYS = ("sample_s", "update_s")


def save_policy(path: Path, policy: Policy, task: Task) -> None:
    """Write a policy file that evaluation can load with no training state."""
    buf = io.BytesIO()
    torch.save({"task": task.name, "spec": policy_spec(policy), "state": policy.state_dict()}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_policy(path: Path, task: Task | None = None) -> tuple[Policy, str]:
    """Load a policy file; returns the policy and its task name.  Bad files raise ImitateError."""
    blob = _load_torch(path)
    try:
        policy = make_policy(**{**blob["spec"], "hidden": tuple(blob["spec"]["hidden"])})
        policy.load_state_dict(blob["state"])
        name = str(blob["task"])
    except (KeyError, TypeError, RuntimeError) as e:
        raise ImitateError(f"{path} is not an imitate policy file: {e}") from None
    if task is not None:
        if name != task.name:
            raise ImitateError(f"{path} is a policy for {name!r}, not {task.name!r}")
        if policy.obs_dim != task.obs_dim or policy.act_dim != task.act_dim:
            raise ImitateError(f"{path} has the wrong dimensions for {task.name}")
    return policy, name


def _load_torch(path: Path) -> dict[str, Any]:
    if path.is_dir():
        raise ImitateError(f"{path} is a directory, not a file")
    if not path.is_file():
        raise ImitateError(f"missing file: {path}")
    try:
        # torch warns about odd pickle protocols in garbage before it fails; the error says enough
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # on garbage torch.load raises nearly anything (Key/Index/struct...)
        raise corrupt(path, e) from None
    if not isinstance(blob, dict):
        raise ImitateError(f"corrupt file {path}: not a dict")
    return blob


def evaluation(returns: np.ndarray, lengths: np.ndarray, **extra: Any) -> dict[str, Any]:
    """The ``eval.json`` record of a set of rollouts."""
    return {
        "returns": [float(r) for r in returns],
        "lengths": [int(n) for n in lengths],
        "mean": float(np.mean(returns)),
        "std": float(np.std(returns)),
        "episodes": len(returns),
        **extra,
    }


CHECKPOINT_S = 30.0
"""The most seconds of training a run killed outright (SIGKILL, a power cut) can lose."""

RUN_FILES = ("eval.json", "checkpoint.pt", "policy.pt", "progress.csv", "timing.csv", "wall.json",
             "components.json")  # fmt: skip
BUDGET_EVAL_EVERY = 25
"""Iterations between the budget-curve evaluations of a TRPO imitation run."""
BUDGET_EVAL_EPISODES = 10
"""Deterministic episodes per budget-curve evaluation."""
BUDGET_KEYS = ("budget_eval_mean", "budget_eval_std")


class TensorBoardLog:
    """The rows of ``progress.csv`` as TensorBoard scalars, in one directory per run."""

    def __init__(self, directory: Path):
        """Open an event writer in ``directory`` (needs ``pip install 'imitate[tensorboard]'``)."""
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise ImitateError("--tensorboard needs `pip install 'imitate[tensorboard]'`") from None
        self.writer = SummaryWriter(log_dir=str(directory))

    def append(self, row: dict[str, Any], step: int) -> None:
        """Every finite number of ``row`` but ``iter`` / ``step``, at ``step``."""
        for key, value in row.items():
            if key not in ("iter", "step") and isinstance(value, int | float):
                if np.isfinite(value):
                    self.writer.add_scalar(key, float(value), global_step=step)
        self.writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        self.writer.close()


class RunStopped(ImitateError):
    """A run stopped on request (``run-all --until``) after saving its checkpoint."""


def budget_eval(
    sampler: SamplerProtocol, policy: Policy, seed: int, iteration: int
) -> dict[str, float]:
    """Score the current deterministic policy on 10 episodes for the budget curve.

    Its own seeds ``(seed, 0xB0D6, iteration)`` and the sampler reseeds every env on each
    call, so the training batches are the same with and without these evaluations (tested).
    """
    ev = sampler.sample(policy.actor(deterministic=True), seed=(seed, 0xB0D6, iteration),
                        episodes=BUDGET_EVAL_EPISODES)  # fmt: skip
    return {
        "budget_eval_mean": float(ev.returns.mean()),
        "budget_eval_std": float(ev.returns.std()),
    }


def run_trpo(
    out: Path,
    task: Task,
    state: TrainState,
    cfg: TRPOConfig,
    sampling: SamplerConfig,
    seed: int,
    config: dict[str, Any],
    title: str,
    force: bool = False,
    budget_every: int = 0,
    stop: Callable[[], bool] | None = None,
    keep_checkpoint: bool = True,
    tensorboard: Path | None = None,
) -> dict[str, Any]:
    """A checkpointed, resumable TRPO run in ``out``, shared by experts and FEM/GTAL/GAIL.

    Skips a finished run whose ``config.json`` matches; resumes from ``checkpoint.pt``; writes
    ``policy.pt`` and, last, ``eval.json`` (50 deterministic rollouts of the last snapshot).
    ``budget_every`` > 0 adds the budget-curve columns to ``progress.csv`` (``budget_eval``
    after every that many iterations and after the last; empty elsewhere).  ``stop`` is asked
    after each iteration's checkpoint; when it says so the run raises ``RunStopped``, and
    rerunning resumes it bit-identically.  ``keep_checkpoint=False`` deletes ``checkpoint.pt``
    once ``eval.json`` exists (imitation runs: only in-flight checkpoints are committed).
    ``tensorboard``: a directory that also gets every ``progress.csv`` row as scalars.
    """
    ensure_writable(out)
    with run_lock(out):
        if force:
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
        if is_done(out, config):
            return {**read_json(out / "eval.json"), "reused": True}
        if not keep_checkpoint:  # an imitation run: a finished one is a result, never replaced
            refuse_to_replace(out, config)
        eval_path, ckpt_path = out / "eval.json", out / "checkpoint.pt"
        rows, timing, lineage = [], [], None  # lineage: the checkpoint's trained_by
        if ckpt_path.exists():
            _check_checkpoint_is_this_run(out / "config.json", config, ckpt_path)
            rows, timing, lineage = _resume(ckpt_path, state, cfg, sampling, seed)
        eval_path.unlink(missing_ok=True)
        prov = provenance()
        prov["trained_by"] = trained_by(out / "config.json", prov, len(rows), lineage)
        warn_if_versions_changed(prov["trained_by"], title, len(rows))
        write_json(out / "config.json", {**config, **prov})
        progress, timing_log = (
            CSVLog(out / "progress.csv", rows),
            CSVLog(out / "timing.csv", timing),
        )
        capped = dataclasses.replace(task, horizon=cfg.max_traj_len) if cfg.max_traj_len else task
        sampler = make_sampler(capped, sampling.num_envs, sampling.backend)
        scorer = make_sampler(task, backend=sampling.backend) if budget_every > 0 else None
        board = TensorBoardLog(tensorboard) if tensorboard is not None else None
        saved = [time.monotonic()]  # when the last checkpoint was written
        with ProgressDisplay(title, cfg.iterations, state.iteration) as display:

            def log(st: TrainState, row: dict[str, float]) -> None:
                prow = {k: v for k, v in row.items() if k not in TIMING_KEYS}
                if scorer is not None:
                    due = st.iteration % budget_every == 0 or st.iteration == cfg.iterations
                    prow.update(budget_eval(scorer, st.policy, seed, st.iteration) if due
                                else dict.fromkeys(BUDGET_KEYS, float("nan")))  # fmt: skip
                secs = row["sample_s"] + row["update_s"]
                prev = rows[-1]["env_steps"] if rows else 0
                trow = {"iter": row["iter"], **{k: row[k] for k in TIMING_KEYS},
                        "steps_per_s": (prow["env_steps"] - prev) / max(secs, 1e-9)}  # fmt: skip
                rows.append(prow)
                timing.append(trow)
                stopping = stop is not None and st.iteration < cfg.iterations and stop()
                # a checkpoint at most every CHECKPOINT_S seconds, at the last iteration and
                # at a stop: a run killed outright resumes from the last one, bit-identically
                # (each batch's seed is (seed, iteration)), and short iterations (CartPole's
                # take a tenth of a second) do not spend a tenth of their time pickling
                now = time.monotonic()
                if stopping or st.iteration == cfg.iterations or now - saved[0] >= CHECKPOINT_S:
                    # the rows, and the lineage (config.json's too) kept with the rows it made
                    tables = {"rows": rows, "timing": timing, "trained_by": prov["trained_by"]}
                    _save_checkpoint(ckpt_path, st, cfg, sampling, seed, tables)
                    saved[0] = now
                progress.append(prow)
                timing_log.append(trow)
                if board is not None:
                    board.append(prow, st.iteration)
                display.update(st.iteration, {
                    "return": prow["return_mean"], "kl": prow["kl"], "entropy": prow["entropy"],
                    "steps/s": trow["steps_per_s"]})  # fmt: skip
                if stopping:
                    raise RunStopped(f"{title}: stopped after iteration {st.iteration} of "
                                     f"{cfg.iterations}; {ckpt_path} resumes it")  # fmt: skip

            # The last batch's mean episode length sizes EnvPool's pool; a resumed run
            # starts from the one its checkpoint's last row recorded, as train() left it.
            hint = float(rows[-1]["length_mean"]) if rows else 0.0
            try:
                train(state, sampler, cfg, seed, log, length_hint=hint, time_horizon=task.horizon)
            finally:
                if board is not None:
                    board.close()
        save_policy(out / "policy.pt", state.policy, task)
        t0 = time.perf_counter()
        if capped is not task:  # trained longer (protocol §8), evaluated on the task's horizon
            sampler = make_sampler(task, sampling.num_envs, sampling.backend)
        ev = evaluate(sampler, state.policy.actor(deterministic=True), task.eval_trajs, seed)
        train_s = float(sum(t["sample_s"] + t["update_s"] for t in timing))
        # Wall times apart from eval.json, so that eval.json is a pure function of the seed.
        write_json(out / "wall.json", {"train_s": train_s, "eval_s": time.perf_counter() - t0,
                                       "env_steps": state.env_steps})  # fmt: skip
        record = evaluation(ev.returns, ev.lengths, deterministic=True, seed=seed,
                            env_steps=state.env_steps)  # fmt: skip
        write_json(eval_path, record)
        if not keep_checkpoint:
            ckpt_path.unlink(missing_ok=True)
        return record


def _check_checkpoint_is_this_run(config_path: Path, config: dict[str, Any], ckpt: Path) -> None:
    """Refuse to resume a checkpoint of another experiment in the same place.

    The checkpoint's own check (``_resume``) sees only the TRPO config and the seed; the run's
    ``config.json`` also records the algorithm's version and the dataset's hash, so a run in
    flight when a fidelity fix landed, or when its dataset was resampled, is not continued on
    the new code or data.  (``run-all`` restarts such runs itself: they are stale.)
    """
    if not config_path.exists():
        return
    try:
        old = read_json(config_path)
    except ImitateError:
        return  # an unreadable config: _resume's own comparison decides
    if not same_experiment(old, config):
        raise ImitateError(
            f"{ckpt} belongs to another experiment (an older algorithm version, another "
            "dataset or another config); rerun with --force to start over"
        )


def _save_checkpoint(
    path: Path,
    st: TrainState,
    cfg: TRPOConfig,
    sampling: SamplerConfig,
    seed: int,
    tables: dict[str, list[dict[str, Any]]],
) -> None:
    buf = io.BytesIO()
    torch.save(
        {
            "trpo": to_dict(cfg),
            "sampler": to_dict(sampling),
            "seed": seed,
            "iteration": st.iteration,
            "env_steps": st.env_steps,
            "policy": st.policy.state_dict(),
            "value": st.value.state_dict(),
            "cost": st.cost.state_dict(),
            **tables,
        },
        buf,
    )
    atomic_write_bytes(path, buf.getvalue())


def _resume(
    path: Path, st: TrainState, cfg: TRPOConfig, sampling: SamplerConfig, seed: int
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]] | None]:
    """Restore ``st`` from a checkpoint made with the same config (a larger budget is allowed).

    Returns its progress and timing rows and its ``trained_by`` (None in checkpoints written
    before they kept it).  Those of older revisions keep the sampler's settings in ``trpo``.
    """
    blob = _load_torch(path)
    try:
        old = with_trpo_defaults(dict(blob["trpo"]))
        same = {**old, "iterations": cfg.iterations} == with_trpo_defaults(to_dict(cfg))
        old_sampler = {**to_dict(SamplerConfig()), **split_sampler(dict(blob["trpo"]))[1],
                       **blob.get("sampler", {})}  # fmt: skip
        same = same and old_sampler == to_dict(sampling)
        if not same or blob["seed"] != seed or blob["iteration"] > cfg.iterations:
            raise ImitateError(
                f"checkpoint {path} was made with another config or seed; rerun with --force "
                "to start over"
            )
        st.policy.load_state_dict(blob["policy"])
        st.value.load_state_dict(blob["value"])
        st.cost.load_state_dict(blob["cost"])
        st.iteration, st.env_steps = int(blob["iteration"]), int(blob["env_steps"])
        return list(blob["rows"]), list(blob["timing"]), blob.get("trained_by")
    except (KeyError, TypeError, RuntimeError) as e:
        raise ImitateError(f"corrupt checkpoint {path}: {e}; rerun with --force") from None
