"""A vehicle's own accelerometer frames: decoded and checked with the vehicle's DBC.

The profile's ``[inputs]`` (:class:`~can_mass.vehicles.inputs.VehicleInputs`) names, for
each corner's body and axle acceleration, a signal of a message of a vehicle DBC.
:class:`VehicleSignalChecker` takes those messages off the bus or a log, checks each frame
by what the vehicle's DBC itself declares, and hands back the accelerations in m/s^2;
:class:`VehicleFrameEncoder` writes such frames (``can-mass simulate --vehicle``, tests).

What is checked, in this order (the first that fails classifies the frame, as
:class:`~can_mass.wire.codec.FrameChecker` does for ours; bad frames are counted, never
raised)::

    (not taken)    another ID, another channel, a remote or error frame: ``check`` -> None
    wrong_dlc      a length other than the DBC message's
    crc_error      the checksum signal does not match (if the DBC declares one, below)
    out_of_range   cantools cannot decode the payload
    repeated       the rolling counter equals the previous frame's (if declared)
    (counter)      a jump of the counter is measured as frames lost
    out_of_range   an input signal outside its DBC [minimum, maximum]
    counter_jump   accepted, ``lost`` frames missing before it
    ok             accepted

E2E in a DBC. The DBC format has no standard for a checksum or a counter, and cantools
exposes only what a DBC declares as attributes, so the vehicle DBC declares them as message
attributes (the example ``can_mass/vehicles/examples/truck.dbc`` does)::

    BA_DEF_ BO_ "E2E_CounterSignal" STRING ;      the rolling counter's signal name
    BA_DEF_ BO_ "E2E_ChecksumSignal" STRING ;     the checksum's (one byte-aligned byte)
    BA_DEF_ BO_ "E2E_ChecksumType" ENUM "NONE","CRC8_SAE_J1850","XOR8";

``CRC8_SAE_J1850`` (poly 0x1D, init 0xFF, xorout 0xFF, as the ICD's) and ``XOR8`` run over
the frame's bytes in order, the checksum's own byte left out. The counter counts 0 to its
DBC maximum (else ``2**length - 1``) and wraps. A message without these attributes is
checked for length, decoding and ranges only. ``GenMsgCycleTime`` gives the period after
which a silent message's counter history is forgotten (as the node does for SuspAccel).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import can
import numpy as np
from numpy.typing import NDArray

from can_mass.errors import ConfigError, WireError
from can_mass.vehicles.inputs import KINDS, InputSignal, VehicleInputs
from can_mass.wire.codec import FrameClass, FrameStats
from can_mass.wire.dbc import load_strictly
from can_mass.wire.e2e import crc8_sae_j1850

if TYPE_CHECKING:
    from cantools.database.can import Database, Message, Signal

#: The checksum algorithms a vehicle DBC may name in ``E2E_ChecksumType``.
CHECKSUM_TYPES = ("NONE", "CRC8_SAE_J1850", "XOR8")
#: Silence [s] after which a message without GenMsgCycleTime starts a new counter sequence.
DEFAULT_RESET_S = 0.5


def load_vehicle_dbc(path: str) -> Database:
    """A vehicle DBC, loaded strictly (ConfigError naming the file if it does not); once
    per version of the file (its modification time and size)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(f"vehicle DBC {path!r} does not exist") from None
    except OSError as err:
        raise ConfigError(f"vehicle DBC {path!r} cannot be read: {err}") from err
    return _load_dbc(path, st.st_mtime_ns, st.st_size)


@functools.cache
def _load_dbc(path: str, mtime_ns: int, size: int) -> Database:
    try:
        return load_strictly(Path(path))
    except WireError as err:  # a person's profile names it: a configuration error
        raise ConfigError(f"vehicle {err}") from err


def _attribute(msg: Message, name: str) -> Any:
    """A DBC message attribute's value (an ENUM's as its choice name), or None."""
    attributes = msg.dbc.attributes if msg.dbc is not None else {}
    attr = attributes.get(name)
    if attr is None:
        return None
    value = attr.value
    choices = getattr(attr.definition, "choices", None)
    if choices and isinstance(value, int) and 0 <= value < len(choices):
        return choices[value]
    return value


@dataclass(frozen=True)
class E2ESpec:
    """What a message's DBC attributes declare: its counter and its checksum."""

    counter: Signal | None = None
    counter_modulus: int = 0
    checksum: Signal | None = None
    checksum_type: str = "NONE"
    checksum_byte: int = -1

    @classmethod
    def of(cls, msg: Message, where: str) -> E2ESpec:
        """Read the E2E attributes (ConfigError where they name what is not there)."""
        names = {s.name: s for s in msg.signals}
        counter = checksum = None
        modulus, byte = 0, -1
        counter_name = _attribute(msg, "E2E_CounterSignal")
        if counter_name:
            counter = names.get(str(counter_name))
            if counter is None:
                raise ConfigError(
                    f"{where}E2E_CounterSignal {counter_name!r} is not a signal of {msg.name}"
                )
            top = counter.maximum
            modulus = int(top) + 1 if top is not None else 1 << counter.length
        kind = str(_attribute(msg, "E2E_ChecksumType") or "NONE")
        if kind not in CHECKSUM_TYPES:
            raise ConfigError(
                f"{where}E2E_ChecksumType {kind!r} of {msg.name} is not one of "
                f"{', '.join(CHECKSUM_TYPES)}"
            )
        checksum_name = _attribute(msg, "E2E_ChecksumSignal")
        if kind != "NONE":
            checksum = names.get(str(checksum_name))
            if checksum is None:
                raise ConfigError(
                    f"{where}E2E_ChecksumSignal {checksum_name!r} is not a signal of {msg.name}"
                )
            aligned = checksum.start % 8 == (7 if checksum.byte_order == "big_endian" else 0)
            if checksum.length != 8 or not aligned:
                raise ConfigError(
                    f"{where}checksum {checksum.name} of {msg.name} must be one whole byte "
                    f"(it is {checksum.length} bits from bit {checksum.start})"
                )
            byte = checksum.start // 8
        return cls(counter, modulus, checksum, kind, byte)

    def checksum_of(self, data: bytes | bytearray) -> int:
        """The checksum of a payload (its own byte left out)."""
        rest = bytes(data[: self.checksum_byte]) + bytes(data[self.checksum_byte + 1 :])
        if self.checksum_type == "CRC8_SAE_J1850":
            return crc8_sae_j1850(rest)
        value = 0
        for b in rest:
            value ^= b
        return value


class _Read(NamedTuple):
    corner: int
    kind: int  # index in KINDS: 0 body, 1 axle
    spec: InputSignal
    signal: Signal


@dataclass
class _Route:
    """One input message of one channel: what to check and read, and its counter state."""

    message: Message
    channel: str | None
    e2e: E2ESpec
    reads: list[_Read]
    reset_after_s: float
    stats: FrameStats = field(default_factory=FrameStats)
    last_counter: int | None = None
    rejected: int = 0  # frames rejected before their counter was read, since last_counter
    last_seen: float | None = None


class VehicleReading(NamedTuple):
    """One checked vehicle frame.

    Attributes
    ----------
    frame_class : FrameClass
    timestamp : float
        The frame's timestamp [s] (the log's, or the receiving interface's).
    values : tuple of (corner, kind, m/s^2), or None
        The accelerations it carries (``kind`` 0 body, 1 axle), for accepted frames only.
    lost : int
        Frames of this message that never arrived before this one (counter jump).
    """

    frame_class: FrameClass
    timestamp: float
    values: tuple[tuple[int, int, float], ...] | None
    lost: int = 0


def _routes(inputs: VehicleInputs) -> dict[tuple[int, bool], list[_Route]]:
    """The input messages by (frame ID, extended), each with the signals read from it."""
    out: dict[tuple[int, bool], list[_Route]] = {}
    by_name: dict[tuple[str, str, str | None], _Route] = {}
    for corner, kind, spec in inputs.signals:
        where = f"[inputs] {('FL', 'FR', 'RL', 'RR')[corner]}.{kind}: "
        db = load_vehicle_dbc(spec.dbc_path or spec.dbc)
        try:
            msg = db.get_message_by_name(spec.message)
        except KeyError:
            raise ConfigError(f"{where}message {spec.message!r} is not in {spec.dbc!r}") from None
        try:
            sig = msg.get_signal_by_name(spec.signal)
        except KeyError:
            raise ConfigError(
                f"{where}signal {spec.signal!r} is not in message {spec.message!r}"
            ) from None
        key = (spec.dbc_path, spec.message, spec.channel)
        route = by_name.get(key)
        if route is None:
            cycle = msg.cycle_time
            modulus_period = (cycle or 0) / 1000.0
            e2e = E2ESpec.of(msg, where)
            reset = (
                (e2e.counter_modulus - 0.5) * modulus_period
                if e2e.counter is not None and modulus_period > 0
                else DEFAULT_RESET_S
            )
            route = _Route(msg, spec.channel, e2e, [], reset)
            by_name[key] = route
            routes = out.setdefault((msg.frame_id, bool(msg.is_extended_frame)), [])
            if any(r.channel == spec.channel for r in routes):
                raise ConfigError(
                    f"{where}message {spec.message!r} has the frame ID of another input message"
                )
            routes.append(route)
        route.reads.append(_Read(corner, KINDS.index(kind), spec, sig))
    return out


class VehicleSignalChecker:
    """Check and decode the input messages of a vehicle (see the module docstring).

    Parameters
    ----------
    inputs : VehicleInputs
        The profile's ``[inputs]``; every DBC it names is loaded here (ConfigError if a
        file, message or signal is missing, or the E2E attributes name what is not there).

    Notes
    -----
    Pure: no clock, no I/O after construction; time is each frame's timestamp.
    """

    def __init__(self, inputs: VehicleInputs) -> None:
        self.inputs = inputs
        self._routes = _routes(inputs)
        self.total = FrameStats()

    @property
    def frame_ids(self) -> list[tuple[int, bool]]:
        """``(frame ID, extended)`` of every input message (for the bus's filters)."""
        return list(self._routes)

    @property
    def accepted(self) -> int:
        return self.total.accepted

    def cycle_times_s(self) -> list[float | None]:
        """The DBC's GenMsgCycleTime of each input message [s] (None where not given)."""
        return [
            (r.message.cycle_time / 1000.0) if r.message.cycle_time else None
            for routes in self._routes.values()
            for r in routes
        ]

    def _route(self, msg: can.Message) -> _Route | None:
        routes = self._routes.get((msg.arbitration_id, bool(msg.is_extended_id)))
        if not routes or msg.is_remote_frame or msg.is_error_frame:
            return None
        channel = None if msg.channel is None else str(msg.channel)
        for route in routes:
            if route.channel is None or route.channel == channel:
                return route
        return None

    def check(self, msg: can.Message) -> VehicleReading | None:
        """Classify, count and decode one frame; None if it is no input frame. Never raises."""
        route = self._route(msg)
        if route is None:
            return None
        t = float(msg.timestamp)
        if route.last_seen is not None and t - route.last_seen > route.reset_after_s:
            route.last_counter, route.rejected = None, 0
        route.last_seen = t
        reading = self._classify(route, bytes(msg.data), t)
        route.stats.counts[reading.frame_class] += 1
        self.total.counts[reading.frame_class] += 1
        route.stats.lost += reading.lost
        self.total.lost += reading.lost
        return reading

    def _classify(self, route: _Route, data: bytes, t: float) -> VehicleReading:
        msg, e2e = route.message, route.e2e
        if len(data) != msg.length:
            route.rejected += 1
            return VehicleReading(FrameClass.WRONG_DLC, t, None)
        if e2e.checksum is not None and data[e2e.checksum_byte] != e2e.checksum_of(data):
            route.rejected += 1
            return VehicleReading(FrameClass.CRC_ERROR, t, None)
        try:
            decoded: dict[str, Any] = msg.decode(data, decode_choices=False)  # type: ignore[assignment]
        except Exception:  # noqa: BLE001  (cantools raises several kinds on a bad payload)
            route.rejected += 1
            return VehicleReading(FrameClass.OUT_OF_RANGE, t, None)
        lost = 0
        if e2e.counter is not None:
            counter = int(decoded[e2e.counter.name])
            last = route.last_counter
            if last is not None and counter == last:
                return VehicleReading(FrameClass.REPEATED, t, None)
            if last is not None:
                gap = (counter - last - 1) % e2e.counter_modulus
                lost = max(gap - route.rejected, 0)
            route.last_counter, route.rejected = counter, 0
        values = []
        for read in route.reads:
            value = float(decoded[read.signal.name])
            lo, hi = read.signal.minimum, read.signal.maximum
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                return VehicleReading(FrameClass.OUT_OF_RANGE, t, None, lost)
            values.append((read.corner, read.kind, read.spec.to_m_s2(value)))
        frame_class = FrameClass.COUNTER_JUMP if lost else FrameClass.OK
        return VehicleReading(frame_class, t, tuple(values), lost)


class VehicleFrameEncoder:
    """Frames of the vehicle's input messages from the four corners' accelerations.

    Each message gets its input signals from the accelerations (through
    :meth:`~can_mass.vehicles.inputs.InputSignal.from_m_s2`, clipped to the DBC's range), its
    other signals at 0 (or the nearest value in range), its own rolling counter and its
    checksum, as declared in the DBC (module docstring).

    Parameters
    ----------
    inputs : VehicleInputs
    sample_time : float
        Period [s] of the samples handed to :meth:`frames`: each message goes out every
        ``GenMsgCycleTime / sample_time`` samples (every sample where it has none), which
        must be a whole number.
    """

    def __init__(self, inputs: VehicleInputs, sample_time: float) -> None:
        self._routes = [r for routes in _routes(inputs).values() for r in routes]
        self._counters = [0] * len(self._routes)
        self._sample_time = sample_time
        self._every = []
        for route in self._routes:
            cycle = (route.message.cycle_time or 0) / 1000.0
            every = max(round(cycle / sample_time), 1)
            if cycle and abs(every * sample_time - cycle) > 1e-9:
                raise ConfigError(
                    f"message {route.message.name}: its cycle time {cycle * 1e3:g} ms is not a "
                    f"multiple of the simulator's {sample_time * 1e3:g} ms sample"
                )
            self._every.append(every)

    def delays_s(self, frames: Sequence[can.Message], stagger: bool) -> list[float]:
        """Each frame's delay after its sample [s]: 0, or with ``stagger`` message ``i`` of
        ``m`` at ``i / m`` of its cycle (the bus's schedule of unsynchronized senders)."""
        if not stagger:
            return [0.0] * len(frames)
        order = {(r.message.frame_id, r.channel): i for i, r in enumerate(self._routes)}
        m = len(self._routes)
        out = []
        for frame in frames:
            i = order[frame.arbitration_id, None if frame.channel is None else str(frame.channel)]
            out.append(i / m * self._every[i] * self._sample_time)
        return out

    def frames(
        self, index: int, body: Sequence[float] | NDArray[np.float64],
        axle: Sequence[float] | NDArray[np.float64], timestamp: float,
        present: Sequence[bool] | NDArray[np.bool_] | None = None,
    ) -> list[can.Message]:  # fmt: skip
        """The frames due at sample ``index``; ``body``/``axle`` per corner [m/s^2], FL..RR.

        A message that carries a corner not ``present`` (a dropout) is not sent.
        """
        out = []
        for i, route in enumerate(self._routes):
            if index % self._every[i]:
                continue
            if present is not None and not all(present[r.corner] for r in route.reads):
                continue
            values = {s.name: _in_range(s, 0.0) for s in route.message.signals}
            for read in route.reads:
                accel = (body, axle)[read.kind][read.corner]
                values[read.signal.name] = _in_range(read.signal, read.spec.from_m_s2(accel))
            e2e = route.e2e
            if e2e.counter is not None:
                values[e2e.counter.name] = self._counters[i]
                self._counters[i] = (self._counters[i] + 1) % e2e.counter_modulus
            data = bytearray(route.message.encode(values, strict=False))
            if e2e.checksum is not None:
                data[e2e.checksum_byte] = e2e.checksum_of(data)
            out.append(
                can.Message(
                    timestamp=timestamp,
                    arbitration_id=route.message.frame_id,
                    is_extended_id=bool(route.message.is_extended_frame),
                    data=bytes(data),
                    channel=route.channel,
                )
            )
        return out


def _in_range(sig: Signal, value: float) -> float:
    """``value`` clipped to the signal's DBC range, on its raw grid."""
    lo = sig.minimum if sig.minimum is not None else value
    hi = sig.maximum if sig.maximum is not None else value
    value = min(max(value, lo), hi)
    scale = float(sig.scale)
    return round((value - sig.offset) / scale) * scale + sig.offset


__all__ = [
    "CHECKSUM_TYPES",
    "E2ESpec",
    "VehicleFrameEncoder",
    "VehicleReading",
    "VehicleSignalChecker",
    "load_vehicle_dbc",
]
