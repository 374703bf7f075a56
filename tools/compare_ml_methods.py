"""Measure every design choice of PCE-ML: ``python -m tools.compare_ml_methods [--quick]``.

Runs the measurements of tools/ml_design/ (Galerkin against collocation ML, the node grids,
log against linear damping nodes, the errors-in-variables compensation, the crossing
correction, damper pooling, the per-sample costs), prints each table as it is measured
and writes docs/ml_design.md with its numbers beside it (docs/ml_design.json). Both are
rewritten after each experiment, so a long run that is stopped keeps what it measured.

Options: ``--quick`` (the test's sizes), ``--only NAME ...`` (rerun some experiments and keep
the other tables of the earlier run), ``--jobs N`` (run the experiments in N processes; the
costs always run last and alone), ``--redraw`` (the page again from its numbers, measuring
nothing), ``--out PATH`` (the page; the numbers go beside it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import nullcontext
from dataclasses import asdict
from itertools import chain
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools.ml_design import accuracy, costs, experiments  # noqa: E402  (after the BLAS set-up)
from tools.ml_design.config import FULL, QUICK, Plan  # noqa: E402
from tools.ml_design.page import COMMAND, SECTIONS, render  # noqa: E402
from tools.paper.table import Table  # noqa: E402

EXPERIMENTS: dict[str, Callable[[Plan], list[Table]]] = {
    "accuracy": lambda p: accuracy.accuracy(p.accuracy),
    "interpolation": lambda p: experiments.interpolation(p.interpolation),
    "input_noise": lambda p: experiments.input_noise(p.noise),
    "pooling": lambda p: experiments.pooling(p.pooling),
    "costs": lambda p: costs.costs(p.cost, p.accuracy.node_grids),
}
NAMES = tuple(EXPERIMENTS)
assert {e for e, _, _ in SECTIONS.values()} == set(NAMES), "every experiment has a section"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="the test's sizes (seconds)")
    parser.add_argument(
        "--only", nargs="+", choices=NAMES, help="run these experiments, keep the others' tables"
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="processes for the accuracy experiments (costs: alone)"
    )
    parser.add_argument(
        "--redraw", action="store_true", help="rewrite the page from its numbers, measure nothing"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "ml_design.md")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs {args.jobs} must be at least 1")
    plan = QUICK if args.quick else FULL
    store = args.out.with_suffix(".json")
    if args.redraw:
        return _redraw(args.out, store)
    tables, seconds = _earlier(store, args.quick) if args.only else ({}, {})
    wanted = list(args.only or NAMES)
    # Costs last and alone: a timing measured beside another experiment is that one's too.
    parallel = [n for n in wanted if n != "costs"] if args.jobs > 1 else []
    with ProcessPoolExecutor(max_workers=args.jobs) if parallel else nullcontext() as pool:
        pending = [pool.submit(_measure, n, args.quick) for n in parallel] if pool else []
        done = (f.result() for f in as_completed(pending))
        alone = (_measure(n, args.quick) for n in wanted if n not in parallel)
        for name, measured, took in chain(done, alone):
            for table in measured:
                tables[table.name] = table
                print(f"\n## {table.name}\n\n{table.markdown()}", flush=True)
            seconds[name] = took
            _write(args.out, store, tables, seconds, plan, args.quick)
    print(f"\nwrote {args.out} and {store}")
    return 0


def _measure(name: str, quick: bool) -> tuple[str, list[Table], float]:
    """One experiment's tables and its wall time [s] (also in a worker process)."""
    t0 = time.perf_counter()
    measured = EXPERIMENTS[name](QUICK if quick else FULL)
    return name, measured, time.perf_counter() - t0


def _redraw(out: Path, store: Path, quiet: bool = False) -> int:
    """The page from ``store`` alone (after a run, its prose may change, its numbers not)."""
    data = json.loads(store.read_text(encoding="utf-8"))
    tables = {name: Table.from_json(name, tab) for name, tab in data["tables"].items()}
    out.write_text(render(tables, data["plan"], data["quick"], data["seconds"]), encoding="utf-8")
    if not quiet:
        print(f"redrew {out} from {store}")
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
    """The numbers, and the page drawn from them as ``--redraw`` would (rewritten after each
    experiment)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    data = {
        "quick": quick,
        "plan": asdict(plan),
        "seconds": seconds,
        "tables": {name: tab.as_json() for name, tab in tables.items()},
    }
    store.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    _redraw(out, store, quiet=True)


if __name__ == "__main__":
    raise SystemExit(main())
