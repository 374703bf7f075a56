"""The wire format: DBC (ICD v1), E2E codec, frame checking, bus opening, logs.

Modules: :mod:`~can_mass.wire.dbc` (the database and its constants),
:mod:`~can_mass.wire.e2e` (CRC and counter), :mod:`~can_mass.wire.codec`
(:class:`Encoder`, :class:`FrameChecker`), :mod:`~can_mass.wire.bus` (opening
buses, the loopback remote server), :mod:`~can_mass.wire.logs` (log files).
"""

from can_mass.wire.codec import CheckResult, Encoder, FrameChecker, FrameClass, FrameStats
from can_mass.wire.dbc import (
    CORNERS,
    Command,
    EstStatus,
    SensorStatus,
    load_database,
)

__all__ = [
    "CORNERS",
    "CheckResult",
    "Command",
    "Encoder",
    "EstStatus",
    "FrameChecker",
    "FrameClass",
    "FrameStats",
    "SensorStatus",
    "load_database",
]
