"""The live progress display shared by every training command.

On a terminal it is a rich progress bar with the latest figures; elsewhere (CI, log files) it
prints one plain line every few iterations, so logs stay readable.
"""

from __future__ import annotations

import os
import sys
import time
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class ProgressDisplay:
    """``with ProgressDisplay(title, total, done) as d: d.update(done, fields)``."""

    def __init__(self, title: str, total: int, done: int = 0, every: int = 10):
        """A display for ``total`` iterations of which ``done`` are already finished."""
        self.title, self.total, self.every = title, total, every
        self.console = Console(stderr=True)
        # Sweep workers set IMITATE_QUIET: the sweep shows one display for all of them.
        self.quiet = os.environ.get("IMITATE_QUIET") == "1"
        self.live = self.console.is_terminal and not self.quiet
        self.start_time, self.start_done = time.monotonic(), done
        self.progress: Progress | None = None
        if self.live:
            self.progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[info]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=self.console,
            )
            self.task_id = self.progress.add_task(title, total=total, completed=done, info="")

    def __enter__(self) -> ProgressDisplay:
        if self.progress is not None:
            self.progress.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.progress is not None:
            self.progress.stop()

    def update(self, done: int, fields: dict[str, float]) -> None:
        """Show ``done`` iterations finished and the latest ``fields``."""
        info = "  ".join(f"{k} {_short(v)}" for k, v in fields.items())
        if self.progress is not None:
            self.progress.update(self.task_id, completed=done, info=info)
        elif not self.quiet and (done % self.every == 0 or done == self.total):
            elapsed = time.monotonic() - self.start_time
            rate = (done - self.start_done) / elapsed if elapsed > 0 else 0.0
            eta = (self.total - done) / rate if rate > 0 else float("nan")
            print(f"{self.title} {done}/{self.total}  {info}  eta {eta:.0f}s", file=sys.stderr)


def _short(v: float) -> str:
    if isinstance(v, int):
        return str(v)
    a = abs(v)
    if a >= 1000:
        return f"{v:.0f}"
    if a >= 1 or a == 0:
        return f"{v:.2f}"
    return f"{v:.2g}"
