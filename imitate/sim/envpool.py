"""The optional EnvPool backend (``pip install 'imitate[envpool]'``).

The sampler contract of ``rollout.Sampler`` on EnvPool's C++ vectorised envs, stepped through
its raw ``send``/``recv``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from imitate.registry.tasks import Task
from imitate.sim.actor import Actor
from imitate.sim.rollout import Batch, Sampler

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

    def _collect(self, actor: Actor, seq: np.random.SeedSequence, min_steps: int | None,
                 episodes: int | None, length_hint: float | None) -> Batch:  # fmt: skip
        """``sample`` on an EnvPool pool.

        Every pool step is written whole into step-major buffers (a few numpy calls per step,
        whatever the number of envs); trajectories are cut out of them afterwards.  With a
        ``length_hint`` (the expected episode length, e.g. the last batch's mean) the pool has
        one env per expected episode, within [16, 64]: a pool step costs about the same for
        every env it holds (its fixed cost is tens of microseconds), and the batch lasts about
        one episode instead of two rounds whose second leaves most envs idle.
        """
        task, horizon = self.task, self.task.horizon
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
