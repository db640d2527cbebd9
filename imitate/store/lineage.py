"""Lineage of a run: which git revisions and package versions trained it, from which iteration.

A run stopped at a machine's stop resumes on the next, perhaps at another revision or on
another machine; ``config.json``'s ``trained_by`` keeps every such stretch, because either
can change the numbers (docs/scale.md, "Stopping at a fixed time").
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from imitate.store.runs import ImitateError, read_json


def trained_by(
    config_path: Path,
    prov: dict[str, Any],
    iteration: int,
    saved: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Which revisions and package versions trained this run, from which iteration.

    A resumed run has several entries: a new one wherever the git revision or the numeric
    packages (``versions``: torch, numpy, MuJoCo, the CPU, ...) changed, because either can
    change the numbers.  ``saved`` is the history the run's checkpoint kept, its durable
    record, which is taken over ``config.json``'s (a file that can be restored or lost while
    the run goes on).  Entries written before versions were recorded per entry take the
    ``versions`` of the ``config.json`` they were read from (its last writer's).
    """
    revision, versions = prov["git_revision"], prov.get("versions", {})
    history: list[dict[str, Any]] = []
    if iteration > 0 and saved:
        history = [dict(h) for h in saved if h["from_iteration"] < iteration]
    elif iteration > 0 and config_path.exists():
        try:
            prev = read_json(config_path)
        except ImitateError:
            prev = {}
        first = {"git_revision": prev.get("git_revision"), "from_iteration": 0}
        history = [dict(h) for h in prev.get("trained_by") or [first]]
        history = [h for h in history if h["from_iteration"] < iteration]
        if history and "versions" not in history[-1] and "versions" in prev:
            history[-1]["versions"] = prev["versions"]
    entry = {"git_revision": revision, "from_iteration": iteration, "versions": versions}
    last = history[-1] if history else None
    if last is None or last["git_revision"] != revision or _changed(last, entry):
        history.append(entry)
    return history


# what changes numbers; ``platform`` (the kernel's name) and ``imitate`` (always 0.1.0) do not
_NUMERIC = ("python", "cpu", "cpu_id", "torch", "numpy", "gymnasium", "mujoco", "envpool")


def _numeric(entry: dict[str, Any]) -> dict[str, str] | None:
    """The number-changing part of a ``trained_by`` entry's versions (None: not recorded)."""
    v = entry.get("versions")
    return None if v is None else {k: v[k] for k in _NUMERIC if k in v}


def _changed(before: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The numeric versions recorded in both entries that differ, as ``name old -> new``.

    A version one entry did not record (the CPU, before runs recorded it) is unknown, not a
    change: a warning must name a difference that was measured.
    """
    a, b = _numeric(before), _numeric(now)
    if a is None or b is None:
        return []
    return [f"{k} {a[k]} -> {b[k]}" for k in _NUMERIC if k in a and k in b and a[k] != b[k]]


def warn_if_versions_changed(
    history: list[dict[str, Any]], title: str, iteration: int | None = None
) -> None:
    """Say so when a run resumes under other package versions: it is no longer bit-identical.

    With ``iteration`` (where this resume starts), only a change made now is reported, not
    one an earlier resume already reported.
    """
    if len(history) < 2 or (iteration is not None and history[-1]["from_iteration"] != iteration):
        return
    changed = _changed(history[-2], history[-1])
    if not changed:
        return
    print(
        f"warning: {title} resumes at iteration {history[-1]['from_iteration']} under other "
        f"versions ({', '.join(changed)}); it will not match an uninterrupted run bit for bit",
        file=sys.stderr,
    )


def describe(history: list[dict[str, Any]], template: str = "{rev} from {it}") -> str:
    """``trained_by`` in one line: each revision from its iteration (``template``).

    Where a resume changed the numeric versions (a new CPU, say), the entry says what changed,
    since that run is not bit-identical to an uninterrupted one.
    """
    parts, before = [], None
    for h in history:
        if "git_revision" not in h:
            continue
        part = template.format(rev=str(h["git_revision"])[:7], it=h["from_iteration"])
        changed = _changed(before, h) if before is not None else []
        parts.append(part + (f" [{', '.join(changed)}]" if changed else ""))
        before = h
    return ", ".join(parts)


def cpu_label(versions: dict[str, Any]) -> str | None:
    """A ``versions`` record's CPU in one name (None where no CPU was recorded).

    The model name, with ``cpu_id`` (family/model and ISA) where recorded: ``AMD EPYC (25/17
    avx512f)``.  "AMD EPYC" alone covered two microarchitectures whose bytes differ.
    """
    name, ident = versions.get("cpu"), versions.get("cpu_id")
    return f"{name} ({ident})" if name and ident else name


def cpu_of(cfg: dict[str, Any]) -> str:
    """The CPU that trained a run (``config.json``'s ``trained_by``), in one word or name.

    ``several`` where a resume changed it, or where one stretch recorded no CPU and another
    did; ``unrecorded`` where none did (runs from before the CPU was recorded).  An entry
    without its own versions is a run's only one, written when ``versions`` sat beside it.
    The name carries ``cpu_id`` only where every stretch recorded it: a model name alone
    (recorded before family/model were) may cover several microarchitectures.
    """
    history = cfg.get("trained_by") or [{}]
    top = (cfg.get("versions") or {}) if len(history) == 1 else {}
    versions = [h.get("versions", top) for h in history]
    cpus = {v.get("cpu") for v in versions}
    ids = {v.get("cpu_id") for v in versions}
    if len(cpus) > 1 or len(ids - {None}) > 1:
        return "several"
    name = cpus.pop()
    if name is None:
        return "unrecorded"
    return cpu_label(versions[0]) if None not in ids else name
