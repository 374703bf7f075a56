"""One section of docs/results.md, written by a measuring tool between its two markers."""

from __future__ import annotations

from pathlib import Path


def write_section(
    page_path: Path, markers: tuple[str, str], title: str, intro: str, command: str, text: str
) -> None:
    """The section ``## title``, its intro, the command that made it and its text, between the
    two markers (replacing an earlier one) or appended."""
    begin, end = markers
    section = f"{begin}\n## {title}\n\n{intro}\n\n    {command}\n\n{text}\n{end}"
    page = page_path.read_text(encoding="utf-8") if page_path.exists() else ""
    if begin in page and end in page:
        page = page[: page.index(begin)] + section + page[page.index(end) + len(end) :]
    else:
        page = page.rstrip("\n") + "\n\n" + section + "\n"
    page_path.write_text(page, encoding="utf-8")
