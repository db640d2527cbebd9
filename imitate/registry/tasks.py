"""The task registry: every per-task setting of the paper's experiments, in one place.

Values come from Ho & Ermon (2016), Appendix B (Tables 1-2), and from the authors' pipeline
YAMLs as ``docs/protocol.md`` gives them (its § cited on each field). Deviations that modern
Gymnasium forces on us are named in each task's ``notes``. This module imports nothing
heavy, so the CLI, the report and the tests can read it instantly.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TypeVar

from imitate.registry.algorithms import BUILTIN

V = TypeVar("V")


class UnknownTaskError(KeyError):
    """A task name that is not in the registry."""


@dataclass(frozen=True, slots=True)
class Task:
    """One of the paper's nine tasks."""

    name: str
    """Short name used on the command line and in result paths (the paper's pipeline name)."""
    env_id: str
    """Gymnasium id we run."""
    paper_env_id: str
    """Gym id the paper ran (Table 1)."""
    horizon: int
    """Episode cap: the paper's ``timestep_limit`` (protocol §1.1)."""
    obs_dim: int
    """Observation dimension of ``env_id``."""
    paper_obs_dim: int
    """Observation dimension in the paper's Table 1."""
    act_dim: int
    """Action dimension (continuous) or number of actions (discrete)."""
    discrete: bool
    """Whether the action space is discrete."""
    subsample_every: int
    """Keep every f-th expert pair (App. B; protocol §1.3)."""
    dataset_sizes: tuple[int, ...]
    """Numbers of expert trajectories in Table 3."""
    full_dataset_trajs: int
    """Trajectories requested when sampling the dataset (protocol §1.2)."""
    steps_per_iter: int
    """State-action pairs per TRPO iteration for FEM, GTAL and GAIL (Table 2)."""
    imitation_iters: int
    """Iterations run: Ho's ``--max_iter`` (the loop runs 0..max_iter-1), one more than Table 2."""
    paper_iters: int
    """Training iterations as printed in Table 2."""
    bc_steps: int
    """Behavioural-cloning minibatch steps (protocol §6)."""
    bc_eval_every: int
    """BC validation and snapshot interval (protocol §6)."""
    seeds: int
    """Runs per Table 3 configuration (camera-ready App. B: 7 / 5 / 1)."""
    cuts_off_on_success: bool
    """Episodes end on success (Ho's ``favor_zero_expert_reward``; protocol §1.1)."""
    expert_iters: int
    """TRPO iterations for the expert (protocol §8)."""
    expert_batch: int
    """State-action pairs per expert TRPO iteration (protocol §8)."""
    expert_hidden: tuple[int, ...]
    """Expert policy and value hidden layers (protocol §8)."""
    expert_lam: float
    """Expert GAE lambda (protocol §8)."""
    expert_cg_damping: float
    """Expert CG damping, policy and value (protocol §8)."""
    paper_pairs: tuple[int, ...] = ()
    """(s, a) pairs each dataset size gave the paper (protocol §1.3), for comparison."""
    eval_trajs: int = 50
    """Deterministic rollouts per evaluation (protocol §7)."""
    sampling_workers: int = 4
    """W, the rollouts the paper's phase 0 ran at once (``sim_mp``: ``cpu_count() // 2``).

    Inferred from the stored counts n + W - 1 of protocol §1.2: 53 for n = 50 (MuJoCo),
    21 for Reacher's 18, 243 for Humanoid's 240 give W = 4; classic control's 16 for 10, W = 7.
    """
    notes: tuple[str, ...] = field(default=())
    """Every deviation from the paper's setting."""

    @property
    def expert_env_steps(self) -> int:
        """Env steps of the expert's training budget."""
        return self.expert_iters * self.expert_batch

    @property
    def is_mujoco(self) -> bool:
        """Whether the task needs MuJoCo."""
        return self.env_id.split("-")[0] in _MUJOCO


_MUJOCO = {"Reacher", "HalfCheetah", "Hopper", "Walker2d", "Ant", "Humanoid"}

# Shared blocks, so each number is written once.  Classic control: im_classic_pipeline.yaml;
# classic experts: expert_policies/classic (protocol §8: 64-64 tanh, lambda .98,
# damping .01, 101 iterations of 5000 pairs).
_CLASSIC = dict(
    dataset_sizes=(1, 4, 7, 10),
    full_dataset_trajs=10,
    steps_per_iter=5000,
    imitation_iters=301,
    paper_iters=300,
    bc_steps=1001,
    bc_eval_every=100,
    seeds=7,
    expert_iters=101,
    expert_batch=5000,
    expert_hidden=(64, 64),
    expert_lam=0.98,
    expert_cg_damping=0.01,
    sampling_workers=7,  # 16 stored for n = 10 (protocol §1.2)
)
_V5 = "Gymnasium v5 MuJoCo env instead of Gym v1 (mujoco-py is unavailable)"
_LOCO_EXPERT = (
    "expert: 64-64 tanh, lambda .97, damping .1 (the paper's Ant/Reacher expert recipe) "
    "trained on the 1000-step task; the paper's Hopper/Walker/HalfCheetah experts were 1x50 "
    "leaky-ReLU nets trained on v0-style 2000-step episodes (protocol §8)"
)
# Locomotion: im_pipeline.yaml; Ant expert settings (log_Ant-v1_0.h5, protocol §8).
_LOCO = dict(
    horizon=1000,
    discrete=False,
    subsample_every=20,
    dataset_sizes=(4, 11, 18, 25),
    full_dataset_trajs=50,
    steps_per_iter=50000,
    imitation_iters=501,
    paper_iters=500,
    bc_steps=20001,
    bc_eval_every=1000,
    seeds=5,
    cuts_off_on_success=False,
    expert_iters=501,
    expert_batch=50000,
    expert_hidden=(64, 64),
    expert_lam=0.97,
    expert_cg_damping=0.1,
)

TASKS: dict[str, Task] = {
    t.name: t
    for t in [
        Task(
            name="cartpole",
            paper_pairs=(20, 80, 140, 200),
            env_id="CartPole-v0",
            paper_env_id="CartPole-v0",
            horizon=200,
            obs_dim=4,
            paper_obs_dim=4,
            act_dim=2,
            discrete=True,
            subsample_every=10,
            cuts_off_on_success=False,
            **_CLASSIC,
        ),
        Task(
            name="acrobot",
            paper_pairs=(14, 62, 106, 147),
            env_id="Acrobot-v1",
            paper_env_id="Acrobot-v0",
            horizon=200,
            obs_dim=6,
            paper_obs_dim=4,
            act_dim=3,
            discrete=True,
            subsample_every=5,
            cuts_off_on_success=True,
            notes=(
                "Acrobot-v1 (Acrobot-v0 is gone): observation is 6-d (cos/sin of both angles "
                "and two velocities) instead of the paper's 4-d; capped at 200 steps as v0 "
                "was (v1's own cap is 500)",
            ),
            **_CLASSIC,
        ),
        Task(
            name="mountaincar",
            paper_pairs=(17, 77, 136, 195),
            env_id="MountainCar-v0",
            paper_env_id="MountainCar-v0",
            horizon=200,
            obs_dim=2,
            paper_obs_dim=2,
            act_dim=3,
            discrete=True,
            subsample_every=5,
            cuts_off_on_success=True,
            **_CLASSIC,
        ),
        Task(
            name="reacher",
            paper_pairs=(200, 550, 900),
            env_id="Reacher-v5",
            paper_env_id="Reacher-v1",
            horizon=50,
            obs_dim=10,
            paper_obs_dim=11,
            act_dim=2,
            discrete=False,
            subsample_every=1,
            dataset_sizes=(4, 11, 18),
            full_dataset_trajs=18,
            steps_per_iter=50000,
            imitation_iters=201,
            paper_iters=200,
            bc_steps=10001,
            bc_eval_every=500,
            seeds=7,
            cuts_off_on_success=False,
            expert_iters=501,
            expert_batch=50000,
            expert_hidden=(64, 64),
            expert_lam=0.97,
            expert_cg_damping=0.1,
            notes=(_V5, "Reacher-v5 observation is 10-d (v1: 11-d, it included a constant)"),
        ),
        Task(
            name="halfcheetah",
            paper_pairs=(200, 550, 900, 1250),
            env_id="HalfCheetah-v5",
            paper_env_id="HalfCheetah-v1",
            obs_dim=17,
            paper_obs_dim=17,
            act_dim=6,
            notes=(_V5, _LOCO_EXPERT),
            **_LOCO,
        ),
        Task(
            name="hopper",
            paper_pairs=(200, 550, 900, 1231),
            env_id="Hopper-v5",
            paper_env_id="Hopper-v1",
            obs_dim=11,
            paper_obs_dim=11,
            act_dim=3,
            notes=(_V5, _LOCO_EXPERT),
            **_LOCO,
        ),
        Task(
            name="walker",
            paper_pairs=(200, 546, 896, 1246),
            env_id="Walker2d-v5",
            paper_env_id="Walker-v1",
            obs_dim=17,
            paper_obs_dim=17,
            act_dim=6,
            notes=(
                _V5,
                _LOCO_EXPERT,
                "expert trained 1001 iterations: at 501 its curve was still climbing and its "
                "dataset scored 0.824 of the paper's expert",
            ),
            # Raised from 501 because the learning curve was still climbing.
            **{**_LOCO, "expert_iters": 1001},
        ),
        Task(
            name="ant",
            paper_pairs=(200, 550, 900, 1250),
            env_id="Ant-v5",
            paper_env_id="Ant-v1",
            obs_dim=105,
            paper_obs_dim=111,
            act_dim=8,
            notes=(_V5, "Ant-v5 observation is 105-d (v1: 111-d)"),
            **_LOCO,
        ),
        Task(
            name="humanoid",
            paper_pairs=(3838, 7612, 11448),
            env_id="Humanoid-v5",
            paper_env_id="Humanoid-v1",
            obs_dim=348,
            paper_obs_dim=376,
            act_dim=17,
            **{
                **_LOCO,
                "dataset_sizes": (80, 160, 240),
                "full_dataset_trajs": 240,
                "imitation_iters": 1501,
                "paper_iters": 1500,
                "seeds": 1,
                # The paper's snapshot is iter 1940 (its training args are UNCONFIRMED); 1941
                # iterations would take about 14.5 core-hours here. 401 (20M steps)
                # left the curve climbing (5,085 at iteration 320, 5,433 at 380), so the registry
                # raised it to 801 (40M), and to 1201 if it still gained 3% per 100 iterations:
                # at 801 it gained 5.0% (batch return 6,634 -> 6,965, tables.expert_gain).
                "expert_iters": 1201,
            },
            notes=(
                _V5,
                "Humanoid-v5 observation is 348-d (v1: 376-d)",
                "expert settings UNCONFIRMED in the paper's code (blob missing); we use the "
                "Ant recipe with 1201 iterations (60M steps; raised from 401, then from 801, "
                "whose curves were still climbing; the paper's snapshot is iteration 1940, about "
                "14.5 core-hours on our 2-core machine)",
            ),
        ),
    ]
}

ALGOS = tuple(n for n, spec in BUILTIN.items() if spec.in_paper)  # Ho's bclone, fem, simplex, ga
ALGO_VERSIONS = {n: spec.version for n, spec in BUILTIN.items()}
"""The version of the code that shapes each algorithm's numbers (``algorithms.BUILTIN``)."""
REACHER_LAMBDAS = (0.0, 1e-3, 1e-2)  # Table 3's Reacher block (protocol §4)


def table3_variants(task: str, algos: list[str] | tuple[str, ...]) -> list[tuple[str, float]]:
    """The (algorithm, causal-entropy weight) pairs of Table 3 for ``task`` among ``algos``.

    Every algorithm at weight 0, except Reacher's block: BC, and GAIL at lambda 0, 1e-3, 1e-2.
    """
    if task != "reacher":
        return [(a, 0.0) for a in algos]
    # Reacher's paper block is BC and GAIL at three weights; a plug-in runs at weight 0
    return [(a, lam) for a in algos if a in ("bc", "gail") or a not in BUILTIN
            for lam in (REACHER_LAMBDAS if a == "gail" else (0.0,))]  # fmt: skip


TASK_GROUPS: dict[str, tuple[str, ...]] = {
    "classic": ("cartpole", "acrobot", "mountaincar"),
    "reacher": ("reacher",),
    "mujoco": ("halfcheetah", "hopper", "walker", "ant", "humanoid"),
    "all": tuple(TASKS),
}


def lookup(table: Mapping[str, V], name: str, what: str, error: type[Exception] = KeyError) -> V:
    """``table[name]``, or ``error`` saying ``unknown WHAT 'NAME'; choose one of: ...``."""
    if name in table:
        return table[name]
    folded = {key.lower(): key for key in table}
    if name.lower() in folded:  # HalfCheetah, as the report prints it
        return table[folded[name.lower()]]
    close = difflib.get_close_matches(name.lower(), list(folded), n=1)
    hint = f"did you mean {folded[close[0]]!r}? " if close else ""
    raise error(f"unknown {what} {name!r}; {hint}choose one of: {', '.join(table)}")


def get_task(name: str) -> Task:
    """Return the registry entry for ``name``, or raise ``UnknownTaskError`` naming the choices."""
    return lookup(TASKS, name, "task", UnknownTaskError)
