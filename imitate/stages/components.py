"""What a policy's return is made of: the env's reward terms per episode, and how it acts.

A locomotion return is forward progress less a control cost (plus, on some tasks, a survival
bonus and a contact cost).  Two policies of one return can differ in all of them: one that runs
fast while pushing its actions far past their bounds pays a large control cost.  ``components``
scores a policy through Gymnasium's own ``env.step`` and sums, per episode, every ``reward_*``
term of its ``info`` (``reward_forward``, ``reward_ctrl``, ``reward_contact``,
``reward_survive``), and records the share of action components outside the action bounds and
the mean |action|.  Every finished MuJoCo imitation run writes it as ``components.json``
beside its ``eval.json`` (5 deterministic episodes); ``imitate components`` writes it for an
expert or an older run.  The report sets the locomotion GAIL cells beside their expert's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imitate.learn.nets import Policy
from imitate.registry.tasks import Task
from imitate.sim.envs import make_env
from imitate.store.runs import ImitateError, provenance, write_json

COMPONENTS_FILE = "components.json"


def components(task: Task, policy: Policy, episodes: int, seed: int, deterministic: bool) -> dict:
    """Per-episode sums of the env's reward terms, returns, lengths, and action statistics."""
    if not task.is_mujoco:
        raise ImitateError(f"{task.name} has no reward terms to split (a classic-control task)")
    env = make_env(task)
    act = policy.actor(deterministic=deterministic)
    rng = np.random.default_rng([seed, 0xC0])
    lo, hi = env.action_space.low, env.action_space.high
    terms: dict[str, list[float]] = {}
    returns, lengths, outside, total, abs_sum = [], [], 0, 0, 0.0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        sums: dict[str, float] = {}
        ret, n, done = 0.0, 0, False
        while not done:
            a = np.asarray(act(obs[None].astype(np.float64), rng)[0], dtype=np.float64)
            outside += int(((a < lo) | (a > hi)).sum())
            total, abs_sum = total + a.size, abs_sum + float(np.abs(a).sum())
            obs, r, term, trunc, info = env.step(a)
            for k, v in info.items():
                if k.startswith("reward_"):
                    sums[k] = sums.get(k, 0.0) + float(v)
            ret, n, done = ret + float(r), n + 1, term or trunc
        for k, v in sums.items():
            terms.setdefault(k, []).append(v)
        returns.append(ret)
        lengths.append(n)
    return {"episodes": episodes, "deterministic": deterministic, "seed": seed,
            "returns": returns, "lengths": lengths, "terms": terms,
            "outside_bounds": outside / max(total, 1),
            "mean_abs_action": abs_sum / max(total, 1)}  # fmt: skip


def write_components(out: Path, record: dict[str, Any]) -> Path:
    """``components.json`` in ``out`` (a run's or an expert's directory), with its provenance."""
    write_json(out / COMPONENTS_FILE, {**record, **provenance()})
    return out / COMPONENTS_FILE
