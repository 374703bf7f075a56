"""The ICD v1 database: ``dbc/can_mass.dbc`` loaded once, strictly, and its constants.

The DBC is the contract (docs/icd.md describes it); this module only names what
the rest of the package needs from it. The enums below mirror the DBC's value
tables, and a test holds them equal.
"""

from __future__ import annotations

import enum
import functools
from pathlib import Path
from typing import TYPE_CHECKING

from can_mass.errors import WireError

if TYPE_CHECKING:
    from cantools.database.can import Database, Message

#: The DBC inside the package (a symlink to the repository's ``dbc/can_mass.dbc``
#: in a checkout, a copy of it when installed).
DBC_PATH: Path = Path(__file__).with_name("can_mass.dbc")

#: Corner order of every per-corner array and message: FL = 0, FR = 1, RL = 2, RR = 3.
CORNERS: tuple[str, str, str, str] = ("FL", "FR", "RL", "RR")

SUSP_ACCEL_IDS: tuple[int, int, int, int] = (0x110, 0x111, 0x112, 0x113)
MASS_EST_IDS: tuple[int, int, int, int] = (0x300, 0x301, 0x302, 0x303)
DAMPER_EST_ID = 0x304
VEHICLE_MASS_ID = 0x310
ESTIMATOR_DIAG_ID = 0x320
ESTIMATOR_CMD_ID = 0x0F0
ESTIMATOR_CMD_ACK_ID = 0x0F1  # ICD v1.3
ESTIMATE_AUTH_ID = 0x31F  # ICD v1.3: the last frame of a signed cycle
# ICD v1.3: the vehicle estimator's centre of gravity, axle loads and inertias.
VEHICLE_CG_ID = 0x311
AXLE_LOAD_ID = 0x312
VEHICLE_INERTIA_ID = 0x313

SUSP_ACCEL_NAMES: tuple[str, ...] = tuple(f"SuspAccel_{c}" for c in CORNERS)
MASS_EST_NAMES: tuple[str, ...] = tuple(f"MassEst_{c}" for c in CORNERS)
DAMPER_EST_NAME = "DamperEst"
VEHICLE_MASS_NAME = "VehicleMass"
ESTIMATOR_DIAG_NAME = "EstimatorDiag"
ESTIMATOR_CMD_NAME = "EstimatorCmd"
ESTIMATOR_CMD_ACK_NAME = "EstimatorCmdAck"
ESTIMATE_AUTH_NAME = "EstimateAuth"
VEHICLE_CG_NAME = "VehicleCg"
AXLE_LOAD_NAME = "AxleLoad"
VEHICLE_INERTIA_NAME = "VehicleInertia"
#: The messages only the vehicle estimator sends (ICD v1.3), by name and ID.
BODY_MESSAGE_IDS: dict[str, int] = {
    VEHICLE_CG_NAME: VEHICLE_CG_ID,
    AXLE_LOAD_NAME: AXLE_LOAD_ID,
    VEHICLE_INERTIA_NAME: VEHICLE_INERTIA_ID,
}

#: Every message of the ICD (v1.3) by name, in frame-ID order.
MESSAGE_IDS: dict[str, int] = {
    ESTIMATOR_CMD_NAME: ESTIMATOR_CMD_ID,
    ESTIMATOR_CMD_ACK_NAME: ESTIMATOR_CMD_ACK_ID,
    **dict(zip(SUSP_ACCEL_NAMES, SUSP_ACCEL_IDS, strict=True)),
    **dict(zip(MASS_EST_NAMES, MASS_EST_IDS, strict=True)),
    DAMPER_EST_NAME: DAMPER_EST_ID,
    VEHICLE_MASS_NAME: VEHICLE_MASS_ID,
    **BODY_MESSAGE_IDS,
    ESTIMATE_AUTH_NAME: ESTIMATE_AUTH_ID,
    ESTIMATOR_DIAG_NAME: ESTIMATOR_DIAG_ID,
}

#: Every frame is 8 bytes (classic CAN).
FRAME_LENGTH = 8
#: Names of the two E2E signals present in every message.
E2E_SIGNALS: tuple[str, str] = ("CRC", "Counter")
#: Raw value of a 16-bit value signal meaning "not available" (since ICD v1.3 a value signal
#: of any width says it with all ones: :func:`not_available_raw`).
NOT_AVAILABLE_RAW = 0xFFFF
#: Choice name the DBC gives that raw value.
NOT_AVAILABLE_NAME = "NOT_AVAILABLE"

#: Sample period of the SuspAccel frames [s]; estimator time is SampleIndex * SAMPLE_PERIOD_S.
SAMPLE_PERIOD_S = 0.005
#: SampleIndex is a uint16 and wraps at this value.
SAMPLE_INDEX_MODULUS = 1 << 16

#: EstimatorDiag pages (its multiplexer DiagPage) and the counters each carries; every
#: estimator sends all of them.
DIAG_PAGES: tuple[tuple[str, ...], ...] = (
    ("RxFrames", "LostFrames"),
    ("CrcErrors", "Timeouts"),
    ("RejectedCmds", "Overruns"),
    ("RepeatedFrames", "WrongDlc"),
    ("OutOfRange", "StatusNotOk"),
    ("Implausible", "SecondSender"),  # ICD v1.2
    ("StuckSensor", "SensorInconsistent"),  # ICD v1.3 (the second: the vehicle estimator)
    ("ModelMisfit",),  # ICD v1.4 (the vehicle estimator's residual-misfit test)
)
#: Every EstimatorDiag counter, page by page.
DIAG_COUNTERS: tuple[str, ...] = tuple(name for page in DIAG_PAGES for name in page)
#: EstimatorDiag counters are cumulative and wrap modulo this value (24 bits).
DIAG_COUNTER_MODULUS = 1 << 24


class SensorStatus(enum.IntEnum):
    """``SensorStatus`` of SuspAccel_* (DBC value table ``SensorStatus``)."""

    OK = 0
    SATURATED = 1
    FAULT = 2
    NOT_AVAILABLE = 15


class EstStatus(enum.IntEnum):
    """``EstStatus`` of MassEst_* and VehicleMass (DBC value table ``EstStatus``)."""

    INIT = 0
    CONVERGING = 1
    CONVERGED = 2
    HOLD = 3
    DEGRADED = 4
    FAULT = 5


class Command(enum.IntEnum):
    """``Command`` of EstimatorCmd (DBC value table ``Command``); 0 is not a command."""

    RESET = 1
    HOLD = 2
    RESUME = 3


def not_available_raw(length: int, choices: object) -> int | None:
    """The raw value that says "not available" in a value signal, or None if it has none.

    A value signal of ``length`` bits whose value table names its all-ones raw value
    ``NOT_AVAILABLE`` (0xFFFF for the 16-bit signals of v1; 0x3FFF for a 14-bit one of
    v1.3) decodes that raw value to "not available". ``choices`` is cantools'
    ``Signal.choices`` (a mapping, or None).
    """
    raw = (1 << length) - 1
    table = dict(choices) if isinstance(choices, dict) else {}
    return raw if str(table.get(raw, "")) == NOT_AVAILABLE_NAME and len(table) == 1 else None


def corner_mask(corners: str | tuple[str, ...] | list[str]) -> int:
    """Bit mask of corners (bit 0 FL ... bit 3 RR) as carried by CornerMask signals.

    Raises
    ------
    WireError
        On a name that is not one of :data:`CORNERS`.
    """
    names = [corners] if isinstance(corners, str) else list(corners)
    mask = 0
    for name in names:
        if name not in CORNERS:
            raise WireError(f'corner "{name}" is not one of {", ".join(CORNERS)}')
        mask |= 1 << CORNERS.index(name)
    return mask


@functools.cache
def load_database(path: str | None = None) -> Database:
    """Load the ICD v1 DBC once, strictly (overlapping or oversized signals are errors).

    Parameters
    ----------
    path
        Another DBC file to load instead of the packaged one (for tests of the loader).

    Returns
    -------
    cantools.database.can.Database
        Cached: every call with the same ``path`` returns the same object.

    Raises
    ------
    WireError
        If the file is missing or does not parse strictly; the message names the path.
    """
    return load_strictly(Path(path) if path is not None else DBC_PATH)


def load_strictly(file: Path) -> Database:
    """Load any DBC strictly, uncached (:func:`load_database`; a vehicle's own DBC).

    Raises
    ------
    WireError
        If the file is missing or does not parse strictly; the message names the path.
    """
    import cantools  # noqa: PLC0415  (imported here: the CLI's --help must not pay for it)

    try:
        db = cantools.database.load_file(str(file), strict=True)
    except FileNotFoundError as err:
        raise WireError(f"DBC file {file} not found") from err
    except Exception as err:  # cantools raises many kinds (ParseError, UnsupportedDatabaseFormat)
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise WireError(f"DBC file {file} does not load strictly: {first}") from err
    if not isinstance(db, cantools.database.can.Database):
        raise WireError(f"DBC file {file} is not a CAN database")
    return db


def message(name: str) -> Message:
    """The cantools message ``name`` of ICD v1.

    Raises
    ------
    WireError
        If the DBC has no message of that name.
    """
    try:
        return load_database().get_message_by_name(name)
    except KeyError:
        raise WireError(
            f'message "{name}" is not in ICD v1 (known: {", ".join(MESSAGE_IDS)})'
        ) from None


def cycle_time_s(name: str) -> float | None:
    """The message's GenMsgCycleTime in seconds; None for an event message (EstimatorCmd).

    Raises
    ------
    WireError
        If the DBC has no message of that name.
    """
    # cantools maps GenMsgCycleTime 0 to cycle_time None, as wanted for events.
    ms = message(name).cycle_time
    return ms / 1000.0 if ms else None


def signal_range(name: str, signal: str) -> tuple[float, float]:
    """Physical ``[minimum, maximum]`` of a signal as the DBC states it (encoder bounds).

    Raises
    ------
    WireError
        If the message or the signal does not exist.
    """
    msg = message(name)
    try:
        sig = msg.get_signal_by_name(signal)
    except KeyError:
        raise WireError(f'signal "{signal}" is not in message "{name}"') from None
    if sig.minimum is None or sig.maximum is None:
        raise WireError(f'signal "{signal}" of message "{name}" has no [min, max] in the DBC')
    return float(sig.minimum), float(sig.maximum)
