"""A tool's section of docs/results.md, between its two markers, replaced in place."""

from __future__ import annotations

import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results.md"


def write_section(
    markers: tuple[str, str], title: str, intro: str, command: str, text: str, path: Path = RESULTS
) -> None:
    """Put ``## title``, ``intro``, the ``command`` that made it and ``text`` between the
    ``markers`` (begin, end) of ``path``: replacing an earlier section, else at the end."""
    begin, end = markers
    section = f"{begin}\n## {title}\n\n{intro}\n\n    {command}\n\n{text}\n{end}"
    page = path.read_text(encoding="utf-8") if path.exists() else ""
    if begin in page and end in page:
        page = page[: page.index(begin)] + section + page[page.index(end) + len(end) :]
    else:
        page = page.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(page, encoding="utf-8")


def printed_tables(
    prog: str, argv: list[str] | None, text: str, runs: int, started: float
) -> tuple[str, str]:
    """A Monte Carlo's tables ``text`` with its run count and wall clock (since ``started``,
    ``time.time()``), printed; returns them and the command that made them (``python -m
    prog`` and its arguments)."""
    command = f"python -m {prog} " + " ".join(argv if argv is not None else sys.argv[1:])
    text += f"\n\n{runs} runs in {time.time() - started:.0f} s wall clock."
    print(text)
    return text, command.strip()
