"""``ROOT/sweeps/*.json``: a record of each ``run-all`` invocation (wall time, counts)."""

from __future__ import annotations

import os
import platform
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from imitate.store.runs import (
    git_revision,
    write_json,
)


class SweepRecord:
    """``ROOT/sweeps/START-PID.json``: one sweep invocation, rewritten as it goes.

    Start and last-update times (UTC), wall seconds, git revision, host, the options, the job
    counts and the nominal env steps of the runs it finished; ``status`` is ``running`` until
    it ends (``finished`` or ``interrupted``), so a killed sweep still leaves its last update.
    These files are where a block's wall time is read from (``imitate report``).
    """

    def __init__(self, root: Path, options: dict[str, Any]):
        """Name the record after the start time and process id."""
        self.t0, self.start = time.monotonic(), datetime.now(UTC)
        self.revision = git_revision()
        stamp = self.start.strftime("%Y%m%dT%H%M%S.%fZ")
        self.path = root / "sweeps" / f"{stamp}-{os.getpid()}.json"
        self.options = options
        _clean_dead_records(root / "sweeps")

    def update(self, counts: dict[str, int], env_steps: int, state: str = "running") -> None:
        """Rewrite the record with the current counts (never fails the sweep)."""
        try:
            write_json(self.path, {
                "started": self.start.isoformat(timespec="seconds"),
                "updated": datetime.now(UTC).isoformat(timespec="seconds"),
                "wall_s": round(time.monotonic() - self.t0, 1),
                "status": state, "git_revision": self.revision, "host": platform.node(),
                "cpus": os.cpu_count(), "options": self.options, "counts": dict(counts),
                "env_steps_done": env_steps})  # fmt: skip
        except OSError:
            pass  # the record is informational; the runs' own files are what count


def _clean_dead_records(directory: Path) -> None:
    """Remove temp files that killed sweeps left while rewriting their records.

    A record's temp file is ``.START-PID.json.XXXX.tmp``; it is a dead writer's when no process
    PID is alive (a live sweep may be writing its own right now).
    """
    for p in directory.glob(".*.json.*.tmp"):
        try:
            pid = int(p.name[1:].split(".json.")[0].rsplit("-", 1)[1])
            os.kill(pid, 0)
        except (ValueError, IndexError, ProcessLookupError):
            p.unlink(missing_ok=True)
        except PermissionError:
            pass  # alive, another user's
