"""The flat module paths of earlier releases (``imitate.trpo``, ``imitate.nets`` ...), kept working.

Plug-ins and scripts written against the flat layout import e.g. ``imitate.trpo.CostLearner``
or ``imitate.nets.mlp``; each old name resolves to the very module object of its new home, so
classes, ``isinstance`` checks and monkeypatches see one module, not a copy.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from types import ModuleType

MOVED = {
    "algorithms": "registry.algorithms",
    "tasks": "registry.tasks",
    "config": "registry.config",
    "paper": "registry.paper",
    "runs": "store.runs",
    "lineage": "store.lineage",
    "records": "store.sweeps",
    "timings": "store.timings",
    "envs": "sim.envs",
    "fast_step": "sim.fast_step",
    "rollout": "sim.rollout",
    "samplers": "sim.samplers",
    "envpool_sampler": "sim.envpool",
    "nets": "learn.nets",
    "trpo": "learn.trpo",
    "trpo_math": "learn.trpo_math",
    "costs": "learn.costs",
    "bc": "learn.bc",
    "display": "stages.display",
    "harness": "stages.harness",
    "expert": "stages.expert",
    "demos": "stages.demos",
    "imitation": "stages.imitation",
    "minari_io": "stages.minari_io",
    "jobs": "sweep.jobs",
    "jobstate": "sweep.state",
    "executors": "sweep.executors",
    "tables": "report.tables",
    "figures": "report.figures",
    "curves": "report.curves",
    "aggregate": "report.aggregate",
    "study": "report.study",
    "bands": "report.bands",
    "accounting": "report.accounting",
    "diagnose": "report.diagnose",
}
"""Old module name -> its path under ``imitate`` now (``report``, ``sweep`` and ``cli`` are
packages of their own, so their old modules are ``report.writer``, ``sweep.run_all`` and
``cli.app``)."""


class _OldPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds ``imitate.OLD`` and hands back the module ``imitate.NEW`` itself."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        """A spec for an old name, None for every other module."""
        pkg, _, name = fullname.partition(".")
        if pkg != "imitate" or name not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        """The new module, imported under its own name."""
        module = importlib.import_module(f"imitate.{MOVED[spec.name.split('.', 1)[1]]}")
        self._real_spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run; undo the import system's relabelling of the module's spec."""
        module.__spec__ = self._real_spec


def install() -> None:
    """Put the finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
        sys.meta_path.append(_OldPaths())
