"""``can-mass dbc``: where the installed DBC files are, for cantools and other DBC tools.

The package carries its contract: can_mass.dbc (ICD v1.2: the sensor, estimate, diagnostic
and command frames) and j1939_weight.dbc (the J1939 weight messages of --j1939). This
prints their paths, one a line, so that a stock tool reads them from an installed
package without a checkout of the repository.
"""

from __future__ import annotations

import argparse

from can_mass.commands._options import add_command_parser
from can_mass.errors import ConfigError
from can_mass.wire.dbc import DBC_PATH
from can_mass.wire.j1939 import J1939_DBC_PATH

#: The installed DBC files by name (the file name without .dbc).
DBC_FILES = {path.stem: path for path in (DBC_PATH, J1939_DBC_PATH)}

EXAMPLES = """\
examples:
  can-mass dbc                                       # every DBC file, one path a line
  cantools decode "$(can-mass dbc can_mass)" < est.log          # the estimates of a replay
  cantools decode --single-line "$(can-mass dbc j1939_weight)" < est.log   # --j1939 weights
"""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(subparsers, "dbc", __doc__, EXAMPLES)
    p.add_argument(
        "name",
        nargs="*",
        metavar="NAME",
        help=f"only these: {', '.join(DBC_FILES)} (default: all)",
    )
    p.set_defaults(func=_do_dbc)


def _do_dbc(args: argparse.Namespace) -> int:
    unknown = [name for name in args.name if name not in DBC_FILES]
    if unknown:
        raise ConfigError(f"no DBC file {unknown[0]!r}: choose from {', '.join(DBC_FILES)}")
    for name in args.name or DBC_FILES:
        path = DBC_FILES[name].resolve()
        if not path.is_file():
            raise ConfigError(f"DBC file {name} is missing at {path}: reinstall can-mass")
        print(path)
    return 0
