"""``can-mass calibrate DRIVE --vehicle PROFILE``: the spring factors from one weighed drive.

Accelerations fix only the ratio of spring rate to mass: a profile whose springs are 10 %
off puts every mass 10 % off, and no drive alone can tell. Weigh the vehicle once (a
weighbridge: --total-mass; axle scales: --axle-loads FRONT REAR, the sprung loads), record a
drive at that load, and this command runs the vehicle estimator over it (replay's reading of
the log, with the profile's nominal springs), takes per axle the factor known / estimated
load (one for both axles from a total alone), runs it again with those factors in force and
refines them once. It writes the input profile plus a [calibration] table (docs/vehicle.md):
the factors, their own 1-sigma (the profile's spring tolerance from then on), the drive's
name and SHA-256, the date and the loads. estimate, replay and demo take the written profile
like any other (--vehicle FILE).

A drive shorter than 60 s, one on which the estimator never converged (too smooth, parked),
or one whose estimate is more than 1.5 % (1-sigma) uncertain is refused, naming what is missing.

exit status: 0 with the profile written; 1 when the drive is refused or cannot be read; 2 on
a wrong argument.
"""

from __future__ import annotations

import argparse
import hashlib
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from can_mass.commands._options import add_command_parser, add_vehicle_option
from can_mass.errors import ConfigError

if TYPE_CHECKING:
    from can_mass.estimation.calibration import WeighedEstimate
    from can_mass.vehicles import VehicleProfile

EXAMPLES = """\
examples:
  can-mass calibrate weighed.log --vehicle truck --axle-loads 3100 4800 --out truck-042.toml
  can-mass calibrate weighed.blf --vehicle my_truck.toml --total-mass 7900 --out truck-042.toml
  can-mass replay monday.log --vehicle truck-042.toml
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(subparsers, "calibrate", __doc__, EXAMPLES)
    p.add_argument("drive", metavar="DRIVE", help="the weighed drive: a log replay reads")
    add_vehicle_option(p, "its [inputs] table says where the accelerations are")
    p.add_argument(
        "--total-mass", type=float, default=None, metavar="KG",
        help="the known total sprung mass of the drive [kg]",
    )  # fmt: skip
    p.add_argument(
        "--axle-loads", type=float, nargs=2, default=None, metavar=("FRONT_KG", "REAR_KG"),
        help="the known sprung front and rear axle loads [kg]: one factor per axle",
    )  # fmt: skip
    p.add_argument(
        "--out", required=True, metavar="TOML",
        help="the calibrated profile to write (the input profile plus [calibration])",
    )  # fmt: skip
    p.set_defaults(func=_do_calibrate)


def _do_calibrate(args: argparse.Namespace) -> int:
    # Imported here: `can-mass --help` needs none of it (issue 13, start-up time).
    from can_mass.commands._options import vehicle_from_args  # noqa: PLC0415
    from can_mass.commands._output import open_output, say  # noqa: PLC0415

    profile = vehicle_from_args(args)
    axle_loads = None if args.axle_loads is None else (args.axle_loads[0], args.axle_loads[1])
    calibrated = calibrate_drive(args.drive, profile, args.total_mass, axle_loads)
    with open_output(args.out) as out:
        out.write(calibrated.to_toml())
    say("calibrate", f"wrote {args.out}")
    print(_report(calibrated))
    return 0


def calibrate_drive(
    path: str,
    profile: VehicleProfile,
    total_mass: float | None,
    axle_loads: tuple[float, float] | None,
) -> VehicleProfile:
    """``profile`` calibrated on the drive in ``path`` (:func:`~can_mass.estimation.calibration.
    calibrate`, replaying the log); CalibrationRefused or ConfigError (the log cannot be read)
    naming what is wrong."""
    from can_mass.estimation.calibration import calibrate  # noqa: PLC0415

    drive = Path(path)
    try:
        with drive.open("rb") as f:  # in chunks: a drive's log may be gigabytes
            digest = hashlib.file_digest(f, "sha256").hexdigest()
    except OSError as err:
        raise ConfigError(f"cannot read the drive {path}: {err.strerror}") from err
    date = datetime.now(UTC).isoformat(timespec="seconds")
    return calibrate(
        profile, lambda p: _weighed(path, p), total_mass=total_mass, axle_loads=axle_loads,
        drive=drive.name, drive_sha256=digest, date=date,
    )  # fmt: skip


def _weighed(path: str, profile: VehicleProfile) -> WeighedEstimate:
    """The vehicle estimator's last converged total and axle loads over the drive."""
    from can_mass.core.node import NodeOptions  # noqa: PLC0415
    from can_mass.core.pipeline import PipelineConfig  # noqa: PLC0415
    from can_mass.estimation import VehicleConfig  # noqa: PLC0415
    from can_mass.estimation.calibration import WeighedEstimate  # noqa: PLC0415
    from can_mass.services.replay import replay_drive  # noqa: PLC0415
    from can_mass.wire.dbc import EstStatus  # noqa: PLC0415

    config = PipelineConfig(estimator=VehicleConfig(profile=profile))
    (result,) = replay_drive([path], config, options=NodeOptions(inputs=profile.inputs))
    if result.error:
        raise ConfigError(f"{path}: {result.error}")
    total = result.body.get("total")
    front, rear = result.body.get("front"), result.body.get("rear")
    if total is None or front is None or rear is None or total.mass is None:
        return WeighedEstimate(result.sample_time_s, False, 0.0, 0.0, (0.0, 0.0), (0.0, 0.0))
    converged = all(r.status is EstStatus.CONVERGED for r in (total, front, rear))
    return WeighedEstimate(
        result.sample_time_s, converged, total.mass, total.mass_std or 0.0,
        (front.mass or 0.0, rear.mass or 0.0), (front.mass_std or 0.0, rear.mass_std or 0.0),
    )  # fmt: skip


def _report(profile: VehicleProfile) -> str:
    cal = profile.calibration
    assert cal is not None  # calibrate_drive returns a calibrated profile
    rows = ["axle    spring factor   1-sigma   spring N/m"]
    for i, name in enumerate(("front", "rear")):
        rows.append(
            f"{name:<8}{cal.spring_factor[i]:>13.4f}{100 * cal.spring_factor_std[i]:>8.2f} %"
            f"{profile.axle(i).spring_stiffness:>13.0f}"
        )
    return "\n".join(rows)
