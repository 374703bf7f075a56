"""The ``[inputs]`` table of a vehicle profile: where a vehicle's own CAN signals carry the
body and axle accelerations of each corner (docs/inputs.md).

Without it can-mass reads the ICD's SuspAccel frames (0x110-0x113). With it each corner's
body (sprung) and axle (unsprung) acceleration is a signal of a message of the vehicle's own
DBC::

    [inputs]
    FL.body = { dbc = "truck.dbc", message = "SuspSensFL", signal = "AccZ_Body", scale = 9.81 }
    FL.axle = { dbc = "truck.dbc", message = "SuspSensFL", signal = "AccZ_Axle", scale = 9.81 }
    ...                                                    # FR, RL, RR alike

The acceleration in m/s^2, up positive and gravity removed (the estimator's convention), is
``sign * (scale * value + offset)`` with ``value`` the signal's physical value as the DBC
decodes it (``scale = 9.81`` for a signal in g; ``offset = -9.81`` takes out the 1 g of a
sensor that measures gravity; ``sign = -1`` for a sensor mounted upside down). ``channel``
takes the message from that channel of a multi-channel log or bus only (python-can's
``Message.channel``, compared as text). ``dbc`` is relative to the profile's folder.

A leaf, like the rest of :mod:`can_mass.vehicles`: it only checks and holds the table; the
decoding is :mod:`can_mass.wire.vehicle_signals`, the resampling :mod:`can_mass.core.resample`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from can_mass.errors import ConfigError
from can_mass.vehicles._tables import _check_keys

#: The two accelerations of a corner, in the order of :attr:`VehicleInputs.signals`.
KINDS = ("body", "axle")
_CORNERS = ("FL", "FR", "RL", "RR")
_REQUIRED = frozenset({"dbc", "message", "signal"})
_OPTIONAL = frozenset({"scale", "offset", "sign", "channel"})


@dataclass(frozen=True)
class InputSignal:
    """One acceleration: a signal of a message of a vehicle DBC, and how to read it.

    Attributes
    ----------
    dbc : str
        The DBC file as the profile names it (relative to the profile's folder, or absolute).
    message, signal : str
        Names in that DBC.
    scale : float
        m/s^2 per unit of the signal's physical value (9.81 for g), > 0.
    offset : float
        Added after ``scale`` [m/s^2].
    sign : int
        +1, or -1 where the sensor's axis points down.
    channel : str or None
        Only frames of this channel (``str(Message.channel)``); None: any channel.
    dbc_path : str
        ``dbc`` resolved against the profile's folder (not part of the identity).
    """

    dbc: str
    message: str
    signal: str
    scale: float = 1.0
    offset: float = 0.0
    sign: int = 1
    channel: str | None = None
    dbc_path: str = field(default="", compare=False)

    @classmethod
    def from_dict(cls, table: Any, where: str, base: Path | None) -> InputSignal:
        """Check one ``{ dbc = ..., message = ..., signal = ... }`` table."""
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(table).__name__}")
        _check_keys(where, table, set(_REQUIRED), set(_OPTIONAL))
        for key in sorted(_REQUIRED):
            if not isinstance(table[key], str) or not table[key].strip():
                raise ConfigError(f"{where}{key} {table[key]!r} must be a non-empty string")
        scale = _finite(where, "scale", table.get("scale", 1.0))
        if not scale > 0.0:
            raise ConfigError(
                f"{where}scale {table['scale']!r} must be a finite number > 0 "
                "(m/s^2 per unit of the signal; sign = -1 turns the axis)"
            )
        offset = _finite(where, "offset", table.get("offset", 0.0))
        sign = table.get("sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise ConfigError(f"{where}sign {sign!r} must be 1 or -1")
        channel = table.get("channel")
        bad_channel = isinstance(channel, bool) or not isinstance(channel, str | int)
        if channel is not None and bad_channel:
            raise ConfigError(f"{where}channel {channel!r} must be a string or an integer")
        dbc = table["dbc"].strip()
        path = Path(dbc) if base is None or Path(dbc).is_absolute() else base / dbc
        return cls(
            dbc=dbc,
            message=table["message"].strip(),
            signal=table["signal"].strip(),
            scale=scale,
            offset=offset,
            sign=int(sign),
            channel=None if channel is None else str(channel),
            dbc_path=str(path),
        )

    def to_dict(self) -> dict[str, Any]:
        """The table as TOML holds it (defaults left out)."""
        out: dict[str, Any] = {"dbc": self.dbc, "message": self.message, "signal": self.signal}
        if self.scale != 1.0:
            out["scale"] = self.scale
        if self.offset != 0.0:
            out["offset"] = self.offset
        if self.sign != 1:
            out["sign"] = self.sign
        if self.channel is not None:
            out["channel"] = self.channel
        return out

    def to_m_s2(self, value: float) -> float:
        """The acceleration [m/s^2] of the signal's physical ``value``."""
        return self.sign * (self.scale * value + self.offset)

    def from_m_s2(self, accel: float) -> float:
        """The signal's physical value of an acceleration [m/s^2] (to write a log)."""
        return (self.sign * accel - self.offset) / self.scale


@dataclass(frozen=True)
class VehicleInputs:
    """The eight accelerations, two per corner (see the module docstring).

    Attributes
    ----------
    body, axle : tuple of 4 InputSignal
        Per corner, FL FR RL RR: the sprung (body) and the unsprung (axle) acceleration.
    """

    body: tuple[InputSignal, InputSignal, InputSignal, InputSignal]
    axle: tuple[InputSignal, InputSignal, InputSignal, InputSignal]

    @classmethod
    def from_dict(cls, table: Any, where: str, base: Path | None) -> VehicleInputs:
        """Check the ``[inputs]`` table; ``where`` prefixes every error, ``base`` is the
        folder that relative DBC paths start from."""
        where = f"{where}[inputs] "
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}must be a table, not {type(table).__name__}")
        for key in table:
            if key not in _CORNERS:
                raise ConfigError(f"{where}unknown key {key!r} (known keys: {', '.join(_CORNERS)})")
        pairs = [_corner(table, corner, where, base) for corner in _CORNERS]
        b, a = [p[0] for p in pairs], [p[1] for p in pairs]
        inputs = cls((b[0], b[1], b[2], b[3]), (a[0], a[1], a[2], a[3]))
        inputs._check_distinct(where)
        return inputs

    def _check_distinct(self, where: str) -> None:
        seen: dict[tuple[str, str, str, str | None], str] = {}
        for corner, kind, sig in self.signals:
            key = (sig.dbc_path, sig.message, sig.signal, sig.channel)
            name = f"{_CORNERS[corner]}.{kind}"
            if key in seen:
                raise ConfigError(
                    f"{where}{name} reads the same signal {sig.message}.{sig.signal} as "
                    f"{seen[key]}: each acceleration needs its own"
                )
            seen[key] = name

    @property
    def signals(self) -> list[tuple[int, str, InputSignal]]:
        """``(corner, kind, signal)`` for the eight accelerations, corner by corner."""
        return [
            (c, kind, (self.body if kind == "body" else self.axle)[c])
            for c in range(len(_CORNERS))
            for kind in KINDS
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            name: {"body": self.body[c].to_dict(), "axle": self.axle[c].to_dict()}
            for c, name in enumerate(_CORNERS)
        }

    def toml_lines(self, value: Any) -> list[str]:
        """The ``[inputs]`` table as TOML lines, one inline table per acceleration;
        ``value`` formats one TOML value."""
        lines = ["", "[inputs]"]
        for corner, table in self.to_dict().items():
            for kind, sig in table.items():
                items = ", ".join(f"{k} = {value(v)}" for k, v in sig.items())
                lines.append(f"{corner}.{kind} = {{ {items} }}")
        return lines


def _corner(
    table: Mapping[str, Any], corner: str, where: str, base: Path | None
) -> tuple[InputSignal, InputSignal]:
    """One corner's ``{ body = ..., axle = ... }``."""
    if corner not in table:
        raise ConfigError(f"{where}missing corner {corner!r} (need {', '.join(_CORNERS)})")
    sub = table[corner]
    if not isinstance(sub, Mapping):
        raise ConfigError(f"{where}{corner} must be a table, not {type(sub).__name__}")
    for key in sub:
        if key not in KINDS:
            raise ConfigError(
                f"{where}{corner}: unknown key {key!r} (known keys: {', '.join(KINDS)})"
            )
    for kind in KINDS:
        if kind not in sub:
            raise ConfigError(f"{where}{corner}: missing key {kind!r}")
    body, axle = (InputSignal.from_dict(sub[k], f"{where}{corner}.{k}: ", base) for k in KINDS)
    return body, axle


def _finite(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}{key} {value!r} must be a finite number")
    return float(value)


__all__ = ["KINDS", "InputSignal", "VehicleInputs"]
