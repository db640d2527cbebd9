"""The one way the benchmarks write their tables: title, command, machine, versions, rows."""

from __future__ import annotations

import platform
from pathlib import Path

from imitate.store.runs import atomic_write_bytes, cpu_model


def write_table(out: Path, title: str, lines: list[str], versions: dict[str, str], revision: str,
                header: list[str], rows: list[str]) -> None:  # fmt: skip
    """``out``: ``# title``, ``lines`` (the command and what was measured), machine, versions
    and revision, then a Markdown table of ``header`` and ``rows``; atomically.
    """
    text = "\n".join([
        f"# {title}", "", *lines,
        f"Machine: {cpu_model() or 'unknown CPU'}, {platform.platform()}.",
        f"Versions: {versions}; git revision {revision}.", "",
        "| " + " | ".join(header) + " |", "|" + "---|" * len(header), *rows, ""])  # fmt: skip
    atomic_write_bytes(out, text.encode())
    print(f"-> {out}")
