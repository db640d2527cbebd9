"""The algorithm registry: every method ``imitate`` can run, built in or brought by a user.

An algorithm is a spec: its name (the ``config.json`` "algo" and the results directory), the
name shown in tables and figures, a colour, its trainer (``trpo``: a cost learner inside the
paper's TRPO loop; ``direct``: trained on the expert pairs alone, like BC), a factory named as
``module:attribute`` (resolved only when a run starts, so this module imports nothing heavy),
the version of the code that shapes its numbers, and whether the paper has numbers for it.

Users add a method without editing imitate: ``MODULE:CLASS`` on the command line
(``imitate run MODULE:CLASS TASK``, ``run-all --algos gail,MODULE:CLASS``), or an installed
package's entry point in the group ``imitate.algorithms``.  The class implements the
cost-learner protocol (``imitate.learn.trpo.CostLearner``) and is built as
``CLASS(task, demos, seed)``; optional class attributes ``display``, ``color``, ``version``
and ``needs_log_prob`` fill the spec.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import sys
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class AlgorithmSpec:
    """One algorithm of the registry."""

    name: str
    """``config.json``'s "algo" and the directory ``results/runs/TASK/NAME``."""
    display: str
    """Name in tables and figures."""
    color: str
    """Matplotlib colour of its lines."""
    trainer: str
    """``trpo`` (a cost learner in the TRPO loop) or ``direct`` (BC)."""
    factory: str
    """``module:attribute``: the cost learner's class or factory, ``(task, demos, seed)``."""
    version: int
    """Version of the code that shapes its numbers (``config.json``'s ``algo_version``)."""
    in_paper: bool
    """Whether Table 3 has numbers for it."""
    ref: str = ""
    """What the user wrote to name it (``MODULE:CLASS`` for a plug-in; else the name)."""

    def load(self) -> Any:
        """The factory itself (imports its module)."""
        return _import(self.factory)


# Version 2: BC's split is Ho's floor; FEM/GTAL's bound starts at 0; the TRPO value
# net's obs-norm starts from the expert observations.  Version 1: before (none recorded).
BUILTIN: dict[str, AlgorithmSpec] = {s.name: s for s in (
    AlgorithmSpec("bc", "BC", "tab:blue", "direct", "imitate.learn.bc:train_bc", 2, True),
    AlgorithmSpec("fem", "FEM", "tab:orange", "trpo", "imitate.learn.costs:FEMCost", 2, True),
    AlgorithmSpec("gtal", "GTAL", "tab:green", "trpo", "imitate.learn.costs:GTALCost", 2, True),
    AlgorithmSpec(
        "gail", "GAIL", "tab:red", "trpo", "imitate.learn.costs:GAILCost.for_task", 2, True
    ),
)}  # fmt: skip
ENTRY_POINT_GROUP = "imitate.algorithms"
PROTOCOL = ("reward(batch)", "update(batch, rng)", "state_dict()", "load_state_dict(state)")
"""The methods a plug-in's class must have (``imitate.learn.trpo.CostLearner``)."""
_PLUGIN_COLORS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


class UnknownAlgorithm(ValueError):
    """An algorithm name that is neither built in, an entry point, nor an importable class."""


def _import(ref: str) -> Any:
    module, _, attr = ref.partition(":")
    if os.getcwd() not in sys.path:  # as ``python -m`` would: a plug-in next to the user
        sys.path.append(os.getcwd())
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as e:
        raise UnknownAlgorithm(f"cannot import {module!r} for algorithm {ref!r}: {e}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise UnknownAlgorithm(f"{module!r} has no {attr!r} (algorithm {ref!r})") from None
    return obj


def _entry_points() -> dict[str, str]:
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def resolve(ref: str) -> AlgorithmSpec:
    """The spec of a built-in name, an entry-point name, or ``MODULE:CLASS``."""
    if ref.lower() in BUILTIN:  # GAIL, as the report prints it
        return BUILTIN[ref.lower()]
    # MODULE:CLASS names its target; only a bare name needs the (slow) entry-point scan
    target = ref if ":" in ref else _entry_points().get(ref)
    if target is None:
        choices = ", ".join([*BUILTIN, *_entry_points()])
        raise UnknownAlgorithm(f"unknown algorithm {ref!r}; choose one of: {choices}, or "
                               "MODULE:CLASS")  # fmt: skip
    cls = _import(target)
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name.isidentifier() or name in BUILTIN:
        raise UnknownAlgorithm(f"{target} needs a class attribute `name`, an identifier other "
                               f"than {', '.join(BUILTIN)} (its results directory)")  # fmt: skip
    missing = [
        f"  it has no {sig}"
        for sig in PROTOCOL
        if not callable(getattr(cls, sig[: sig.index("(")], None))
    ]
    if missing:
        raise UnknownAlgorithm(
            "\n".join(
                [
                    f"{target} does not implement the cost-learner "
                    "protocol (imitate.learn.trpo.CostLearner):",
                    *missing,
                ]
            )
        )
    installed = _entry_points().get(name) if ":" in ref else None
    if installed is not None and installed != target:
        raise UnknownAlgorithm(f"{target} is named {name!r}, like the installed plug-in "
                               f"{installed}: their runs would share one results directory; "
                               "give it another `name`")  # fmt: skip
    color = getattr(cls, "color", _PLUGIN_COLORS[sum(map(ord, name)) % len(_PLUGIN_COLORS)])
    return AlgorithmSpec(name, getattr(cls, "display", name), color, "trpo", target,
                         int(getattr(cls, "version", 1)), False, ref)  # fmt: skip


def display(name: str) -> str:
    """Table name of a run's ``algo`` (a plug-in's own name if not built in)."""
    return BUILTIN[name].display if name in BUILTIN else name


def color(name: str) -> str:
    """Line colour of a run's ``algo``."""
    if name in BUILTIN:
        return BUILTIN[name].color
    return _PLUGIN_COLORS[sum(map(ord, name)) % len(_PLUGIN_COLORS)]
