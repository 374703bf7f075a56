"""docs/ml_design.md: what each measurement is, its size, its table and the command."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from tools.paper.table import Table

from .config import Plan

COMMAND = "python tools/compare_ml_methods.py"

_INTRO = f"""# PCE-ML: the design choices, measured

Every design choice of the default estimator, PCE maximum likelihood
(`can_mass/estimation/pce_ml.py` with `collocation.py`, `likelihood.py`, `confidence.py`,
`windows.py`), against the alternative it was chosen over, on the project's simulator
(`can_mass.sim`: Table I's quarter cars, the piecewise damper unless said otherwise, seeded
drives). Errors are relative mass errors `m_hat / m - 1` in per cent over every corner of every
drive; "worst" is the largest magnitude (signed where a bias is measured), "median" the median
magnitude. Where a bias is measured the masses lie inside the prior (750-1750 kg: PCE-ML reports
a mass beyond the prior at its edge, which would hide a bias outwards); elsewhere the first drive
has 700, 950, 1300, 1800 kg and the others uniform draws over the prior.

Regenerate this page (all tables, about half an hour on a loaded 2-core machine):

    {COMMAND}

One experiment only: `{COMMAND} --only NAME` (NAME: the section names below); the sizes of
each are `tools/ml_design/config.py`'s `FULL` (printed at each section). The test runs
`{COMMAND} --quick --out DIR` (a few seconds of drive each).
"""

#: Section name (the table's) -> (title, what was measured and how).
_SECTIONS: dict[str, tuple[str, str]] = {
}


def render(
    tables: Mapping[str, Table], plan: Plan, quick: bool, seconds: Mapping[str, float]
) -> str:
    """The page from the tables measured so far (in the order of :data:`_SECTIONS`)."""
    parts = [_INTRO]
    if quick:
        parts.append(
            "**This is a `--quick` run: the sizes are the test's, not the figures to cite.**\n"
        )
    sizes: dict[str, Any] = asdict(plan)
    size_of = {"galerkin_vs_collocation": "galerkin", "model_floor": "floor", "costs": "cost"}
    for name, (title, text) in _SECTIONS.items():
        if name not in tables:
            continue
        size = sizes[size_of.get(name, name)]
        took = f", {seconds[name]:.0f} s" if name in seconds else ""
        parts.append(
            f"## {title}\n\n{text}\n\nSize: `{size}`{took}. "
            f"Rerun: `{COMMAND} --only {name}`.\n\n{tables[name].markdown()}\n"
        )
    return "\n".join(parts)


NAMES = tuple(_SECTIONS)
