"""Sampling complete trajectories from many environments stepped together (protocol §3).

One numpy policy forward serves every env at each step; per-env buffers are preallocated to the
episode cap, so the hot loop makes no per-step Python objects beyond what ``env.step`` returns.
``terminated`` (the env said done) and ``truncated`` (the task's cap) are recorded separately;
what to do with truncation is the learner's decision (the paper: cap = terminal).

Randomness is reseeded from ``(seed, call index)`` at every call, so a batch is a function of the
policy's weights and that pair alone.  That is what makes interrupted runs resume bit-identically.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from imitate.registry.tasks import Task
from imitate.sim.actor import Actor
from imitate.sim.batch_step import batch_step
from imitate.sim.envs import action_bounds, make_raw_env
from imitate.sim.fast_step import fast_step
from imitate.sim.lockstep import collect, pending_steps


@dataclass(frozen=True, slots=True)
class Batch:
    """Complete trajectories, concatenated.  N = total pairs, K = trajectories."""

    obs: np.ndarray
    """(N, obs_dim) float32: the observation each action was taken in."""
    acts: np.ndarray
    """(N, act_dim) float64, or (N,) int64 for discrete actions."""
    rewards: np.ndarray
    """(N,) float64: the true env rewards."""
    time: np.ndarray
    """(N,) int64: step index within its trajectory."""
    lengths: np.ndarray
    """(K,) int64."""
    terminated: np.ndarray
    """(K,) bool: the env ended the episode (otherwise the cap truncated it)."""
    final_obs: np.ndarray
    """(K, obs_dim) float32: the observation after each trajectory's last action."""
    policy_logp: np.ndarray | None = None
    """(N,) log pi(a|s) of the sampling policy, filled by ``trpo.train`` for cost learners that
    set ``needs_log_prob`` (None otherwise)."""

    @property
    def next_obs(self) -> np.ndarray:
        """(N, obs_dim) the observation after each pair (the final one at a trajectory's end)."""
        nxt = np.empty_like(self.obs)
        nxt[:-1] = self.obs[1:]
        ends = self.starts + self.lengths - 1
        nxt[ends] = self.final_obs
        return nxt

    def __post_init__(self) -> None:
        n = int(self.lengths.sum())
        for name in ("obs", "acts", "rewards", "time"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"Batch.{name} has {len(getattr(self, name))} rows, expected {n}")
        if len(self.terminated) != len(self.lengths) or len(self.final_obs) != len(self.lengths):
            raise ValueError("Batch per-trajectory arrays disagree in length")

    @property
    def num_steps(self) -> int:
        """Total pairs N."""
        return int(self.lengths.sum())

    @property
    def starts(self) -> np.ndarray:
        """(K,) index of each trajectory's first pair."""
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @property
    def returns(self) -> np.ndarray:
        """(K,) undiscounted true return of each trajectory."""
        return np.add.reduceat(self.rewards, self.starts) if len(self.lengths) else np.zeros(0)


class SamplerProtocol(Protocol):
    """What the TRPO loop and the evaluations need from a sampler (Gymnasium's or EnvPool's)."""

    task: Task

    def sample(self, actor: Actor, seed: int | tuple[int, ...], min_steps: int | None = None,
               episodes: int | None = None, length_hint: float | None = None) -> Batch:  # fmt: skip
        """Complete trajectories: until at least ``min_steps`` pairs, or exactly ``episodes``."""
        ...

    def random_actor(self) -> Actor:
        """Uniform random actions."""
        ...


class Sampler:
    """``num_envs`` unwrapped envs of one task, stepped in lockstep; the cap is enforced here."""

    def __init__(self, task: Task, num_envs: int = 16, fast: bool | str = True):
        """Build the envs (checked against the registry's spaces).

        ``fast``: step the MuJoCo envs all at once with ``batch_step``, or one by one with
        ``fast_step``, where they exist (the same numbers, byte for byte, in less time);
        ``"single"``: ``fast_step`` only; False: ``env.step`` always (the benchmark's rows).
        """
        self.task = task
        self.envs = [make_raw_env(task) for _ in range(num_envs)]
        self.bounds = action_bounds(self.envs[0])
        self.fast_steps = [fast_step(env) if fast else None for env in self.envs]
        self.batch_step = batch_step(self.envs) if fast is True else None

    def random_actor(self) -> Actor:
        """Uniform random actions, the paper's random policy (``print_env_randreturn.py``)."""
        n, bounds = self.task.act_dim, self.bounds

        def act(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            if bounds is None:
                return rng.integers(0, n, size=len(obs))
            return rng.uniform(bounds[0], bounds[1], size=(len(obs), len(bounds[0])))

        return act

    def sample(
        self,
        actor: Actor,
        seed: int | tuple[int, ...],
        min_steps: int | None = None,
        episodes: int | None = None,
        length_hint: float | None = None,
    ) -> Batch:
        """Complete trajectories: until at least ``min_steps`` pairs, or exactly ``episodes``.

        New episodes start only while the quota is unmet, and every started episode is
        finished (as Ho's sampler finishes pending rollouts), so short episodes are not
        over-represented.  ``seed`` fixes env resets and action noise.  ``length_hint`` (the
        expected episode length) only sizes EnvPool's pool (``EnvPoolSampler``, which shares
        this method and replaces ``_collect``).
        """
        if (min_steps is None) == (episodes is None):
            raise ValueError("give exactly one of min_steps and episodes")

        def seq() -> np.random.SeedSequence:  # a fresh one each time: spawning changes it
            return np.random.SeedSequence(list(np.atleast_1d(seed)))

        step = getattr(self, "batch_step", None)  # EnvPool's sampler has none
        if step is not None and type(self)._collect is Sampler._collect:
            parts = collect(step, self.envs, self.task, actor, seq(), min_steps, episodes)
            if parts is not None:  # None: the actor's actions are not float64 rows
                return _assemble(*parts)
        return self._collect(actor, seq(), min_steps, episodes, length_hint)

    def _collect(self, actor: Actor, seq: np.random.SeedSequence, min_steps: int | None,
                 episodes: int | None, length_hint: float | None) -> Batch:  # fmt: skip
        """``sample`` on Gymnasium's envs (``length_hint`` unused)."""
        task, envs, fast = self.task, self.envs, self.fast_steps
        discrete = task.discrete
        n_envs, horizon, obs_dim = len(envs), task.horizon, task.obs_dim
        rng = np.random.default_rng(seq)
        env_seeds = seq.spawn(1)[0].generate_state(n_envs)
        act_shape = () if task.discrete else (task.act_dim,)
        act_dtype = np.int64 if task.discrete else np.float64
        obs_buf = np.zeros((n_envs, horizon, obs_dim), np.float32)
        act_buf = np.zeros((n_envs, horizon, *act_shape), act_dtype)
        rew_buf = np.zeros((n_envs, horizon), np.float64)
        cur = np.zeros((n_envs, obs_dim), np.float32)
        # per-env row views and Python-int step counters: the hot loop below indexes them
        # with Python ints, a third of the time of indexing the arrays with numpy's
        obs_rows, act_rows, rew_rows, cur_rows = (list(b) for b in (obs_buf, act_buf, rew_buf, cur))
        t = [0] * n_envs
        active = np.zeros(n_envs, bool)
        out: list[tuple[int, int, bool, np.ndarray]] = []  # (env, length, terminated, final)
        pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        started = steps = 0

        done_len = [0, 0]  # sum and count of finished lengths

        def want_more() -> bool:
            if min_steps is None:
                return started < episodes
            # Project what the running episodes will still add (at the mean finished length),
            # so the batch overshoots ``min_steps`` by about one episode, not one per env.
            return (
                steps + pending_steps(done_len, np.array(t, np.int64)[active], horizon) < min_steps
            )

        def start(i: int, first: bool) -> None:
            nonlocal started
            obs, _ = envs[i].reset(seed=int(env_seeds[i]) if first else None)
            cur[i] = obs
            t[i] = 0
            active[i] = True
            started += 1

        for i in range(n_envs):
            if want_more():
                start(i, first=True)
        while active.any():
            idx = np.flatnonzero(active)
            acts = actor(cur[idx], rng)
            for a, i in zip(acts, idx.tolist(), strict=True):
                ti = t[i]
                obs_rows[i][ti] = cur_rows[i]
                act_rows[i][ti] = a
                if (step := fast[i]) is not None:
                    o, r, term = step(a) if not discrete else step(int(a))
                else:
                    o, r, term, _, _ = envs[i].step(a if not task.discrete else int(a))
                rew_rows[i][ti] = r
                cur_rows[i][:] = o
                t[i] = n = ti + 1
                steps += 1
                if term or n >= horizon:
                    pieces.append(
                        (obs_buf[i, :n].copy(), act_buf[i, :n].copy(), rew_buf[i, :n].copy())
                    )
                    out.append((i, n, bool(term), cur[i].copy()))
                    active[i] = False
                    done_len[0] += n
                    done_len[1] += 1
                    if want_more():
                        start(i, first=False)
        return _assemble(pieces, out)


def _assemble(pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
              out: list[tuple[int, int, bool, np.ndarray]]) -> Batch:  # fmt: skip
    """One batch of the finished trajectories, in the order they finished.

    ``pieces``: each one's (obs, acts, rewards); ``out``: (env, length, terminated, final obs).
    """
    lengths = np.array([o[1] for o in out], np.int64)
    return Batch(
        obs=np.concatenate([p[0] for p in pieces]),
        acts=np.concatenate([p[1] for p in pieces]),
        rewards=np.concatenate([p[2] for p in pieces]),
        time=np.concatenate([np.arange(n) for n in lengths]).astype(np.int64),
        lengths=lengths,
        terminated=np.array([o[2] for o in out], bool),
        final_obs=np.stack([o[3] for o in out]).astype(np.float32),
    )


ORDERS = ("finish", "start")
"""How ``sample_as_pool`` orders (and chooses) the stored trajectories."""


def sample_as_pool(
    task: Task, actor: Actor, seed: int | tuple[int, ...], n: int, workers: int,
    order: str = "finish", make_env: Callable[[Task], Any] = make_raw_env,
) -> Batch:  # fmt: skip
    """Expert trajectories the way the paper's phase 0 sampled them (protocol §1.2).

    Ho's ``sim_mp`` (``policyopt/__init__.py``) keeps ``workers`` rollouts going at once; a new
    one starts whenever one finishes until ``n`` have finished, then the pending ones finish
    too, and each is appended when it finishes: ``n + workers - 1`` trajectories.  Here the W
    envs step in lockstep, so "when" is the env step at which an episode ended (ties broken by
    start order).  ``order="start"`` is the unbiased variant: exactly ``n`` episodes are
    started (membership is decided at the start) and trajectory i is the i-th one started.
    """
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r}; choose one of: {', '.join(ORDERS)}")
    if n <= 0 or workers <= 0:
        raise ValueError("n and workers must be positive")
    horizon, obs_dim = task.horizon, task.obs_dim
    envs = [make_env(task) for _ in range(workers)]
    seq = np.random.SeedSequence(list(np.atleast_1d(seed)))
    rng = np.random.default_rng(seq)
    env_seeds = seq.spawn(1)[0].generate_state(workers)
    episode = np.full(workers, -1, np.int64)  # start index of each env's running episode
    cur = np.zeros((workers, obs_dim), np.float32)
    bufs: list[tuple[list, list, list]] = [([], [], []) for _ in range(workers)]
    done: list[tuple[int, int, Batch]] = []  # (finish step, start index, trajectory)
    started = finished = 0

    def start(i: int) -> None:
        nonlocal started
        obs, _ = envs[i].reset(seed=int(env_seeds[i]) if started < workers else None)
        cur[i], episode[i] = obs, started
        bufs[i] = ([], [], [])
        started += 1

    for i in range(min(workers, n) if order == "start" else workers):
        start(i)
    step = 0
    while (episode >= 0).any():
        idx = np.flatnonzero(episode >= 0)
        acts = actor(cur[idx], rng)
        ended = []
        for j, i in enumerate(idx):
            a = acts[j]
            o_buf, a_buf, r_buf = bufs[i]
            o_buf.append(cur[i].copy())
            a_buf.append(a)
            o, r, term, _, _ = envs[i].step(a if not task.discrete else int(a))
            r_buf.append(r)
            cur[i] = o
            if term or len(r_buf) >= horizon:
                ended.append((int(episode[i]), i, bool(term)))
        step += 1
        for first, i, term in sorted(ended):  # in start order, as the ties are broken
            o_buf, a_buf, r_buf = bufs[i]
            m = len(r_buf)
            traj = Batch(
                obs=np.asarray(o_buf, np.float32),
                acts=np.asarray(a_buf, np.int64 if task.discrete else np.float64),
                rewards=np.asarray(r_buf, np.float64),
                time=np.arange(m, dtype=np.int64),
                lengths=np.array([m], np.int64),
                terminated=np.array([term]),
                final_obs=cur[i][None].copy(),
            )
            done.append((step, first, traj))
            finished += 1
            episode[i] = -1
            more = finished < n if order == "finish" else started < n
            if more:
                start(i)
    key = (lambda d: (d[0], d[1])) if order == "finish" else (lambda d: d[1])
    return concat_batches([d[2] for d in sorted(done, key=key)])


def concat_batches(batches: list[Batch]) -> Batch:
    """The trajectories of ``batches``, in order, as one batch."""
    return Batch(**{f: np.concatenate([getattr(b, f) for b in batches])
                    for f in ("obs", "acts", "rewards", "time", "lengths", "terminated",
                              "final_obs")})  # fmt: skip


def evaluate(sampler: SamplerProtocol, actor: Actor, episodes: int, seed: int) -> Batch:
    """Exactly ``episodes`` complete rollouts of ``actor`` (deterministic or not: the caller's)."""
    return sampler.sample(actor, seed=(seed, 0xE7A1), episodes=episodes)
