"""When two runs are the same experiment: one definition for ``run``, ``run-all`` and resume.

A run is identified by what shapes its numbers: task, algorithm (by its ``name`` and
``version``, not the module a plug-in was loaded from), dataset (by its sha256, not the path it
was read through), budgets and hyperparameters.  Provenance (revision, versions, machine) and
informational copies (the task's registry entry, the budget-curve settings) are not part of it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from imitate.store.runs import ImitateError, json_default

PROVENANCE_KEYS = ("git_revision", "versions", "trained_by")
# ``algo_ref``: where a plug-in was loaded from; a plug-in is known by its name and version.
INFORMATIONAL_KEYS = ("task_spec", "budget_eval", "algo_ref")
"""Config entries that change no number: left out when deciding whether a run is done."""


def is_done(out: Path, config: dict[str, Any]) -> bool:
    """Whether ``out`` holds a finished run (``eval.json``) of exactly ``config``.

    Provenance (git revision, versions) is ignored: the same experiment rerun elsewhere is done.
    """
    if not (out / "eval.json").exists() or not (out / "config.json").exists():
        return False
    try:
        old = json.loads((out / "config.json").read_text())
        json.loads((out / "eval.json").read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False
    return comparable(old) == comparable(json.loads(json.dumps(config, default=json_default)))


def same_experiment(old: dict[str, Any], new: dict[str, Any]) -> bool:
    """Whether a checkpoint made under config ``old`` may be resumed under config ``new``.

    As ``is_done``'s comparison, except that the TRPO budget may differ (an expert is extended
    by a larger ``--iterations``).  An older ``algo_version`` or another dataset is not.
    """

    def core(config: dict[str, Any]) -> dict[str, Any]:
        c = comparable(json.loads(json.dumps(config, default=json_default)))
        if "trpo" in c:
            c["trpo"] = {k: v for k, v in c["trpo"].items() if k != "iterations"}
        return c

    return core(old) == core(new)


def comparable(config: dict[str, Any]) -> dict[str, Any]:
    """The part of a run's config that defines the experiment.

    Drops provenance and the informational copy of the task's registry entry, and fills fields
    added in later revisions with their defaults, so older finished runs still count.
    """
    from imitate.registry.config import (
        SamplerConfig,
        default_num_envs,
        split_sampler,
        to_dict,
        with_algo_defaults,
        with_trpo_defaults,
    )

    out = {k: v for k, v in config.items() if k not in (*PROVENANCE_KEYS, *INFORMATIONAL_KEYS)}
    if isinstance(out.get("dataset"), dict):  # the file by its hash, read through any path
        out["dataset"] = {k: v for k, v in out["dataset"].items() if k != "path"}
    out = with_algo_defaults(out)
    if "trpo" in out:
        # In older revisions the sampler's settings were recorded inside ``trpo``.
        legacy = {**to_dict(SamplerConfig()), **split_sampler(out["trpo"])[1]}
        out["sampler"] = out.get("sampler") or legacy
        out["trpo"] = with_trpo_defaults(out["trpo"])
    elif "bc" in out and "sampler" not in out:
        # In older revisions BC recorded only its evaluation backend, which ran with that
        # backend's default number of envs.
        from imitate.registry.tasks import TASKS

        backend = out.pop("backend", "gymnasium")
        task = TASKS.get(out.get("task", ""))
        mujoco = task.is_mujoco if task is not None else False
        out["sampler"] = {"backend": backend, "num_envs": default_num_envs(backend, mujoco)}
    return out


def difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    """What tells two configs apart, as ``key: old -> new`` (nested keys dotted), or ``""``."""
    a = comparable(json.loads(json.dumps(old, default=json_default)))
    b = comparable(json.loads(json.dumps(new, default=json_default)))
    out: list[str] = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            out += [f"{key}.{k}: {x.get(k)!r} -> {y.get(k)!r}"
                    for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)]  # fmt: skip
        elif x != y:
            out.append(f"{key}: {x!r} -> {y!r}")
    return ", ".join(out)


def refuse_to_replace(out: Path, config: dict[str, Any]) -> None:
    """Raise unless ``out`` is empty, unfinished, or a finished run of exactly ``config``.

    A finished run is a result: replacing it takes ``--force`` (or another ``--results``).
    """
    if not (out / "eval.json").exists() or is_done(out, config):
        return
    try:
        old = json.loads((out / "config.json").read_text())
    except (OSError, ValueError):
        return  # no readable config: nothing to compare, the run is redone as before
    raise ImitateError(
        f"{out} holds a finished run of another configuration ({difference(old, config)}); "
        "rerun with --force to replace it, or give another --results"
    )
