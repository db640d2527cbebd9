"""The sampler's loop over a batch step: all of a lockstep's envs at once, bit for bit.

``collect`` is ``Sampler._collect`` for envs that ``batch_step`` steps together: the same seeds,
actor calls, episode starts and ends, with each lockstep's bookkeeping (recording observations,
actions and rewards, advancing the step counters) one numpy call each instead of one per env.
``tests/sim/test_batch_step.py`` compares whole batches with the one-by-one loop's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np

from imitate.sim.batch_step import BatchStep
from imitate.sim.loop_step import LoopStep


def pending_steps(done_len: list[int], t_active: np.ndarray, horizon: int) -> float:
    """The pairs the running episodes will still add, at the mean finished length.

    ``done_len``: [sum, count] of the finished episodes' lengths; ``t_active``: the running
    episodes' steps so far.  The sampler starts an episode only while steps + this < its quota,
    so a batch overshoots ``min_steps`` by about one episode, not one per env.
    """
    mean_len = done_len[0] / done_len[1] if done_len[1] else horizon
    return np.maximum(mean_len - t_active, 1.0).sum()


Pieces = tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]],
               list[tuple[int, int, bool, np.ndarray]]]  # fmt: skip


def collect(step: BatchStep | LoopStep, envs: Sequence[gymnasium.Env], task: Any, actor: Any,
            seq: np.random.SeedSequence, min_steps: int | None,
            episodes: int | None) -> Pieces | None:  # fmt: skip
    """``Sampler._collect`` with every lockstep's envs stepped by ``step``: the same pieces.

    The same seeds, the same actor calls, and the same decisions at the same points: where
    the one-by-one loop ends env i's episode at position j of a lockstep, it asks whether to
    start another with the steps and step counters it has then (those of the envs before j
    already advanced, the others not), and so does this.  Returns None, before stepping
    anything, if the actor's first actions are not a float64 (k, act_dim) array: then the
    sampler steps env by env (Gymnasium's control cost of other dtypes differs).
    """
    n_envs, horizon, obs_dim, act_dim = len(envs), task.horizon, task.obs_dim, task.act_dim
    rng = np.random.default_rng(seq)
    env_seeds = seq.spawn(1)[0].generate_state(n_envs)
    # row i * horizon + t holds env i's step t
    obs_buf = np.zeros((n_envs * horizon, obs_dim), np.float32)
    act_buf = np.zeros((n_envs * horizon, act_dim), np.float64)
    rew_buf = np.zeros(n_envs * horizon, np.float64)
    base = np.arange(n_envs, dtype=np.int64) * horizon
    cur = np.zeros((n_envs, obs_dim), np.float32)
    t = np.zeros(n_envs, np.int64)
    active = np.zeros(n_envs, bool)
    out: list[tuple[int, int, bool, np.ndarray]] = []
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    done_len = [0, 0]
    started = steps = 0

    def want_more() -> bool:
        if min_steps is None:
            return started < episodes
        return steps + pending_steps(done_len, t[active], horizon) < min_steps

    def start(i: int, first: bool) -> None:
        nonlocal started
        obs, _ = envs[i].reset(seed=int(env_seeds[i]) if first else None)
        step.load(i)
        cur[i] = obs
        t[i] = 0
        active[i] = True
        started += 1

    def finish(i: int, n: int, term: bool) -> None:
        rows = slice(i * horizon, i * horizon + n)
        pieces.append((obs_buf[rows].copy(), act_buf[rows].copy(), rew_buf[rows].copy()))
        out.append((i, n, term, cur[i].copy()))
        active[i] = False
        done_len[0] += n
        done_len[1] += 1
        if want_more():
            start(i, first=False)

    for i in range(n_envs):
        if want_more():
            start(i, first=True)
    first, idx, at = True, np.flatnonzero(active), base[active]
    while len(idx):
        obs = cur[idx]
        acts = actor(obs, rng)
        if not (type(acts) is np.ndarray and acts.dtype == np.float64
                and acts.shape == (len(idx), act_dim)):  # fmt: skip
            if first:
                return None
            raise ValueError("the actor's actions changed type or shape within a batch")
        first = False
        ti = t[idx]
        pos = at + ti
        obs_buf[pos] = obs
        act_buf[pos] = acts
        rewards, terms = step(idx, acts, cur)
        rew_buf[pos] = rewards
        ends = (terms | (ti >= horizon - 1)).nonzero()[0]  # flatnonzero's result, 5 us sooner
        if not len(ends):  # the set of running envs is unchanged
            t[idx] = ti + 1
            steps += len(idx)
            continue
        # the one-by-one loop's order: envs before each ending one have advanced already
        before, done_to = steps, 0
        for j in ends.tolist():
            t[idx[done_to : j + 1]] = ti[done_to : j + 1] + 1
            done_to, steps = j + 1, before + j + 1
            finish(int(idx[j]), int(ti[j]) + 1, bool(terms[j]))
        t[idx[done_to:]] = ti[done_to:] + 1
        steps = before + len(idx)
        idx = np.flatnonzero(active)
        at = base[idx]
    return pieces, out
