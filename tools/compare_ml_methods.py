"""Measure every design choice of PCE-ML: ``python tools/compare_ml_methods.py [--quick]``.

Runs the measurements of tools/ml_design/ (Galerkin against collocation ML, the damping nodes'
spacing and the node grids, the errors-in-variables compensation, damper pooling, the model
floor and the crossing correction, the per-sample costs), prints each table as it is measured
and writes docs/ml_design.md with its numbers beside it (docs/ml_design.json). Both are
rewritten after each experiment, so a long run that is stopped keeps what it measured.

Options: ``--quick`` (the test's sizes), ``--only NAME ...`` (rerun some experiments and keep
the other tables of the earlier run), ``--out PATH`` (the page; the numbers go beside it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools.ml_design import costs, experiments  # noqa: E402  (after the path and BLAS set-up)
from tools.ml_design.config import FULL, QUICK, Plan  # noqa: E402
from tools.ml_design.page import NAMES, render  # noqa: E402
from tools.paper.table import Table  # noqa: E402

EXPERIMENTS: dict[str, Callable[[Plan], list[Table]]] = {
    "galerkin_vs_collocation": lambda p: experiments.galerkin_vs_collocation(p.galerkin),
    "interpolation": lambda p: experiments.interpolation(p.interpolation),
    "input_noise": lambda p: experiments.input_noise(p.noise),
    "pooling": lambda p: experiments.pooling(p.pooling),
    "model_floor": lambda p: experiments.model_floor(p.floor),
    "costs": lambda p: costs.costs(p.cost, p.interpolation.log_grids),
}
assert tuple(EXPERIMENTS) == NAMES, "every experiment has a section on the page, in order"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python tools/compare_ml_methods.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="the test's sizes (seconds)")
    parser.add_argument(
        "--only", nargs="+", choices=NAMES, help="run these experiments, keep the others' tables"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "ml_design.md")
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    store = args.out.with_suffix(".json")
    tables, seconds = _earlier(store, args.quick) if args.only else ({}, {})
    for name in args.only or NAMES:
        t0 = time.perf_counter()
        for table in EXPERIMENTS[name](plan):
            tables[table.name] = table
            print(f"\n## {table.name}\n\n{table.markdown()}", flush=True)
        seconds[name] = time.perf_counter() - t0
        _write(args.out, store, tables, seconds, plan, args.quick)
    print(f"\nwrote {args.out} and {store}")
    return 0


def _earlier(store: Path, quick: bool) -> tuple[dict[str, Table], dict[str, float]]:
    """The tables of an earlier run of the same kind (full or quick), to keep beside new ones."""
    if not store.exists():
        return {}, {}
    data = json.loads(store.read_text(encoding="utf-8"))
    if data.get("quick") != quick:
        return {}, {}
    tables = {name: Table.from_json(name, tab) for name, tab in data["tables"].items()}
    return tables, dict(data["seconds"])


def _write(
    out: Path,
    store: Path,
    tables: dict[str, Table],
    seconds: dict[str, float],
    plan: Plan,
    quick: bool,
) -> None:
    """The page and its numbers (rewritten after each experiment)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(tables, plan, quick, seconds), encoding="utf-8")
    data = {
        "quick": quick,
        "plan": asdict(plan),
        "seconds": seconds,
        "tables": {name: tab.as_json() for name, tab in tables.items()},
    }
    store.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    raise SystemExit(main())
