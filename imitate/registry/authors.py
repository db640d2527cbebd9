"""The authors' published experts (openai/imitation, MIT): the snapshot behind each dataset.

The files lie in ``imitate/registry/ho2016/`` unchanged, with the authors' licence; its
``README.md`` says where they came from.  ``import-expert`` rebuilds each snapshot as one of
our policies (``imitate.stages.authors``).  A second expert source keeps its experts,
datasets and runs in a results tree of its own, ``results/authors/``, so that nothing of ours
is touched; a third, ``results/paper-recipe/``, holds our experts trained at the authors'
recipe (``PAPER_RECIPES``), to tell whether our own stage 1 run their way gives their data.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

EXPERT_SOURCES = ("ours", "authors", "paper-recipe")
"""``--experts``: our TRPO experts (``results/``), the authors' (``results/authors/``), or
ours trained at the authors' recipe where it differs from the registry's
(``results/paper-recipe/``; ``PAPER_RECIPES``)."""

# The authors' HalfCheetah, Hopper and Walker experts (protocol §8, from the args stored in
# each snapshot): 1x50 leaky-ReLU policy and value nets, GAE lambda .98, trained on 2000-step
# episodes (``run_rl_mj.py --max_traj_len 2000``); gamma .995, max KL .01 and the 50,000-pair
# batch as the registry's.  The snapshots do not store the CG damping (older code): 0.1, the
# default of ``run_rl_mj.py``.  Iterations: the pipeline's snapshot + 1 (iter500, iter480).
_RECIPE = {"hidden": (50,), "nonlin": "lrelu", "lam": 0.98, "max_traj_len": 2000,
           "cg_damping": 0.1, "vf_cg_damping": 0.1}  # fmt: skip
PAPER_RECIPES: dict[str, dict[str, Any]] = {
    "halfcheetah": {**_RECIPE, "iterations": 501},
    "hopper": {**_RECIPE, "iterations": 501},
    "walker": {**_RECIPE, "iterations": 481},
}
"""Task -> the TRPO settings of the authors' expert, where they differ from the registry's."""


def paper_recipe(task: str) -> dict[str, Any]:
    """The authors' expert settings for ``task`` (``PAPER_RECIPES``), or a ValueError."""
    if task not in PAPER_RECIPES:
        raise ValueError(
            f"{task} has no paper recipe: its authors' expert was trained at the registry's "
            f"settings (recipes for {', '.join(PAPER_RECIPES)})"
        )
    return dict(PAPER_RECIPES[task])


@dataclass(frozen=True)
class AuthorsExpert:
    """One task's snapshot, and how today's observation reaches the one it was trained on."""

    file: str
    """Under ``ho2016/expert_policies/``."""
    snapshot: str
    """The pipeline file's ``iterNNNNNNN`` (``pipelines/*.yaml``)."""
    trained_on: str
    """The Gym environment of 2016 it was trained on."""
    zeros_at: int | None = None
    """Where the old observation had values that are always 0 and today's lacks (Ant-v1's six
    world-body contact forces at 27, Reacher-v1's fingertip-to-target z at 10)."""
    zeros: int = 0
    """How many of them."""
    obs_map: str | None = None
    """A non-linear map from today's observation to the old one (``learn.layers.OBS_MAPS``)."""


# The snapshots named by the authors' pipeline files (im_classic_pipeline.yaml,
# im_pipeline.yaml); Reacher's has no pipeline file, so its last snapshot.
AUTHORS_EXPERTS: dict[str, AuthorsExpert] = {
    "cartpole": AuthorsExpert("classic/CartPole-v0.h5", "iter0000100", "CartPole-v0"),
    "mountaincar": AuthorsExpert("classic/MountainCar-v0.h5", "iter0000100", "MountainCar-v0"),
    "acrobot": AuthorsExpert("classic/Acrobot-v0.h5", "iter0000100", "Acrobot-v0",
                             obs_map="acrobot-v0"),
    "hopper": AuthorsExpert("modern/log_Hopper-v0_3.h5", "iter0000500", "Hopper-v0"),
    "walker": AuthorsExpert("modern/walker_eb5b2e_1.h5", "iter0000480", "Walker2d"),
    "ant": AuthorsExpert("modern/log_Ant-v1_0.h5", "iter0000500", "Ant-v1", zeros_at=27, zeros=6),
    "halfcheetah": AuthorsExpert("modern/log_HalfCheetah-v0_2.h5", "iter0000500",
                                 "HalfCheetah-v0"),
    "reacher": AuthorsExpert("modern/log_Reacher-v1_4.h5", "iter0000500", "Reacher-v1",
                             zeros_at=10, zeros=1),
}  # fmt: skip


def ho2016_file(*parts: str) -> Path:
    """A file of the authors' artefacts shipped with imitate."""
    return Path(str(resources.files("imitate.registry").joinpath("ho2016", *parts)))


def source_results(results: Path, experts: str) -> Path:
    """The results tree of an expert source: ``results`` itself for ours."""
    if experts not in EXPERT_SOURCES:
        raise ValueError(f"unknown expert source {experts!r} (one of {', '.join(EXPERT_SOURCES)})")
    return results if experts == "ours" else results / experts
