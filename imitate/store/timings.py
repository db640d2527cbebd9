"""What a run's (or expert's) ``timing.csv`` measured: its rate and its pace (no torch).

The sweep's estimates (``jobstate.estimate_seconds``, ``jobstate.rate_here``) read them.
"""

from __future__ import annotations

import bisect
import hashlib
import json
import math
from pathlib import Path


def rates_on(out: Path, cpu: str) -> list[float]:
    """``steps_per_s`` of the iterations in ``out/timing.csv`` that a CPU named ``cpu`` ran."""
    try:
        config, timing = ((out / name).read_bytes() for name in ("config.json", "timing.csv"))
    except OSError:
        return []
    # A sweep re-estimates its jobs as runs start, and every job of a task reads all the task's
    # timings: parse each pair of files once.  Keyed on their contents, not on file times, whose
    # granularity can hide a rewrite.
    key = (cpu, hashlib.blake2b(config + b"\0" + timing, digest_size=16).digest())
    if key not in _PARSED:
        if len(_PARSED) >= 4096:
            _PARSED.clear()
        _PARSED[key] = _parse_rates(config, timing, cpu)
    return list(_PARSED[key])


_PARSED: dict[tuple[str, bytes], tuple[float, ...]] = {}


def _parse_rates(config: bytes, timing: bytes, cpu: str) -> tuple[float, ...]:
    """``rates_on`` of a ``config.json`` and a ``timing.csv``, given as their bytes."""
    try:
        c = json.loads(config)
        segments = c.get("trained_by") or [{"from_iteration": 0,
                                            "versions": c.get("versions", {})}]  # fmt: skip
        starts = [int(s.get("from_iteration", 0)) for s in segments]
        here = [(s.get("versions") or {}).get("cpu") == cpu for s in segments]
        # ``lineage.trained_by`` writes its segments in order; any other order is not ours
        if not any(here) or starts != sorted(starts):
            return ()
        header, *rows = timing.decode().splitlines()
        cols = header.split(",")
        it, col = cols.index("iter"), cols.index("steps_per_s")
        rates = []
        for r in rows:
            cells = r.split(",")
            # the segment that ran this iteration: the last one starting at or before it
            seg = bisect.bisect_right(starts, int(cells[it])) - 1
            rate = float(cells[col])
            if seg >= 0 and here[seg] and math.isfinite(rate) and rate > 0:
                rates.append(rate)
        return tuple(rates)
    except (ValueError, IndexError, TypeError, AttributeError):
        return ()


# A run's pace is the median of its latest iterations: enough to smooth one slow iteration (a
# budget-curve evaluation, a checkpoint write), recent enough to be the current machine's.
RECENT_ITERATIONS = 25


def recent_seconds_per_iteration(out: Path) -> float | None:
    """Median seconds (sampling plus update) of a run's latest iterations, by ``timing.csv``."""
    try:
        with open(out / "timing.csv") as f:
            header, *rows = f.read().splitlines()
        cols = header.split(",")
        i, j = cols.index("sample_s"), cols.index("update_s")
        secs = sorted(float((c := r.split(","))[i]) + float(c[j])
                      for r in rows[-RECENT_ITERATIONS:])  # fmt: skip
    except (OSError, ValueError, IndexError):
        return None
    if not secs or not all(math.isfinite(x) and x >= 0 for x in secs):
        return None
    return secs[len(secs) // 2]


def median_rate(out: Path) -> float | None:
    """Median env steps per second of an expert's finished iterations (``timing.csv``)."""
    try:
        with open(out / "timing.csv") as f:
            header, *rows = f.read().splitlines()
        col = header.split(",").index("steps_per_s")
        rates = sorted(float(r.split(",")[col]) for r in rows)
        return rates[len(rates) // 2] or None  # a zero rate measures nothing
    except (OSError, ValueError, IndexError):
        return None
