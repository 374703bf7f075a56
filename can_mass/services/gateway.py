"""``can-mass gateway``: decode the estimate and diagnostic frames, as a gateway would.

Every frame is checked like any receiver checks it (E2E CRC and counter, length,
range); only accepted frames are shown. Output: a live table on a terminal, or one JSON
object per frame (``--format json``), or CSV rows of the corner estimates with the same
columns as ``can-mass replay --out`` (``--format csv``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import dataclass, field
from typing import IO, Any

import can

from can_mass.errors import BusError, ConfigError
from can_mass.wire.bus import BUS_FAULTS, add_bus_arguments, close_bus, open_bus_from_args
from can_mass.wire.codec import FrameChecker, FrameClass
from can_mass.wire.dbc import (
    CORNERS,
    DIAG_PAGES,
    ESTIMATOR_DIAG_ID,
    MASS_EST_IDS,
    MASS_EST_NAMES,
    VEHICLE_MASS_ID,
    EstStatus,
    cycle_time_s,
)

from ._signals import graceful_stop

CSV_HEADER = ("time_s", "corner", "mass_kg", "damping_Nspm", "mass_std_kg", "status")
_MASS_EST_CYCLE = cycle_time_s(MASS_EST_NAMES[0])
assert _MASS_EST_CYCLE is not None  # MassEst_* are cyclic in ICD v1
#: Estimate frames are sent once per MassEst cycle (100 ms) of sample time.
ESTIMATE_PERIOD_S: float = _MASS_EST_CYCLE

EXAMPLES = """\
examples:
  can-mass gateway --interface remote --channel ws://127.0.0.1:54701/
  can-mass gateway -i socketcan -c vcan0 --format json > estimates.jsonl
  can-mass gateway -i remote -c ws://127.0.0.1:54701/ --format csv --duration 60 --out est.csv
"""


def status_name(value: Any) -> str:
    try:
        return EstStatus(int(value)).name
    except (TypeError, ValueError):
        return str(value)


def format_value(value: Any, fmt: str) -> str:
    """A value for a table, "n/a" when it is not available."""
    return "n/a" if value is None else format(float(value), fmt)


def csv_row(time_s: float, corner: int, values: dict[str, Any]) -> list[str]:
    """One row of :data:`CSV_HEADER` from decoded MassEst values (empty = not available)."""

    def fmt(v: Any, digits: int) -> str:
        return "" if v is None else f"{float(v):.{digits}f}"

    return [
        f"{time_s:.3f}",
        CORNERS[corner],
        fmt(values.get("SprungMass"), 1),
        fmt(values.get("Damping"), 0),
        fmt(values.get("MassStd"), 1),
        status_name(values.get("EstStatus")),
    ]


@dataclass
class CornerTrace:
    """What the gateway received of one corner's MassEst, in sample time."""

    times: list[float] = field(default_factory=list)
    mass: list[float | None] = field(default_factory=list)
    std: list[float | None] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    frames: int = 0


class GatewayView:
    """The latest decoded estimate and diagnostic values, and each corner's history.

    The n-th MassEst frame of a corner is taken to describe sample time ``n x 0.1 s``
    (frames lost on the way, which the counter reveals, count too): the frames carry no
    time, and the gateway's own clock would run at the simulator's speed-up.
    """

    def __init__(self) -> None:
        self.checker = FrameChecker(ids=(*MASS_EST_IDS, VEHICLE_MASS_ID, ESTIMATOR_DIAG_ID))
        self._corner_of = {fid: i for i, fid in enumerate(MASS_EST_IDS)}
        self.corners: list[dict[str, Any] | None] = [None] * len(CORNERS)
        self.vehicle: dict[str, Any] | None = None
        self.diag: dict[str, int] = {}
        self.traces = [CornerTrace() for _ in CORNERS]

    def receive(self, msg: can.Message) -> tuple[str, dict[str, Any], float | None] | None:
        """Check and take in one frame; returns (message, values, sample time) if accepted."""
        res = self.checker.check(msg)
        if res.values is None or res.name is None:
            return None
        values = dict(res.values)
        corner = self._corner_of.get(res.frame_id)
        t = None
        if corner is not None:
            trace = self.traces[corner]
            trace.frames += 1 + res.lost
            t = (trace.frames - 1) * ESTIMATE_PERIOD_S
            self.corners[corner] = values
            trace.times.append(t)
            trace.mass.append(values.get("SprungMass"))
            trace.std.append(values.get("MassStd"))
            trace.status.append(status_name(values.get("EstStatus")))
        elif res.frame_id == VEHICLE_MASS_ID:
            self.vehicle = values
        else:
            page = int(values.get("DiagPage", -1))  # type: ignore[arg-type]
            if 0 <= page < len(DIAG_PAGES):
                for name in DIAG_PAGES[page]:
                    if values.get(name) is not None:
                        self.diag[name] = int(values[name])  # type: ignore[arg-type]
        return res.name, values, t

    def render(self) -> str:
        """The live table."""
        num = format_value
        lines = [f"{'corner':<7}{'mass kg':>10}{'+/- kg':>9}{'damping N*s/m':>15}  status"]
        for c, name in enumerate(CORNERS):
            v = self.corners[c]
            if v is None:
                lines.append(f"{name:<7}{'-':>10}{'-':>9}{'-':>15}  (no frame yet)")
                continue
            lines.append(
                f"{name:<7}{num(v.get('SprungMass'), '.1f'):>10}{num(v.get('MassStd'), '.1f'):>9}"
                f"{num(v.get('Damping'), '.0f'):>15}  {status_name(v.get('EstStatus'))}"
            )
        if self.vehicle is not None:
            v = self.vehicle
            lines.append(
                f"{'total':<7}{num(v.get('TotalMass'), '.1f'):>10}"
                f"{num(v.get('TotalMassStd'), '.1f'):>9}{'':>15}  "
                f"{status_name(v.get('EstStatus'))} (corners {int(v.get('CornerMask', 0)):04b})"
            )
        if self.diag:
            lines.append("diag: " + ", ".join(f"{k} {v}" for k, v in self.diag.items()))
        stats = self.checker.total
        # Frames of other IDs (the sensors' SuspAccel, say) are not the gateway's business.
        rejected = stats.rejected - stats[FrameClass.UNKNOWN_ID]
        lines.append(
            f"gateway: {stats.accepted} estimate frames accepted, {rejected} rejected, "
            f"{stats.lost} lost"
        )
        return "\n".join(lines)


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "gateway",
        help="decode MassEst, VehicleMass and EstimatorDiag frames (table, JSON or CSV)",
        description=__doc__,
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--format",
        choices=("table", "json", "csv"),
        default="table",
        help="live table (default), JSON lines, or CSV of the corner estimates",
    )
    p.add_argument("--out", metavar="FILE", default=None, help="write to FILE, not stdout")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds (default: run until signalled)",
    )
    p.add_argument(
        "--refresh",
        type=float,
        default=0.5,
        metavar="S",
        help="table refresh period [s] (default 0.5)",
    )
    add_bus_arguments(p)
    p.set_defaults(func=run)


def serve(
    bus: can.BusABC,
    view: GatewayView,
    out: IO[str],
    fmt: str,
    stop: object,
    duration_s: float | None = None,
    refresh_s: float = 0.5,
    live: bool = False,
) -> None:
    """Receive until ``stop`` is set (or ``duration_s``), writing in format ``fmt``."""
    is_set = getattr(stop, "is_set", lambda: False)
    writer = csv.writer(out) if fmt == "csv" else None
    if writer is not None:
        writer.writerow(CSV_HEADER)
    start = last_draw = time.monotonic()
    try:
        while not is_set():
            msg = bus.recv(timeout=0.05)
            now = time.monotonic()
            if msg is not None:
                got = view.receive(msg)
                if got is not None:
                    name, values, t = got
                    if fmt == "json":
                        rec = {"time_s": round(now - start, 4), "message": name}
                        rec.update(
                            {
                                k: (v if v is None or isinstance(v, int | float) else str(v))
                                for k, v in values.items()
                            }
                        )
                        out.write(json.dumps(rec) + "\n")
                    elif writer is not None and t is not None:
                        corner = MASS_EST_IDS.index(msg.arbitration_id)
                        writer.writerow(csv_row(t, corner, values))
            if fmt == "table" and now - last_draw >= refresh_s:
                last_draw = now
                table = view.render()
                if live:
                    out.write("\x1b[H\x1b[2J" + table + "\n")
                else:
                    out.write(table + "\n\n")
                out.flush()
            if duration_s is not None and now - start >= duration_s:
                break
    except BUS_FAULTS as err:
        raise BusError(f"bus fault: {err}") from err
    if fmt == "table" and not live:
        out.write(view.render() + "\n")
    out.flush()


def run(args: argparse.Namespace) -> int:
    if not args.refresh > 0:
        raise ConfigError(f"refresh period {args.refresh} s must be > 0")
    out: IO[str]
    if args.out:
        try:
            out = open(args.out, "w", encoding="utf-8", newline="")  # noqa: SIM115
        except OSError as err:
            raise ConfigError(f"cannot write {args.out}: {err.strerror}") from err
    else:
        out = sys.stdout
    bus = open_bus_from_args(args)
    live = args.format == "table" and out is sys.stdout and sys.stdout.isatty()
    try:
        with graceful_stop() as stop:
            serve(bus, GatewayView(), out, args.format, stop, args.duration, args.refresh, live)
    finally:
        close_bus(bus)
        if out is not sys.stdout:
            out.close()
    return 0


__all__ = ["CSV_HEADER", "GatewayView", "csv_row", "format_value", "serve"]
