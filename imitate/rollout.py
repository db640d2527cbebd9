"""Sampling complete trajectories from many environments stepped together (SPEC.md section 3).

One numpy policy forward serves every env at each step; per-env buffers are preallocated to the
episode cap, so the hot loop makes no per-step Python objects beyond what ``env.step`` returns.
``terminated`` (the env said done) and ``truncated`` (the task's cap) are recorded separately;
what to do with truncation is the learner's decision (the paper: cap = terminal).

Randomness is reseeded from ``(seed, call index)`` at every call, so a batch is a function of the
policy's weights and that pair alone.  That is what makes interrupted runs resume bit-identically.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from imitate.envs import action_bounds, make_raw_env
from imitate.nets import Actor
from imitate.tasks import Task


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


class Sampler:
    """``num_envs`` unwrapped envs of one task, stepped in lockstep; the cap is enforced here."""

    def __init__(self, task: Task, num_envs: int = 16):
        """Build the envs (checked against the registry's spaces)."""
        self.task = task
        self.envs = [make_raw_env(task) for _ in range(num_envs)]
        self.bounds = action_bounds(self.envs[0])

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
        expected episode length) only sizes EnvPool's pool; this sampler ignores it.
        """
        if (min_steps is None) == (episodes is None):
            raise ValueError("give exactly one of min_steps and episodes")
        task, envs = self.task, self.envs
        n_envs, horizon, obs_dim = len(envs), task.horizon, task.obs_dim
        seq = np.random.SeedSequence(list(np.atleast_1d(seed)))
        rng = np.random.default_rng(seq)
        env_seeds = seq.spawn(1)[0].generate_state(n_envs)
        act_shape = () if task.discrete else (task.act_dim,)
        act_dtype = np.int64 if task.discrete else np.float64
        obs_buf = np.zeros((n_envs, horizon, obs_dim), np.float32)
        act_buf = np.zeros((n_envs, horizon, *act_shape), act_dtype)
        rew_buf = np.zeros((n_envs, horizon), np.float64)
        cur = np.zeros((n_envs, obs_dim), np.float32)
        t = np.zeros(n_envs, np.int64)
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
            mean_len = done_len[0] / done_len[1] if done_len[1] else horizon
            pending = np.maximum(mean_len - t[active], 1.0).sum()
            return steps + pending < min_steps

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
            for j, i in enumerate(idx):
                a = acts[j]
                ti = t[i]
                obs_buf[i, ti] = cur[i]
                act_buf[i, ti] = a
                o, r, term, _, _ = envs[i].step(a if not task.discrete else int(a))
                rew_buf[i, ti] = r
                cur[i] = o
                t[i] = ti + 1
                steps += 1
                if term or ti + 1 >= horizon:
                    n = ti + 1
                    pieces.append(
                        (obs_buf[i, :n].copy(), act_buf[i, :n].copy(), rew_buf[i, :n].copy())
                    )
                    out.append((i, n, bool(term), cur[i].copy()))
                    active[i] = False
                    done_len[0] += n
                    done_len[1] += 1
                    if want_more():
                        start(i, first=False)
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
    """Expert trajectories the way the paper's phase 0 sampled them (SPEC.md section 1.2).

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


POOL_RANGE = (16, 64)
"""EnvPool pool sizes that a length hint may choose (``EnvPoolSampler.sample``)."""
HINT_MARGIN = 0.9
"""Running episodes count as this fraction of the hinted length until one ends."""


class EnvPoolSampler(Sampler):
    """The same contract as ``Sampler`` on EnvPool's C++ vectorised envs (optional extra).

    All envs step together in one call.  EnvPool resets a finished env on the step after its
    last one (returning the new episode's first observation, reward 0, the action ignored); that
    step is never recorded, so two episodes are never spliced into one trajectory.  The pool is
    built per call with a seed from ``(seed, call)``, so a batch stays a function of that pair.
    """

    def __init__(self, task: Task, num_envs: int = 16):
        """Check that EnvPool is installed and has the task."""
        try:
            import envpool
        except ImportError:
            raise ValueError("the envpool backend needs `pip install 'imitate[envpool]'`") from None
        if task.env_id not in envpool.list_all_envs():
            raise ValueError(f"EnvPool has no {task.env_id}")
        self.task, self.num_envs = task, num_envs
        self._make = envpool.make_gymnasium
        # EnvPool declares float64 Box bounds that Gymnasium casts to float32 with a warning on
        # every pool; the bounds are exactly representable (+-1, +-0.4), so it says nothing.
        warnings.filterwarnings("ignore", message=".*precision lowered by casting")
        space = self._pool(1, 0).action_space
        self.bounds = None if task.discrete else (space.low.astype(np.float64),
                                                  space.high.astype(np.float64))  # fmt: skip

    def _pool(self, n: int, seed: int):  # noqa: ANN202 - envpool's own type
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return self._make(self.task.env_id, num_envs=n, batch_size=n, num_threads=1, seed=seed,
                              max_episode_steps=self.task.horizon)  # fmt: skip

    def sample(
        self,
        actor: Actor,
        seed: int | tuple[int, ...],
        min_steps: int | None = None,
        episodes: int | None = None,
        length_hint: float | None = None,
    ) -> Batch:
        """Complete trajectories: until at least ``min_steps`` pairs, or exactly ``episodes``.

        Every pool step is written whole into step-major buffers (a few numpy calls per step,
        whatever the number of envs); trajectories are cut out of them afterwards.  With a
        ``length_hint`` (the expected episode length, e.g. the last batch's mean) the pool has
        one env per expected episode, within [16, 64]: a pool step costs about the same for
        every env it holds (its fixed cost is tens of microseconds), and the batch lasts about
        one episode instead of two rounds whose second leaves most envs idle.
        """
        if (min_steps is None) == (episodes is None):
            raise ValueError("give exactly one of min_steps and episodes")
        task, horizon = self.task, self.task.horizon
        seq = np.random.SeedSequence(list(np.atleast_1d(seed)))
        rng = np.random.default_rng(seq)
        # Until an episode ends, running episodes are projected at the hint less 10%, so the
        # pool starts them all at once and a short fall rarely needs a second round.
        expected = horizon if not length_hint else HINT_MARGIN * length_hint
        if episodes is not None:
            n = min(self.num_envs, episodes)
        elif length_hint:
            n = int(np.clip(math.ceil(min_steps / expected), *POOL_RANGE))
        else:
            n = self.num_envs
        pool = self._pool(n, int(seq.spawn(1)[0].generate_state(1)[0] % 2**31))
        obs, _ = pool.reset()
        step_pool = _stepper(pool)
        obs_steps, act_steps, rew_steps = [], [], []
        start = np.zeros(n, np.int64)  # pool step at which each env's current episode began
        active = np.zeros(n, bool)  # recording an episode
        resetting = np.zeros(n, bool)  # the next pool step of this env is EnvPool's reset
        segments: list[tuple[int, int, int, bool, np.ndarray]] = []  # env, first, end, term, final
        started = steps = done_sum = 0

        def want_more(step: int) -> bool:
            if min_steps is None:
                return started < episodes
            mean_len = done_sum / len(segments) if segments else expected
            running = np.maximum(mean_len - (step - start[active]), 1.0).sum()
            return steps + running < min_steps

        for i in range(n):
            if want_more(0):
                active[i], started = True, started + 1
        step = 0
        while active.any():
            acts = actor(obs, rng)  # one forward for all envs; unrecorded ones are ignored
            nxt, rew, term, trunc = step_pool(acts)
            obs_steps.append(obs)
            act_steps.append(acts)
            rew_steps.append(rew)
            start[resetting] = step + 1  # their new episode's first observation is nxt
            recording = active & ~resetting
            steps += int(recording.sum())
            resetting = term | trunc
            for i in np.flatnonzero(resetting & recording):
                segments.append((i, int(start[i]), step + 1, bool(term[i]),
                                 nxt[i].astype(np.float32)))  # fmt: skip
                done_sum += step + 1 - int(start[i])
                active[i] = want_more(step + 1)
                started += int(active[i])
            obs = nxt
            step += 1
        obs_all = np.asarray(obs_steps, np.float32)  # (steps, n, obs_dim)
        act_all = np.asarray(act_steps)
        rew_all = np.asarray(rew_steps, np.float64)
        lengths = np.array([e - b for _, b, e, _, _ in segments], np.int64)
        return Batch(
            obs=np.concatenate([obs_all[b:e, i] for i, b, e, _, _ in segments]),
            acts=np.concatenate([act_all[b:e, i] for i, b, e, _, _ in segments]).astype(
                np.int64 if task.discrete else np.float64
            ),
            rewards=np.concatenate([rew_all[b:e, i] for i, b, e, _, _ in segments]),
            time=np.concatenate([np.arange(k) for k in lengths]).astype(np.int64),
            lengths=lengths,
            terminated=np.array([s[3] for s in segments], bool),
            final_obs=np.stack([s[4] for s in segments]),
        )


def _stepper(pool):  # noqa: ANN001, ANN202 - envpool's own types
    """A function: actions -> (obs, reward, terminated, truncated) of every env, in env order.

    EnvPool's public ``step`` builds Gymnasium's info dict and converts the actions on every
    call; its C++ ``_send``/``_recv`` underneath take and give flat arrays.  Using them directly
    saves a third of a classic-control step (benchmarks/throughput.py); a pool without them
    falls back to ``step``.  The actions' dtype and the env ids are fixed by the pool's spec.
    """
    if not all(hasattr(pool, a) for a in ("_send", "_recv", "_from", "_state_keys")):

        def public(acts: np.ndarray) -> tuple[np.ndarray, ...]:
            nxt, rew, term, trunc, _ = pool.step(acts)
            return nxt, rew, term, trunc

        return public
    keys = list(pool._state_keys)
    i_obs, i_rew, i_done, i_trunc = (keys.index(k) for k in ("obs", "reward", "done", "trunc"))
    send, recv = pool._send, pool._recv
    arrays: list[np.ndarray] = []  # env ids, player ids, actions (``_from``'s order)

    def raw(acts: np.ndarray) -> tuple[np.ndarray, ...]:
        if not arrays:  # the first call converts (and checks) as ``step`` would
            arrays.extend(pool._from(acts))
            pool._check_action(arrays)
        else:  # the action array comes last (``_action_keys``)
            arrays[-1] = np.ascontiguousarray(acts, dtype=arrays[-1].dtype)
        send(arrays)
        out = recv()
        trunc = out[i_trunc]
        return out[i_obs], out[i_rew], out[i_done] & ~trunc, trunc

    return raw


def default_num_envs(task: Task, backend: str) -> int:
    """Envs per sampler: 16, or 32 for EnvPool on classic control.

    An EnvPool step call has a fixed cost of tens of microseconds, many classic-control steps'
    worth, so more envs amortise it; but the pool steps every env, also those whose episode is
    not needed for the batch.  Measured here (5,000-pair batches, one thread): 16 -> 32 -> 64
    envs gave 69k -> 91k -> 73k steps/s on Acrobot and 88k -> 100k -> 58k on MountainCar.
    """
    return 32 if backend == "envpool" and not task.is_mujoco else 16


def make_sampler(task: Task, num_envs: int | None = None, backend: str = "gymnasium") -> Sampler:
    """The sampler of ``backend``: ``gymnasium`` (default) or ``envpool``."""
    num_envs = num_envs or default_num_envs(task, backend)
    if backend == "gymnasium":
        return Sampler(task, num_envs)
    if backend == "envpool":
        return EnvPoolSampler(task, num_envs)
    raise ValueError(f"unknown backend {backend!r}; choose gymnasium or envpool")


def evaluate(sampler: Sampler, actor: Actor, episodes: int, seed: int) -> Batch:
    """Exactly ``episodes`` complete rollouts of ``actor`` (deterministic or not: the caller's)."""
    return sampler.sample(actor, seed=(seed, 0xE7A1), episodes=episodes)
