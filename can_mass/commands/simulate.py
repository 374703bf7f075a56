"""``can-mass simulate``: the vehicle simulator process, SuspAccel frames at 200 Hz.

Four corners of the quarter-car simulator (:mod:`can_mass.sim`) are sampled every 5 ms
and put on the bus as SuspAccel_FL/FR/RL/RR (ICD v1), paced against absolute deadlines
so the stream does not drift; ``--speedup K`` runs K times faster than real time, and
``--log FILE`` writes the frames to a log as fast as the machine allows, without a bus.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from typing import Any

from can_mass.commands._options import (
    add_bus_options,
    add_command_parser,
    add_vehicle_option,
    bus_opener_from_args,
    open_bus_from_args,
    vehicle_from_args,
)
from can_mass.commands._output import say
from can_mass.errors import ConfigError
from can_mass.services.signals import graceful_stop
from can_mass.services.simulator import send_paced, write_scenario_log
from can_mass.sim import CORNERS, TS, LoadChange, Scenario, SensorFault
from can_mass.wire.bus import NO_FRAMES, close_bus

EXAMPLES = """\
examples:
  can-mass simulate --interface remote --channel ws://127.0.0.1:54701/ --speedup 4
  can-mass simulate -i socketcan -c vcan0 --masses 803 950 1100 1250 --duration 600
  can-mass simulate --log drive.log --duration 300 --seed 3
  can-mass simulate --log stop.log --stop 100 30 --load-change 110 all 1200
  can-mass simulate --log faults.log --fault dropout FR 50 52 --fault saturation RL 80 81
  can-mass simulate --log truck.log --vehicle examples/truck.toml   # in the truck format
"""

#: Time [s] the speed profile takes to slow down into, and to pull away from, a stop.
RAMP_S = 3.0


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario options (over 50 lines only because it declares ten of them)."""
    sc = Scenario()
    g = parser.add_argument_group("scenario")
    g.add_argument(
        "--duration",
        type=float,
        default=sc.duration,
        metavar="S",
        help=f"simulated time [s] (default {sc.duration:g})",
    )
    g.add_argument(
        "--speed",
        type=float,
        default=sc.speed,
        metavar="M_PER_S",
        help=f"vehicle speed [m/s] (default {sc.speed:g})",
    )
    g.add_argument(
        "--terrain-class",
        default=sc.terrain_class,
        metavar="A..H",
        help=f"ISO 8608 road class (default {sc.terrain_class})",
    )
    g.add_argument(
        "--masses",
        type=float,
        nargs=4,
        default=list(sc.masses),
        metavar=("FL", "FR", "RL", "RR"),
        help="sprung mass per corner [kg]",
    )
    g.add_argument(
        "--noise",
        type=float,
        default=sc.noise_std,
        metavar="SIGMA",
        help=f"accelerometer noise std [m/s^2]; 0 turns it off (default {sc.noise_std})",
    )
    g.add_argument(
        "--damper",
        choices=("piecewise", "linear"),
        default=sc.damper,
        help="Table-I piecewise damper or a linear one (default piecewise)",
    )
    g.add_argument("--seed", type=int, default=sc.seed, help="random seed (terrain, noise)")
    g.add_argument(
        "--stop",
        type=float,
        nargs=2,
        action="append",
        default=[],
        metavar=("AT_S", "FOR_S"),
        help="stop at AT_S for FOR_S seconds (repeatable)",
    )
    g.add_argument(
        "--load-change",
        nargs=3,
        action="append",
        default=[],
        metavar=("AT_S", "CORNER", "MASS"),
        help="while stopped, set CORNER (FL/FR/RL/RR or all) to MASS kg (repeatable)",
    )
    g.add_argument(
        "--fault",
        nargs=4,
        action="append",
        default=[],
        metavar=("KIND", "CORNER", "FROM_S", "TO_S"),
        help="sensor fault: dropout, stuck or saturation (repeatable)",
    )


def _corner(name: str) -> int | None:
    if name.lower() == "all":
        return None
    if name.upper() not in CORNERS:
        raise ConfigError(f"corner {name!r} is not one of {', '.join(CORNERS)} or all")
    return CORNERS.index(name.upper())


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{what} {text!r} is not finite")
    return value


def speed_profile(
    speed: float, stops: Sequence[Sequence[float]], duration: float
) -> tuple[tuple[float, float], ...] | None:
    """Breakpoints for driving at ``speed`` with stops ``(at_s, for_s)``; None if no stop."""
    if not stops:
        return None
    points: list[tuple[float, float]] = [(0.0, speed)]
    for at_s, for_s in sorted((float(a), float(f)) for a, f in stops):
        if for_s <= 0:
            raise ConfigError(f"stop duration {for_s} s must be > 0")
        if at_s - RAMP_S < points[-1][0]:
            raise ConfigError(
                f"stop at {at_s} s leaves less than {RAMP_S} s to slow down after {points[-1][0]} s"
            )
        points += [
            (at_s - RAMP_S, speed),
            (at_s, 0.0),
            (at_s + for_s, 0.0),
            (at_s + for_s + RAMP_S, speed),
        ]
    if points[-1][0] < duration:
        points.append((duration, speed))
    return tuple(points)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """A :class:`Scenario` from the scenario options; ConfigError names a bad value."""
    loads = tuple(
        LoadChange(_number(at, "load change time"), _corner(corner), _number(mass, "mass"))
        for at, corner, mass in args.load_change
    )
    faults = []
    for kind, corner, start, end in args.fault:
        c = _corner(corner)
        if c is None:
            raise ConfigError("a sensor fault names one corner, not all")
        start_s, end_s = _number(start, "fault start"), _number(end, "fault end")
        faults.append(SensorFault(kind, c, start_s, end_s))
    return Scenario(
        duration=args.duration,
        speed=args.speed,
        speed_profile=speed_profile(args.speed, args.stop, args.duration),
        terrain_class=args.terrain_class.upper(),
        masses=tuple(args.masses),
        damper=args.damper,
        noise_std=args.noise,
        seed=args.seed,
        load_changes=loads,
        sensor_faults=tuple(faults),
    )


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(
        subparsers,
        "simulate",
        __doc__,
        EXAMPLES,
    )
    add_scenario_arguments(p)
    p.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        metavar="K",
        help="run K times faster than real time (default 1)",
    )
    p.add_argument(
        "--log",
        metavar="FILE",
        default=None,
        help="write the frames to a log instead of a bus, as fast as possible: any format "
        "replay reads (.log .asc .blf .trc .csv, their .gz, .mf4 with the mf4 extra)",
    )
    p.add_argument(
        "--start-index",
        type=int,
        default=0,
        metavar="N",
        help="SampleIndex of the first sample (wraps at 65536)",
    )
    add_vehicle_option(
        p,
        "with [inputs], the frames are the vehicle's own input messages (its DBC, "
        "cycle time, counter and checksum) instead of SuspAccel",
    )
    add_bus_options(p)
    p.set_defaults(func=_do_simulate)


def _do_simulate(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise ConfigError(f"speedup {args.speedup} must be > 0")
    if args.start_index < 0:
        raise ConfigError(f"start index {args.start_index} must be >= 0")
    scenario = scenario_from_args(args)
    vehicle = vehicle_from_args(args)
    inputs = None if vehicle is None else vehicle.inputs
    if args.log:
        t0 = time.perf_counter()
        if inputs is not None:
            from can_mass.services.vehicle_frames import write_vehicle_log  # noqa: PLC0415

            count = write_vehicle_log(args.log, scenario, inputs)
        else:
            count = write_scenario_log(args.log, scenario, args.start_index)
        say(
            "simulate",
            f"wrote {count} frames ({scenario.duration:g} s of driving) "
            f"to {args.log} in {time.perf_counter() - t0:.1f} s",
        )
        return 0
    bus = open_bus_from_args(args, consumes=NO_FRAMES)  # it only sends
    masses = " ".join(f"{m:g}" for m in scenario.masses)
    say("simulate", f"{scenario.duration:g} s at {args.speedup:g}x real time, masses {masses} kg")
    with graceful_stop() as stop:
        try:
            reopen = bus_opener_from_args(args, consumes=NO_FRAMES)
            report = send_paced(
                bus, scenario, args.speedup, args.start_index, stop, reopen, _framer(inputs)
            )
        finally:
            close_bus(bus)
    rate = report.samples * TS / report.wall_s if report.wall_s > 0 else float("nan")
    say(
        "simulate",
        f"sent {report.frames} frames, {report.samples} samples in "
        f"{report.wall_s:.1f} s ({rate:.2f}x real time), {report.overruns} overruns"
        + (f", {report.reconnects} reconnects" if report.reconnects else ""),
    )
    return 0


def _framer(inputs: Any) -> Any:
    """The frames of each sample with a profile's ``[inputs]`` (None: SuspAccel)."""
    if inputs is None:
        return None
    from can_mass.services.vehicle_frames import vehicle_framer  # noqa: PLC0415

    return vehicle_framer(inputs)
