"""The jobs of ``run-all``: one expert or one imitation run, and the grid of a preset."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from imitate.registry.algorithms import UnknownAlgorithm, resolve
from imitate.registry.config import BACKENDS
from imitate.registry.tasks import (
    TASK_GROUPS,
    TASKS,
    Task,
    get_task,
    lookup,
    table3_variants,
)
from imitate.store.runs import (
    ImitateError,
)


@dataclass(frozen=True, slots=True)
class Preset:
    """A sweep's protocol, resolved once: where its runs live, how many, at which budget."""

    name: str
    seeds: int | None
    """Runs per cell; None: the paper's (7 / 5 / 1, the task's ``seeds``)."""
    all_sizes: bool
    """Every dataset size of the task, or only the smallest and largest."""
    iterations: int | None = None
    """TRPO iterations; None: Table 2's."""
    batch_size: int | None = None
    """Pairs per TRPO iteration; None: Table 2's."""
    bc_steps: int | None = None
    """BC minibatch steps; None: the paper's."""
    expert: tuple[int, int] | None = None
    """(iterations, batch) of the expert it needs; None: the registry's."""

    @property
    def root(self) -> str:
        """The directory under ``results`` that holds its runs (``runs``, ``runs-quick``, ...)."""
        return "runs" if self.name == "paper" else f"runs-{self.name}"

    def n_seeds(self, t: Task) -> int:
        """Runs per cell of task ``t``."""
        return t.seeds if self.seeds is None else min(self.seeds, t.seeds)

    def sizes(self, t: Task) -> tuple[int, ...]:
        """The dataset sizes of task ``t``."""
        return t.dataset_sizes if self.all_sizes else (t.dataset_sizes[0], t.dataset_sizes[-1])

    def budget(self, algo: str) -> tuple[int | None, int | None]:
        """(iterations, batch) of a run of ``algo`` (BC: (steps, None))."""
        return (self.bc_steps, None) if algo == "bc" else (self.iterations, self.batch_size)


QUICK_SEEDS = 1
"""quick: one run of the smallest and largest dataset sizes at the paper's whole budget.

at 1/5 of Table 2's iterations GAIL on CartPole has not settled (its committed paper
runs sit between 50 and 160 at iteration 50 and reach 200 from about iteration 200), so a
first run at that budget contradicted the paper; sizes and seeds are cut instead."""
PRESET_TABLE = {p.name: p for p in (
    Preset("paper", None, True),
    Preset("quick", QUICK_SEEDS, False),
    Preset("smoke", 1, False, iterations=2, batch_size=500, bc_steps=50, expert=(3, 500)),
)}  # fmt: skip
PRESETS = tuple(PRESET_TABLE)


def get_preset(name: str) -> Preset:
    """The preset called ``name``, or an ``ImitateError`` naming the choices."""
    return lookup(PRESET_TABLE, name, "preset", ImitateError)


@dataclass(frozen=True, slots=True)
class Job:
    """One unit of work: an expert, or one imitation run."""

    kind: str
    """``expert`` or ``run``."""
    task: str
    algo: str = "expert"
    trajectories: int = 0
    seed: int = 0
    causal_entropy: float = 0.0
    iterations: int | None = None
    """TRPO iterations (BC: minibatch steps); None: the task's default."""
    batch_size: int | None = None
    root: str = "runs"
    backend: str = "gymnasium"
    tensorboard: str | None = None
    """``--tensorboard`` root: the job's scalars go under it, at its results path."""
    algo_ref: str = ""
    """A plug-in's ``MODULE:CLASS`` (or entry-point name); ``algo`` is then its ``name``."""
    recipe: str = ""
    """An expert's ``expert_config`` recipe: ``paper`` (``--experts paper-recipe``), or none."""

    @property
    def label(self) -> str:
        """Short human name."""
        if self.kind == "expert":
            return f"expert {self.task}"
        ent = f" lambda={self.causal_entropy:g}" if self.causal_entropy else ""
        return f"{self.algo} {self.task} k={self.trajectories}{ent} seed={self.seed}"

    def out_dir(self, results: Path) -> Path:
        """Where the job writes."""
        if self.kind == "expert":
            return results / "experts" / self.task
        from imitate.stages.imitation import run_dir

        return run_dir(results, self.task, self.algo, self.trajectories, self.seed,
                       self.causal_entropy, self.root)  # fmt: skip

    def budget(self) -> tuple[int, int]:
        """(iterations, pairs per iteration) actually used; BC: (steps, 0)."""
        t = TASKS[self.task]
        if self.kind == "expert":
            return self.iterations or t.expert_iters, self.batch_size or t.expert_batch
        if self.algo == "bc":
            return self.iterations or t.bc_steps, 0
        return self.iterations or t.imitation_iters, self.batch_size or t.steps_per_iter

    @property
    def env_steps(self) -> int:
        """Nominal env steps the job costs (training only)."""
        iters, batch = self.budget()
        return iters * batch


def resolve_tasks(spec: str) -> list[str]:
    """``cartpole,hopper`` or group names (classic, mujoco, reacher, all) -> task names."""
    names: list[str] = []
    for part in (p.strip() for p in spec.split(",") if p.strip()):
        for given in TASK_GROUPS.get(part.lower(), (part,)):
            name = get_task(given).name
            if name not in names:
                names.append(name)
    if not names:
        raise ImitateError("no tasks given")
    return names


def grid(
    tasks: list[str],
    algos: list[str],
    preset: str,
    seeds: int | None = None,
    backend: str = "gymnasium",
    sizes: list[int] | None = None,
) -> list[Job]:
    """The runs of ``preset`` for ``tasks`` and ``algos`` (experts not included).

    ``paper``: Table 2 budgets, the appendix's dataset sizes and runs per configuration
    (7 / 5 / 1), and for Reacher BC plus GAIL at lambda 0, 1e-3, 1e-2.  ``quick``: the paper's
    budget, one run of the smallest and largest dataset sizes.  ``smoke``: 2 iterations of 500
    pairs, 1 seed, the smallest and largest dataset sizes, for tests.  ``sizes`` keeps only those
    dataset sizes (``run-all --sizes``, e.g. k=4 and 25 only); each must be
    one of the preset's sizes for at least one of ``tasks``.
    """
    p = get_preset(preset)
    if sizes is not None:
        known = {k for name in tasks for k in p.sizes(TASKS[name])}
        for k in sizes:
            if k not in known:
                per_task = "; ".join(
                    f"{n}: {', '.join(map(str, p.sizes(TASKS[n])))}" for n in tasks
                )
                raise ImitateError(f"--sizes {k}: no selected task has that dataset size in "
                                   f"preset {preset} ({per_task})")  # fmt: skip
    specs = {}
    for a in algos:
        try:
            spec = resolve(a)
        except UnknownAlgorithm as e:
            raise ImitateError(str(e)) from None
        other = specs.get(spec.name)
        if other is not None and other.factory != spec.factory:  # their runs would share a folder
            raise ImitateError(f"{other.ref or other.name} and {a} are both named "
                               f"{spec.name!r}; give one of them another `name`")  # fmt: skip
        specs[spec.name] = spec
    if seeds is not None and seeds <= 0:
        raise ImitateError(f"--seeds must be positive, got {seeds}")
    if backend not in BACKENDS:  # here, not when every job of the sweep fails on it
        raise ImitateError(f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    jobs = []
    for name in tasks:
        t = TASKS[name]
        for algo, lam in table3_variants(name, list(specs)):
            ref = specs[algo].ref if not specs[algo].in_paper else ""
            iters, batch = p.budget(algo)
            for k in p.sizes(t):
                if sizes is not None and k not in sizes:
                    continue
                for s in range(seeds or p.n_seeds(t)):
                    jobs.append(Job("run", name, algo, k, s, lam, iters, batch, p.root, backend,
                                    algo_ref=ref))  # fmt: skip
    return jobs


def interleave(jobs: list[Job]) -> list[Job]:
    """The same jobs, ordered so that every task has its smallest and largest cells early.

    By seed, then dataset size (smallest, largest, then the rest ascending), then task and
    algorithm in grid order: HalfCheetah k=4, Hopper k=4, ..., then every task's k=25, ... (the
    order of the MuJoCo program: both ends of the grid first).
    """
    tasks = list(dict.fromkeys(j.task for j in jobs))
    algos = list(dict.fromkeys(j.algo for j in jobs))

    def rank(j: Job) -> tuple[int, int, int, int, int, float]:
        sizes = TASKS[j.task].dataset_sizes
        order = [sizes[0], sizes[-1], *sizes[1:-1]]
        return (
            j.seed,
            order.index(j.trajectories) if j.trajectories in order else len(order),
            tasks.index(j.task),
            algos.index(j.algo),
            j.trajectories,
            j.causal_entropy,
        )

    return sorted(jobs, key=rank)


def expert_job(task: str, preset: str, backend: str = "gymnasium", recipe: str = "") -> Job:
    """The expert a task needs (paper budget, except ``smoke``: 3 iterations of 500 pairs).

    ``recipe="paper"``: the authors' expert settings (``PAPER_RECIPES``), their iterations
    included.
    """
    budget = get_preset(preset).expert
    if budget is not None:
        return Job("expert", task, iterations=budget[0], batch_size=budget[1], backend=backend,
                   recipe=recipe)  # fmt: skip
    if recipe == "paper":
        from imitate.registry.authors import paper_recipe

        return Job("expert", task, iterations=paper_recipe(task)["iterations"], backend=backend,
                   recipe=recipe)  # fmt: skip
    return Job("expert", task, backend=backend, recipe=recipe)
