"""A tool's section of docs/results.md, between its two markers, replaced in place."""

from __future__ import annotations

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
