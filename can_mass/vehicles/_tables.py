"""What every table of a vehicle profile is checked for (profile.py, inputs.py)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from can_mass.errors import ConfigError


def _check_keys(
    where: str, table: Mapping[str, Any], required: set[str], optional: set[str]
) -> None:
    """Every required key present and no other key than the known ones (a typo must not pass)."""
    for key in table:
        if key not in required | optional:
            known = ", ".join(sorted(required | optional))
            raise ConfigError(f"{where}unknown key {key!r} (known keys: {known})")
    for key in sorted(required):
        if key not in table:
            raise ConfigError(f"{where}missing key {key!r}")
