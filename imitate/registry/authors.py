"""The authors' published experts (openai/imitation, MIT): the snapshot behind each dataset.

The files lie in ``imitate/registry/ho2016/`` unchanged, with the authors' licence; its
``README.md`` says where they came from.  ``import-expert`` rebuilds each snapshot as one of
our policies (``imitate.stages.authors``).  A second expert source keeps its experts,
datasets and runs in a results tree of its own, ``results/authors/``, so that nothing of ours
is touched.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

EXPERT_SOURCES = ("ours", "authors")
"""``--experts``: our TRPO experts (``results/``), or the authors' (``results/authors/``)."""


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
    return results if experts == "ours" else results / "authors"
