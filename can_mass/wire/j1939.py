"""The J1939 weight messages: ``dbc/j1939_weight.dbc``, their IDs, encoding and decoding.

Two parameter groups of SAE J1939-71 (layouts as the J1939 Digital Annex gives them;
docs/icd.md, "J1939 weight messages", cites the SPNs):

* PGN 65258 (0xFEEA) Vehicle Weight (VW), one frame per axle: SPN 928 Axle Location,
  SPN 582 Axle Weight (0.5 kg/bit), SPN 180 Trailer Weight and SPN 181 Cargo Weight
  (2 kg/bit, which can-mass does not measure and sends as not available);
* PGN 65136 (0xFE70) Combination Vehicle Weight (CVW): SPN 1585 Powered Vehicle Weight
  and SPN 1760 Gross Combination Vehicle Weight (10 kg/bit).

Both: 29-bit IDs, default priority 6, broadcast (PDU2), rate "On request", so a
receiver may ask for them with a PGN 59904 Request (J1939-21), which
:func:`requested_pgn` recognises. Bytes no parameter uses are sent as 0xFF.

A parameter's raw value says more than a number (J1939-71's ranges for a 2-byte
parameter): 0x0000..0xFAFF valid, 0xFE00..0xFEFF "error indicator", 0xFF00..0xFFFF
"not available". :class:`Indicator` names the two; the encoder sends 0xFE00 and 0xFFFF.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import can

from can_mass.errors import ConfigError, WireError
from can_mass.wire.dbc import load_database

if TYPE_CHECKING:
    from cantools.database.can import Database, Message

#: The J1939 DBC inside the package (a symlink to ``dbc/j1939_weight.dbc`` in a checkout).
J1939_DBC_PATH: Path = Path(__file__).with_name("j1939_weight.dbc")

PGN_VEHICLE_WEIGHT = 65258  # 0xFEEA, VW
PGN_COMBINATION_VEHICLE_WEIGHT = 65136  # 0xFE70, CVW
PGN_REQUEST = 59904  # 0xEA00, RQST (J1939-21)
VW_NAME = "VW"
CVW_NAME = "CVW"
#: Message name of each PGN can-mass sends.
MESSAGE_OF_PGN: dict[int, str] = {
    PGN_VEHICLE_WEIGHT: VW_NAME,
    PGN_COMBINATION_VEHICLE_WEIGHT: CVW_NAME,
}

#: J1939-71's default priority of VW and CVW.
DEFAULT_PRIORITY = 6
#: 252, "Reserved for Experimental Use" in J1939's preferred-address table: it is no
#: production ECU's address, so a rig or a trial fit collides with nothing. On a vehicle
#: network pick an address that is free there (can-mass does no address claiming).
DEFAULT_SOURCE_ADDRESS = 0xFC
GLOBAL_ADDRESS = 0xFF
NULL_ADDRESS = 0xFE

#: SPN 928 Axle Location of each axle: the high nibble counts axles front to back from 0,
#: the low nibble (the position left to right) is 0xF, the whole axle.
FRONT_AXLE = 0x0F
REAR_AXLE = 0x1F
AXLE_NAMES: dict[int, str] = {FRONT_AXLE: "FRONT_AXLE", REAR_AXLE: "REAR_AXLE"}

#: Mask of the PGN and source address in a 29-bit ID (priority and reserved bits out).
PGN_SA_MASK = 0x03FF_FFFF
#: Mask of a PDU1 (destination-specific) PGN and its destination in a 29-bit ID.
PDU1_PF_DA_MASK = 0x03FF_FF00

_RAW_ERROR = 0xFE00
_RAW_NOT_AVAILABLE = 0xFFFF
_RAW_MAX_VALID = 0xFAFF


class Indicator(enum.Enum):
    """A parameter that carries no value: why (J1939-71's reserved raw ranges)."""

    NOT_AVAILABLE = "NOT_AVAILABLE"
    ERROR = "ERROR"


#: A weight to send or received: kilograms, or the reason there is none.
Weight = float | Indicator


def frame_id(pgn: int, source_address: int, priority: int = DEFAULT_PRIORITY) -> int:
    """The 29-bit ID of a PDU2 (broadcast) parameter group from ``source_address``."""
    return (priority & 0x7) << 26 | (pgn & 0x3FFFF) << 8 | (source_address & 0xFF)


def pgn_of(arbitration_id: int) -> int:
    """The PGN of a 29-bit ID (for PDU1 groups without the destination byte)."""
    pgn = (arbitration_id >> 8) & 0x3FFFF
    return pgn & 0x3FF00 if (pgn >> 8) & 0xFF < 0xF0 else pgn


def check_source_address(address: int) -> int:
    """``address`` if a node may send from it (0..253); ConfigError naming the bound."""
    if not 0 <= address <= 0xFD:
        raise ConfigError(
            f"J1939 source address {address} is not in [0, 253] (254 is the null address, "
            "255 the global one)"
        )
    return address


def load_j1939_database() -> Database:
    """``dbc/j1939_weight.dbc``, loaded once, strictly (WireError if it does not load)."""
    return load_database(str(J1939_DBC_PATH))


def _message(name: str) -> Message:
    return load_j1939_database().get_message_by_name(name)


def resolution(name: str, signal: str) -> float:
    """The scale of a signal [kg/bit], for rounding a value as the wire does."""
    return float(_message(name).get_signal_by_name(signal).scale)


def maximum(name: str, signal: str) -> float:
    """The largest value [kg] a weight signal carries (the DBC's maximum)."""
    sig = _message(name).get_signal_by_name(signal)
    if sig.maximum is None:
        raise WireError(f'signal "{signal}" of message "{name}" has no maximum in the DBC')
    return float(sig.maximum)


def _raw(value: Weight, scale: float, limit: float) -> int:
    if value is Indicator.NOT_AVAILABLE:
        return _RAW_NOT_AVAILABLE
    if value is Indicator.ERROR:
        return _RAW_ERROR
    assert isinstance(value, float | int)
    if not (math.isfinite(value) and 0.0 <= value <= limit):
        raise WireError(f"weight {value:g} kg outside [0, {limit:g}] kg")
    return round(value / scale)


class J1939Encoder:
    """VW and CVW frames from ``source_address`` (see the module docstring).

    Values are rounded to the signal's resolution; a value outside the DBC's range is a
    :class:`WireError` (the daemon's configuration keeps every sum inside it).
    """

    def __init__(
        self, source_address: int = DEFAULT_SOURCE_ADDRESS, priority: int = DEFAULT_PRIORITY
    ) -> None:
        self.source_address = check_source_address(source_address)
        self.priority = priority
        self._vw = _message(VW_NAME)
        self._cvw = _message(CVW_NAME)

    def _frame(self, msg: Message, raw: dict[str, int], timestamp: float) -> can.Message:
        data = msg.encode(raw, scaling=False, padding=True, strict=True)
        return can.Message(
            timestamp=timestamp,
            arbitration_id=frame_id(
                (msg.frame_id >> 8) & 0x3FFFF, self.source_address, self.priority
            ),
            is_extended_id=True,
            is_rx=False,
            data=data,
        )

    def vehicle_weight(self, axle: int, weight: Weight, timestamp: float = 0.0) -> can.Message:
        """PGN 65258 for one axle (:data:`FRONT_AXLE`, :data:`REAR_AXLE`)."""
        if axle not in AXLE_NAMES:
            raise WireError(f"axle location 0x{axle:02X} is not one can-mass sends")
        scale = self._vw.get_signal_by_name("AxleWeight").scale
        raw = {
            "AxleLocation": axle,
            "AxleWeight": _raw(weight, scale, maximum(VW_NAME, "AxleWeight")),
            "TrailerWeight": _RAW_NOT_AVAILABLE,
            "CargoWeight": _RAW_NOT_AVAILABLE,
        }
        return self._frame(self._vw, raw, timestamp)

    def combination_weight(
        self, powered: Weight, gross: Weight, timestamp: float = 0.0
    ) -> can.Message:
        """PGN 65136: the powered vehicle's weight and the gross combination weight."""
        scale = self._cvw.get_signal_by_name("PoweredVehicleWeight").scale
        limit = maximum(CVW_NAME, "PoweredVehicleWeight")
        raw = {
            "PoweredVehicleWeight": _raw(powered, scale, limit),
            "GrossCombinationVehicleWeight": _raw(gross, scale, limit),
        }
        return self._frame(self._cvw, raw, timestamp)


@dataclass(frozen=True)
class J1939Record:
    """One decoded VW or CVW frame: its message name, sender, and values.

    ``values`` maps signal names to kilograms, to an :class:`Indicator`, or (for
    ``AxleLocation``) to the location byte.
    """

    name: str
    source_address: int
    values: dict[str, float | int | Indicator]


class J1939Decoder:
    """Decode VW and CVW frames (through cantools, from the DBC); others are not taken.

    Parameters
    ----------
    source_address : int or None
        The sender whose frames are taken (default :data:`DEFAULT_SOURCE_ADDRESS`);
        None: any sender.

    A VW/CVW frame from that sender whose length is not 8 is counted in
    :attr:`rejected` and dropped, never raised.
    """

    def __init__(self, source_address: int | None = DEFAULT_SOURCE_ADDRESS) -> None:
        self.source_address = source_address
        self._messages = {pgn: _message(name) for pgn, name in MESSAGE_OF_PGN.items()}
        self.accepted = 0
        self.rejected = 0

    def decode(self, msg: can.Message) -> J1939Record | None:
        """The record of ``msg`` if it is a VW/CVW frame of the sender; else None."""
        if not msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return None
        sender = msg.arbitration_id & 0xFF
        if self.source_address is not None and sender != self.source_address:
            return None
        spec = self._messages.get(pgn_of(msg.arbitration_id))
        if spec is None:
            return None
        if len(msg.data) != 8:
            self.rejected += 1
            return None
        raw = spec.decode(bytes(msg.data), decode_choices=False, scaling=False)
        assert isinstance(raw, dict)  # VW and CVW are plain messages
        values: dict[str, float | int | Indicator] = {}
        for sig in spec.signals:
            value = raw[sig.name]
            assert isinstance(value, int)  # scaling=False: the raw integer
            values[sig.name] = value if sig.length == 8 else _physical(value, sig.scale)
        self.accepted += 1
        return J1939Record(spec.name, sender, values)


def _physical(raw: int, scale: float) -> float | Indicator:
    if raw <= _RAW_MAX_VALID:
        return raw * float(scale)
    return Indicator.ERROR if raw >> 8 == 0xFE else Indicator.NOT_AVAILABLE


def request_frame(pgn: int, destination: int, source_address: int) -> can.Message:
    """A PGN 59904 Request for ``pgn`` to ``destination`` (255: every node)."""
    return can.Message(
        arbitration_id=frame_id(PGN_REQUEST | destination, source_address),
        is_extended_id=True,
        is_rx=False,
        data=pgn.to_bytes(3, "little"),
    )


def requested_pgn(msg: can.Message, own_address: int) -> int | None:
    """The PGN ``msg`` requests from ``own_address`` (or from every node); else None."""
    fid = msg.arbitration_id
    if not msg.is_extended_id or (fid >> 16) & 0xFF != PGN_REQUEST >> 8 or len(msg.data) < 3:
        return None
    if (fid >> 8) & 0xFF not in (own_address, GLOBAL_ADDRESS):
        return None
    return int.from_bytes(bytes(msg.data[:3]), "little")


def request_filters(own_address: int) -> list[dict[str, int | bool]]:
    """python-can filters for the Requests addressed to ``own_address`` or to all."""
    return [
        {
            "can_id": frame_id(PGN_REQUEST | destination, 0),
            "can_mask": PDU1_PF_DA_MASK,
            "extended": True,
        }
        for destination in (own_address, GLOBAL_ADDRESS)
    ]


def weight_filters(source_address: int) -> list[dict[str, int | bool]]:
    """python-can filters for VW and CVW from ``source_address``, at any priority."""
    return [
        {"can_id": frame_id(pgn, source_address), "can_mask": PGN_SA_MASK, "extended": True}
        for pgn in MESSAGE_OF_PGN
    ]


__all__ = [
    "AXLE_NAMES",
    "DEFAULT_PRIORITY",
    "DEFAULT_SOURCE_ADDRESS",
    "FRONT_AXLE",
    "J1939_DBC_PATH",
    "PGN_COMBINATION_VEHICLE_WEIGHT",
    "PGN_REQUEST",
    "PGN_VEHICLE_WEIGHT",
    "REAR_AXLE",
    "Indicator",
    "J1939Decoder",
    "J1939Encoder",
    "J1939Record",
    "Weight",
    "check_source_address",
    "frame_id",
    "load_j1939_database",
    "maximum",
    "pgn_of",
    "request_filters",
    "request_frame",
    "requested_pgn",
    "resolution",
    "weight_filters",
]
