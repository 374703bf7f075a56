"""``can-mass vehicles``: the vehicle profiles shipped with can-mass, for ``--vehicle NAME``.

One line per profile: its name for ``--vehicle``, what it describes, the wheelbase and track,
and the prior the estimators search (the total sprung mass, the centre of gravity behind the
front axle and to the left). ``--show NAME|FILE`` prints one profile as TOML, to copy and
edit for another vehicle (``--vehicle my_truck.toml``; the schema is in docs/vehicle.md).
"""

from __future__ import annotations

import argparse

from can_mass.commands._options import add_command_parser
from can_mass.vehicles import VehicleProfile, shipped_profiles

EXAMPLES = """\
examples:
  can-mass vehicles                          # the shipped profiles
  can-mass vehicles --show truck > my_truck.toml   # a start for another vehicle
  can-mass replay drive.log --vehicle my_truck.toml
"""

HEADER = (
    f"{'name':<8}{'vehicle':<28}{'wheelbase m':>12}{'track m':>9}  "
    f"{'total mass kg':<15}{'CG from front m':<17}{'CG lateral m'}"
)


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(subparsers, "vehicles", __doc__, EXAMPLES)
    p.add_argument(
        "--show",
        metavar="NAME|FILE",
        default=None,
        help="print this profile (a shipped name or a .toml file) as TOML instead",
    )
    p.set_defaults(func=_do_vehicles)


def profile_line(name: str, profile: VehicleProfile) -> str:
    """One row of the listing (:data:`HEADER`)."""
    prior = profile.prior
    mass = f"{prior.total_mass[0]:g}-{prior.total_mass[1]:g}"
    cg_x = f"{prior.cg_from_front[0]:.2f}-{prior.cg_from_front[1]:.2f}"
    cg_y = f"{prior.cg_lateral[0]:+.2f} to {prior.cg_lateral[1]:+.2f}"
    return (
        f"{name:<8}{profile.name:<28}{profile.wheelbase:>12.2f}{profile.track:>9.2f}  "
        f"{mass:<15}{cg_x:<17}{cg_y}"
    )


def _do_vehicles(args: argparse.Namespace) -> int:
    if args.show is not None:
        print(VehicleProfile.load(args.show).to_toml(), end="")
        return 0
    print(HEADER)
    for name in shipped_profiles():
        print(profile_line(name, VehicleProfile.named(name)))
    return 0
