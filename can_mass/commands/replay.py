"""``can-mass replay LOG...``: the daemon's pipeline, offline, over recorded logs.

The frames of ``.log`` (candump -L), ``.asc`` and ``.blf`` files go through the same
estimator node as on the bus, in file order and at full speed. The estimates are
therefore identical to the live daemon's on the same frames. The log's own timestamps
stand in for the daemon's clock (they only decide what is published while the sensors
are silent).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import IO

from can_mass.commands._node import add_node_options, node_from_args
from can_mass.commands._options import (
    add_command_parser,
    add_estimator_options,
    pipeline_config_from_args,
)
from can_mass.commands._output import open_output, say
from can_mass.services.gateway import CSV_HEADER, format_value
from can_mass.services.replay import CsvSink, ReplayResult, replay
from can_mass.wire.dbc import CORNERS, SAMPLE_PERIOD_S
from can_mass.wire.logs import open_log_writer

EXAMPLES = """\
examples:
  can-mass replay drive.log
  can-mass replay day1.blf day2.blf --out est.csv --log-out est.log
  can-mass replay drive.asc --order 5 --gains 0.05 0.05 --out est.csv
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(
        subparsers,
        "replay",
        "run the estimator over .log/.asc/.blf files at full speed",
        __doc__,
        EXAMPLES,
    )
    p.add_argument("logs", nargs="+", metavar="LOG", help="log files, replayed in this order")
    p.add_argument(
        "--out",
        metavar="CSV",
        default=None,
        help="write every estimate frame as CSV (" + ",".join(CSV_HEADER) + ")",
    )
    p.add_argument(
        "--log-out",
        metavar="LOG",
        default=None,
        help="write every frame the daemon would have sent to a log",
    )
    add_estimator_options(p)
    add_node_options(p)
    p.set_defaults(func=_do_replay)


def _do_replay(args: argparse.Namespace) -> int:
    node = node_from_args(args, pipeline_config_from_args(args), "replay")
    log_out = open_log_writer(args.log_out) if args.log_out else None
    out_csv: IO[str] | None = None
    try:
        out_csv = open_output(args.out) if args.out else None
        sink = CsvSink(out_csv) if out_csv is not None else None
        progress = _Progress(sys.stderr) if sys.stderr.isatty() else None
        result = replay(args.logs, node, sink, log_out, progress)
        if progress is not None:
            progress.close()
    finally:
        if out_csv is not None:
            out_csv.close()
        if log_out is not None:
            log_out.stop()
    if sink is not None:
        say("replay", f"wrote {sink.rows} estimate rows to {args.out}")
    print(summary(result))
    return 0


class _Progress:
    """A one-line progress indicator on a terminal, at most five times a second."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self._last = 0.0

    def __call__(self, frames: int, sample_s: float) -> None:
        now = time.monotonic()
        if now - self._last < 0.2:
            return
        self._last = now
        self.stream.write(f"\rreplay: {frames} frames, {sample_s:8.1f} s of sample time")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def summary(result: ReplayResult) -> str:
    """A per-corner summary, the frame counts and the speed."""
    num = format_value

    lines = [
        f"{'corner':<7}{'mass kg':>10}{'+/- kg':>9}{'damping':>9}  {'status':<11}first CONVERGED"
    ]
    last = result.last
    for c, name in enumerate(CORNERS):
        if last is None:
            lines.append(f"{name:<7}{'-':>10}")
            continue
        ce = last.corners[c]
        first = result.first_converged[c]
        lines.append(
            f"{name:<7}{num(ce.mass, '.1f'):>10}{num(ce.mass_std, '.1f'):>9}"
            f"{num(ce.damping, '.0f'):>9}  {ce.status.name:<11}"
            + ("never" if first is None else f"{first:.1f} s")
        )
    if last is not None and last.vehicle.total_mass is not None:
        lines.append(
            f"{'total':<7}{last.vehicle.total_mass:>10.1f}"
            f"{num(last.vehicle.total_std, '.1f'):>9}  {last.vehicle.status.name}"
        )
    lines.append("frames: " + ", ".join(f"{k} {v}" for k, v in result.node.diag_counters().items()))
    sim_s = result.sample_time_s + SAMPLE_PERIOD_S if last is not None else 0.0
    speed = sim_s / result.wall_s if result.wall_s > 0 else float("inf")
    lines.append(
        f"replayed {result.frames_in} frames, {sim_s:.1f} s of sample time in "
        f"{result.wall_s:.1f} s ({speed:.0f}x real time)"
    )
    return "\n".join(lines)
