"""Encode ICD v1 messages with E2E protection, and check every received frame.

Send side: :class:`Encoder` encodes by message name through cantools (strict
ranges), fills ``Counter`` from its own per-message counter and ``CRC`` last, and
returns a :class:`can.Message`.

Receive side: :class:`FrameChecker` keeps one state per frame ID and classifies
every frame (:class:`FrameClass`), counts each class per ID and in total, and
hands back physical values only for accepted frames. It never raises on frame
content: bad frames are data (classify, count, drop), as opendbc's parser does.

Classification, in this order (the first that applies)::

    unknown_id     not an ICD v1 frame for this receiver: an ID it does not accept,
                   an extended ID, a remote, error or CAN FD frame
    wrong_dlc      length other than 8
    crc_error      byte 0 is not the E2E CRC
    out_of_range   Counter = 15 (never sent)
    repeated       same Counter as the previous counter-valid frame of this ID: dropped
    (counter)      the counter state advances here; a gap is measured (see below)
    out_of_range   a signal outside its DBC [min, max] (all-ones "not available" allowed),
                   an enum value outside its value table, an unknown DiagPage
    status_not_ok  SuspAccel_* whose SensorStatus is not OK
    counter_jump   accepted, and ``lost`` > 0 frames are missing before it
    ok             accepted

Counter semantics (decided here; docs/icd.md states them):

* The first frame of an ID after start (or after :meth:`FrameChecker.reset`) has
  no previous counter: any Counter 0..14 is accepted and nothing is lost.
* Every frame that passes the CRC with a valid Counter advances the counter
  state, whatever its content (out_of_range and status_not_ok frames are genuine
  frames of the sequence, only with unusable values).
* A jump from counter ``a`` to ``b`` skips ``gap = (b - a - 1) mod 15`` frames. The
  frames received for that ID since ``a`` but rejected before the counter could
  be read (wrong_dlc, crc_error, Counter = 15) filled ``r`` of those slots, and are
  already counted in their own class, so ``lost = max(gap - r, 0)`` frames never
  arrived at all. ``lost`` is what :attr:`FrameStats.lost` sums (the total: over
  the cyclic messages only; an event message's gaps stay in its own stats), so with frames
  dropped, corrupted and duplicated, each fault is counted exactly once: dropped
  in ``lost``, corrupted in ``crc_error``, duplicated in ``repeated``.
* A frame after a jump is accepted (class counter_jump) - its CRC and counter are
  valid and its data are fresh; the receiver learns from ``lost`` that samples are
  missing (SuspAccel also carries SampleIndex).
* 15 or more consecutive missing frames alias modulo 15; receivers time out
  silent messages instead (opendbc: 10 x the cycle) and then call ``reset``.
* Only an immediate repeat is detected: a frame delayed behind its successor
  looks like a jump of 13 or 14.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import can

from can_mass.errors import WireError
from can_mass.wire.dbc import (
    DIAG_COUNTER_MODULUS,
    DIAG_COUNTERS,
    DIAG_PAGES,
    E2E_SIGNALS,
    ESTIMATOR_DIAG_NAME,
    FRAME_LENGTH,
    MESSAGE_IDS,
    NOT_AVAILABLE_NAME,
    SUSP_ACCEL_IDS,
    load_database,
    not_available_raw,
)
from can_mass.wire.e2e import (
    COUNTER_INVALID,
    COUNTER_MODULUS,
    crc_from_register,
    e2e_crc,
    id_register,
)

if TYPE_CHECKING:
    from cantools.database.can import Message, Signal

#: A decoded physical value: float for scaled signals, int for raw integer ones,
#: None for "not available" (raw all ones in a value signal: 0xFFFF for 16 bits).
Value = float | int | None


class FrameClass(enum.IntEnum):
    """What :class:`FrameChecker` made of one received frame."""

    OK = 0
    COUNTER_JUMP = 1
    CRC_ERROR = 2
    REPEATED = 3
    WRONG_DLC = 4
    UNKNOWN_ID = 5
    OUT_OF_RANGE = 6
    STATUS_NOT_OK = 7

    @property
    def label(self) -> str:
        """Lower-case name (``"crc_error"``) as used in logs, CSV and docs."""
        return self.name.lower()

    def __str__(self) -> str:
        return self.label


# Module globals: a global lookup is cheaper than an enum attribute on the hot path.
_OK = FrameClass.OK
_COUNTER_JUMP = FrameClass.COUNTER_JUMP
_CRC_ERROR = FrameClass.CRC_ERROR
_REPEATED = FrameClass.REPEATED
_WRONG_DLC = FrameClass.WRONG_DLC
_UNKNOWN_ID = FrameClass.UNKNOWN_ID
_OUT_OF_RANGE = FrameClass.OUT_OF_RANGE
_STATUS_NOT_OK = FrameClass.STATUS_NOT_OK

#: The classes whose values are handed on (the frame reaches the estimator).
ACCEPTED_CLASSES = frozenset({FrameClass.OK, FrameClass.COUNTER_JUMP})


class CheckResult(NamedTuple):
    """One checked frame.

    Attributes
    ----------
    frame_class
        The classification.
    frame_id
        The arbitration ID as received.
    name
        ICD v1 message name, or None for an unknown ID.
    values
        Physical values of the payload signals (not CRC, Counter) for accepted
        frames; None otherwise. Not-available value signals decode to None.
    lost
        Frames of this ID that never arrived before this one (see module doc).
        Also reported when the frame itself is then rejected for its content.
    status
        For status_not_ok: the SensorStatus received; otherwise None.
    """

    frame_class: FrameClass
    frame_id: int
    name: str | None
    values: dict[str, Value] | None
    lost: int = 0
    status: int | None = None

    @property
    def accepted(self) -> bool:
        """True when the frame's values may reach the estimator."""
        return self.values is not None


@dataclass
class FrameStats:
    """Counts of each :class:`FrameClass`, and the number of lost frames."""

    counts: list[int] = field(default_factory=lambda: [0] * len(FrameClass))
    lost: int = 0

    def __getitem__(self, frame_class: FrameClass) -> int:
        return self.counts[frame_class]

    @property
    def received(self) -> int:
        """Frames seen, of every class."""
        return sum(self.counts)

    @property
    def accepted(self) -> int:
        """Frames whose values were handed on."""
        return self.counts[FrameClass.OK] + self.counts[FrameClass.COUNTER_JUMP]

    @property
    def rejected(self) -> int:
        """Frames dropped, of every rejecting class."""
        return self.received - self.accepted

    def as_dict(self) -> dict[str, int]:
        """``{"ok": n, ..., "lost": n}`` for reports and JSON."""
        out = {c.label: self.counts[c] for c in FrameClass}
        out["lost"] = self.lost
        return out


class _Sig(NamedTuple):
    """A signal compiled for decoding from the payload as one little-endian int."""

    name: str
    shift: int
    mask: int
    sign: int  # the sign bit's value for signed signals, 0 for unsigned
    scale: float
    offset: float
    scaled: bool  # False: the raw int is the value (factor 1, offset 0)
    integer: bool  # an integer factor and offset (2 kg*m^2): cantools decodes to int
    raw_lo: int
    raw_hi: int
    choices: frozenset[int] | None  # enum signal: the raw value must be one of these
    not_available: bool  # raw all ones (0xFFFF for 16 bits) decodes to None


def _compile_signal(sig: Signal) -> _Sig:
    if sig.byte_order != "little_endian" or sig.is_float:
        raise WireError(f'signal "{sig.name}" is not a little-endian integer (ICD v1 rule)')
    scale = float(sig.scale)
    offset = float(sig.offset)
    choices = {int(k): str(v) for k, v in (sig.choices or {}).items()}
    not_available = not_available_raw(sig.length, choices) is not None
    is_enum = bool(choices) and not not_available
    # Raw bounds of [minimum, maximum]; the tolerance is cantools' own (1e-6 of a step).
    mask = (1 << sig.length) - 1
    repr_lo, repr_hi = (-(mask + 1) // 2, mask // 2) if sig.is_signed else (0, mask)
    lo = repr_lo if sig.minimum is None else math.ceil((sig.minimum - offset) / scale - 1e-6)
    hi = repr_hi if sig.maximum is None else math.floor((sig.maximum - offset) / scale + 1e-6)
    return _Sig(
        name=sig.name,
        shift=sig.start,
        mask=mask,
        sign=1 << (sig.length - 1) if sig.is_signed else 0,
        scale=scale,
        offset=offset,
        scaled=not (scale == 1.0 and offset == 0.0),
        integer=isinstance(sig.scale, int) and isinstance(sig.offset, int),
        raw_lo=lo,
        raw_hi=hi,
        choices=frozenset(choices) if is_enum else None,
        not_available=not_available,
    )


_STRUCT_CODES = {
    (8, False): "B",
    (8, True): "b",
    (16, False): "H",
    (16, True): "h",
    (32, False): "I",
    (32, True): "i",
}


class _Layout(NamedTuple):
    """Where a decoder reads each signal from: one struct, a byte, or the whole payload."""

    struct_format: str
    struct_fields: dict[str, str]  # signal -> name of its struct field
    byte_fields: dict[str, tuple[int, int]]  # signal -> (byte, bit)
    word_fields: list[_Sig]


def _layout(sigs: tuple[_Sig, ...]) -> _Layout:
    """Byte-aligned 8/16/32-bit fields in one struct, nibbles in their byte, others a word."""
    fmt = ["<"]
    pos = 0  # next byte the struct format covers
    struct_fields: dict[str, str] = {}
    byte_fields: dict[str, tuple[int, int]] = {}
    word_fields: list[_Sig] = []
    for s in sorted(sigs, key=lambda s: s.shift):
        length = s.mask.bit_length()
        code = _STRUCT_CODES.get((length, bool(s.sign)))
        if code is not None and s.shift % 8 == 0 and s.shift // 8 >= pos:
            fmt.append("x" * (s.shift // 8 - pos) + code)
            pos = s.shift // 8 + length // 8
            struct_fields[s.name] = f"f{len(struct_fields)}"
        elif not s.sign and s.shift % 8 + length <= 8:
            byte_fields[s.name] = (s.shift // 8, s.shift % 8)
        else:
            word_fields.append(s)
    fmt.append("x" * (FRAME_LENGTH - pos))
    return _Layout("".join(fmt), struct_fields, byte_fields, word_fields)


def _raw_lines(raw: str, s: _Sig, layout: _Layout) -> list[str]:
    """Lines that read signal ``s``'s raw value into the variable ``raw``."""
    if s.name in layout.struct_fields:
        return [f"    {raw} = {layout.struct_fields[s.name]}"]
    if s.name in layout.byte_fields:
        byte, bit = layout.byte_fields[s.name]
        shift = f" >> {bit}" if bit else ""
        mask = f" & {s.mask}" if bit + s.mask.bit_length() < 8 else ""
        return [f"    {raw} = data[{byte}]{shift}{mask}"]
    lines = [f"    {raw} = w >> {s.shift} & {s.mask}"]
    if s.sign:
        lines += [f"    if {raw} & {s.sign}:", f"        {raw} -= {s.mask + 1}"]
    return lines


def _range_check(raw: str, i: int, s: _Sig, namespace: dict[str, Any]) -> str:
    """The condition under which the raw value is out of range ("" when it never is)."""
    if s.choices is not None:
        namespace[f"_C{i}"] = s.choices
        return f"{raw} not in _C{i}"
    # Only the bounds narrower than the representable range need a test.
    lo_repr = -(s.mask + 1) // 2 if s.sign else 0
    hi_repr = s.mask // 2 if s.sign else s.mask
    parts = []
    if s.raw_lo > lo_repr:
        parts.append(f"{raw} < {s.raw_lo}")
    if s.raw_hi < hi_repr:
        parts.append(f"{raw} > {s.raw_hi}")
    return " or ".join(parts)


def _value_lines(i: int, s: _Sig, raw: str, check: str) -> tuple[list[str], str]:
    """Lines that check and scale the raw value, and the entry of the result dict."""
    scaled = raw
    if s.scaled:
        scale, offset = (int(s.scale), int(s.offset)) if s.integer else (s.scale, s.offset)
        scaled = f"{raw} * {scale!r}" + (f" + {offset!r}" if offset else "")
    if not s.not_available:
        lines = [f"    if {check}:", "        return None"] if check else []
        return lines, f"{s.name!r}: {scaled}"
    lines = [f"    if {raw} == {s.mask}:", f"        v{i} = None", "    else:"]
    if check:
        lines += [f"        if {check}:", "            return None"]
    lines.append(f"        v{i} = {scaled}")
    return lines, f"{s.name!r}: v{i}"


def _generate_decoder(name: str, sigs: tuple[_Sig, ...]) -> tuple[str, dict[str, Any]]:
    """Source of a decoder for a fixed set of signals, and the namespace it needs.

    Why generated code: the per-signal loop of a table-driven decoder costs about
    1.3 us per SuspAccel frame; straight-line code with one ``struct`` unpack of the
    byte-aligned fields costs a fraction of that, and the replay budget is ~12 us
    per frame in total. Byte-aligned 8/16/32-bit fields come from one
    ``struct.unpack``, nibbles inside a byte from that byte, anything else from
    the payload as one little-endian int. Equivalence with cantools' decoder is
    a hypothesis test (tests/wire/test_codec.py).
    """
    namespace: dict[str, Any] = {}
    layout = _layout(sigs)
    lines = [f"def decode_{name}(data):"]
    if layout.struct_fields:
        namespace["_S"] = struct.Struct(layout.struct_format)
        fields = layout.struct_fields.values()
        targets = ", ".join(fields) + ("," if len(fields) == 1 else "")
        lines.append(f"    {targets} = _S.unpack(data)")
    if layout.word_fields:
        lines.append('    w = int.from_bytes(data, "little")')
    result = []
    for i, s in enumerate(sigs):
        raw = f"r{i}"
        lines += _raw_lines(raw, s, layout)
        value_lines, entry = _value_lines(i, s, raw, _range_check(raw, i, s, namespace))
        lines += value_lines
        result.append(entry)
    lines.append(f"    return {{{', '.join(result)}}}")
    return "\n".join(lines) + "\n", namespace


class _MessageSpec:
    """Everything the checker needs about one message, precompiled from the DBC."""

    __slots__ = (
        "_decoders",
        "crc_register",
        "cyclic",
        "frame_id",
        "mux",
        "name",
        "signals",
        "sources",
        "status_signal",
    )

    def __init__(self, msg: Message) -> None:
        self.name: str = msg.name
        self.frame_id: int = msg.frame_id
        #: CRC register after the two ID bytes (the E2E CRC's per-ID prefix).
        self.crc_register: int = id_register(msg.frame_id)
        #: Sent cyclically (GenMsgCycleTime > 0): a counter gap is frames lost on the bus.
        #: An event message's (EstimatorCmd's) gap is commands its sender sent elsewhere,
        #: or an attacker's random counter (issue 21: 10^5 forged commands added 564 k
        #: to LostFrames); it stays in that ID's own stats, out of the total.
        self.cyclic: bool = bool(msg.cycle_time)
        self.mux: _Sig | None = None
        common: list[_Sig] = []
        pages: dict[int, list[_Sig]] = {}
        for sig in msg.signals:
            if sig.name in E2E_SIGNALS:
                continue
            compiled = _compile_signal(sig)
            if sig.is_multiplexer:
                self.mux = compiled
            elif sig.multiplexer_ids:
                for page in sig.multiplexer_ids:
                    pages.setdefault(int(page), []).append(compiled)
            else:
                common.append(compiled)
        #: The payload signals of a message without pages (the array checker decodes them).
        self.signals: tuple[_Sig, ...] = tuple(common)
        #: Generated decoder source per page (key None: not multiplexed), for review.
        self.sources: dict[int | None, str] = {}
        self._decoders: dict[int | None, Any] = {}
        layouts: dict[int | None, tuple[_Sig, ...]] = (
            {None: tuple(common)}
            if self.mux is None
            else {k: (self.mux, *common, *v) for k, v in sorted(pages.items())}
        )
        for key, sigs in layouts.items():
            source, namespace = _generate_decoder(msg.name, sigs)
            # The source is generated above from the DBC's numbers only, never from input.
            exec(compile(source, f"<decoder {msg.name} page {key}>", "exec"), namespace)  # noqa: S102
            self.sources[key] = source
            self._decoders[key] = namespace[f"decode_{msg.name}"]
        self.status_signal: str | None = "SensorStatus" if msg.frame_id in SUSP_ACCEL_IDS else None

    def decode(self, data: bytes | bytearray) -> dict[str, Value] | None:
        """Physical values of a payload of 8 bytes, or None when a signal is out of range."""
        mux = self.mux
        if mux is None:
            result: dict[str, Value] | None = self._decoders[None](data)
            return result
        decoder = self._decoders.get(int.from_bytes(data, "little") >> mux.shift & mux.mask)
        paged: dict[str, Value] | None = None if decoder is None else decoder(data)
        return paged


@dataclass
class _IdState:
    last: int | None = None  # counter of the last counter-valid frame
    rejected: int = 0  # frames rejected before their counter could be read, since `last`
    stats: FrameStats = field(default_factory=FrameStats)


def _resolve_ids(ids: Iterable[int | str] | None) -> list[int]:
    if ids is None:
        return list(MESSAGE_IDS.values())
    out = []
    for item in ids:
        if isinstance(item, str):
            if item not in MESSAGE_IDS:
                raise WireError(f'message "{item}" is not in ICD v1')
            out.append(MESSAGE_IDS[item])
        elif item in MESSAGE_IDS.values():
            out.append(int(item))
        else:
            raise WireError(f"frame ID 0x{item:03X} is not in ICD v1")
    return out


class FrameChecker:
    """Receive-side E2E and content check with one state per frame ID.

    Parameters
    ----------
    ids
        The messages this receiver accepts (names or IDs); others are unknown_id.
        Default: every message of ICD v1.

    Notes
    -----
    Pure: no clock, no I/O. Time-outs are the caller's (it knows the time); after
    one it calls :meth:`reset` for that ID so the next frame starts a new sequence.
    """

    def __init__(self, ids: Iterable[int | str] | None = None) -> None:
        db = load_database()
        self._specs: dict[int, _MessageSpec] = {
            fid: _MessageSpec(db.get_message_by_frame_id(fid)) for fid in _resolve_ids(ids)
        }
        self._state: dict[int, _IdState] = {fid: _IdState() for fid in self._specs}
        self.total = FrameStats()

    @property
    def frame_ids(self) -> tuple[int, ...]:
        """The IDs this checker accepts."""
        return tuple(self._specs)

    def stats(self, frame_id: int | str | None = None) -> FrameStats:
        """Counts for one accepted ID (or message name), or the total when None.

        Unknown IDs are counted in the total only (an arbitrary bus would
        otherwise grow one entry per ID).
        """
        if frame_id is None:
            return self.total
        fid = _resolve_ids([frame_id])[0]
        try:
            return self._state[fid].stats
        except KeyError:
            raise WireError(f"frame ID 0x{fid:03X} is not accepted by this checker") from None

    def reset(self, frame_id: int | None = None) -> None:
        """Forget the counter history of one ID (or all): the next frame is a first frame.

        Counts are kept.
        """
        states = self._state.values() if frame_id is None else [self._state[frame_id]]
        for st in states:
            st.last = None
            st.rejected = 0

    def count(self, frame_id: int, frame_class: FrameClass | int) -> None:
        """Count a frame of ``frame_id`` as ``frame_class`` without checking it (the
        node's forged-command flood past its check budget, whose E2E it checked itself);
        the ID's counter history is left as it is."""
        self._state[frame_id].stats.counts[frame_class] += 1
        self.total.counts[frame_class] += 1

    def check(self, msg: can.Message) -> CheckResult:
        """Classify and count one received frame; decode it if accepted. Never raises."""
        special = msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd
        return self.check_frame(msg.arbitration_id, msg.data, special)

    def check_frame(  # noqa: C901  (the hot path, see the docstring)
        self, frame_id: int, data: bytes | bytearray, special: bool = False
    ) -> CheckResult:
        """As :meth:`check`, from the ID and payload (``special``: extended/remote/error/FD).

        One function on purpose (so over 50 lines): every received frame runs through it
        (1.6 us per frame, tools/bench_wire.py), and each call it made instead of a branch
        would add to that.
        """
        spec = self._specs.get(frame_id)
        total = self.total.counts
        if spec is None or special:
            total[_UNKNOWN_ID] += 1
            return CheckResult(_UNKNOWN_ID, frame_id, None, None)
        st = self._state[frame_id]
        counts = st.stats.counts
        if len(data) != FRAME_LENGTH:
            cls = _WRONG_DLC
        elif data[0] != crc_from_register(spec.crc_register, data):
            cls = _CRC_ERROR
        elif data[1] & 0x0F == COUNTER_INVALID:
            cls = _OUT_OF_RANGE
        else:
            counter = data[1] & 0x0F
            last = st.last
            lost = 0
            if last is not None:
                if counter == last:
                    counts[_REPEATED] += 1
                    total[_REPEATED] += 1
                    return CheckResult(_REPEATED, frame_id, spec.name, None)
                gap = (counter - last - 1) % COUNTER_MODULUS
                if gap > st.rejected:
                    lost = gap - st.rejected
                    st.stats.lost += lost
                    if spec.cyclic:  # see _MessageSpec.cyclic
                        self.total.lost += lost
            st.last = counter
            st.rejected = 0
            values = spec.decode(data)
            if values is None:
                counts[_OUT_OF_RANGE] += 1
                total[_OUT_OF_RANGE] += 1
                return CheckResult(_OUT_OF_RANGE, frame_id, spec.name, None, lost)
            status_signal = spec.status_signal
            if status_signal is not None:
                status = values[status_signal]
                if status:
                    counts[_STATUS_NOT_OK] += 1
                    total[_STATUS_NOT_OK] += 1
                    return CheckResult(_STATUS_NOT_OK, frame_id, spec.name, None, lost, int(status))
            cls = _COUNTER_JUMP if lost else _OK
            counts[cls] += 1
            total[cls] += 1
            return CheckResult(cls, frame_id, spec.name, values, lost)
        # Rejected before the counter could be read: the frame fills a slot of the sequence.
        st.rejected += 1
        counts[cls] += 1
        total[cls] += 1
        return CheckResult(cls, frame_id, spec.name, None)


#: Signals an encoder sets to 0 when the caller leaves them out: EstimatorCmd's SecOC
#: fields (ICD v1.2), so that a plain v1 command, with no freshness and no MAC, can still
#: be encoded (:mod:`can_mass.wire.secoc` fills them in for an authenticated one).
_ZERO_UNLESS_GIVEN = {"EstimatorCmd": ("Reserved", "FreshnessTrunc", "Mac")}


class Encoder:
    """Encode ICD v1 messages by name with E2E protection (the send side).

    One counter per message, starting at 0 and counting 0..14; ``CRC`` and
    ``Counter`` are the encoder's, not the caller's.
    """

    def __init__(self) -> None:
        self._db = load_database()
        self._counters: dict[int, int] = {}
        self._rules: dict[tuple[int, str], _SignalRule] = {}

    def next_counter(self, name: str) -> int:
        """The Counter the next frame of ``name`` will carry."""
        return self._counters.get(self._message(name).frame_id, 0)

    def set_counter(self, name: str, counter: int) -> None:
        """Set the Counter of the next frame of ``name`` (0..14), e.g. after a restart."""
        if not 0 <= counter < COUNTER_MODULUS:
            raise WireError(
                f'counter {counter} outside [0, {COUNTER_MODULUS - 1}] for message "{name}"'
            )
        self._counters[self._message(name).frame_id] = counter

    def _message(self, name: str) -> Message:
        try:
            return self._db.get_message_by_name(name)
        except KeyError:
            raise WireError(
                f'message "{name}" is not in ICD v1 (known: {", ".join(MESSAGE_IDS)})'
            ) from None

    def encode(self, name: str, values: Mapping[str, Any], timestamp: float = 0.0) -> can.Message:
        """Encode one frame of message ``name`` and advance its counter.

        (Over 50 lines only by this docstring.)

        Parameters
        ----------
        name
            ICD v1 message name, e.g. ``"SuspAccel_FL"``.
        values
            Physical values of every payload signal (not CRC / Counter). Enums
            take ints, IntEnums or their names; value signals take None for
            "not available" (raw all ones, 0xFFFF for 16 bits).
        timestamp
            Put on the returned message [s].

        Returns
        -------
        can.Message
            Standard ID, DLC 8, CRC and Counter filled; ``is_rx`` False, as a frame this
            process sends (a log of it then says Tx).

        Raises
        ------
        WireError
            On an unknown message or signal, a missing signal, a value outside
            the DBC's range, or a value outside an enum's value table; the
            message names the signal, the value, the bounds and the message.
        """
        msg = self._message(name)
        data: dict[str, Any] = {}
        for sig_name, value in values.items():
            if sig_name in E2E_SIGNALS:
                raise WireError(
                    f'signal "{sig_name}" of message "{name}" is set by the encoder (E2E)'
                )
            data[sig_name] = self._checked(msg, sig_name, value)
        for sig_name in _ZERO_UNLESS_GIVEN.get(name, ()):
            data.setdefault(sig_name, 0)
        fid = msg.frame_id
        counter = self._counters.get(fid, 0)
        data["Counter"] = counter
        data["CRC"] = 0
        try:
            payload = bytearray(msg.encode(data, scaling=True, padding=False, strict=True))
        except Exception as err:  # cantools: EncodeError, KeyError for a missing mux signal
            raise WireError(f'cannot encode message "{name}": {err}') from err
        payload[0] = e2e_crc(fid, payload)
        self._counters[fid] = (counter + 1) % COUNTER_MODULUS
        return can.Message(
            timestamp=timestamp,
            arbitration_id=fid,
            is_extended_id=False,
            is_rx=False,
            dlc=FRAME_LENGTH,
            data=payload,
        )

    def encode_diag(self, counters: Mapping[str, int], timestamp: float = 0.0) -> list[can.Message]:
        """The EstimatorDiag frames (one per page of :data:`DIAG_PAGES`) of one 1000 ms cycle.

        Parameters
        ----------
        counters
            Every counter of :data:`~can_mass.wire.dbc.DIAG_PAGES` (pages 0..7), cumulative
            since start (e.g. from :func:`diag_counters`); sent modulo 2^24.

        Raises
        ------
        WireError
            On a missing, unknown or negative counter.
        """
        wanted = list(DIAG_COUNTERS)
        missing = [n for n in wanted if n not in counters]
        unknown = [n for n in counters if n not in DIAG_COUNTERS]
        if missing or unknown:
            raise WireError(
                f'message "{ESTIMATOR_DIAG_NAME}": missing counters {missing}, unknown {unknown}'
            )
        for name in wanted:
            if counters[name] < 0:
                raise WireError(f'counter "{name}" value {counters[name]} is negative')
        return [
            self.encode(
                ESTIMATOR_DIAG_NAME,
                {
                    "DiagPage": page,
                    **{name: counters[name] % DIAG_COUNTER_MODULUS for name in names},
                },
                timestamp,
            )
            for page, names in enumerate(DIAG_PAGES)
        ]

    def _checked(self, msg: Message, sig_name: str, value: Any) -> Any:
        rule = self._rules.get((msg.frame_id, sig_name))
        if rule is None:
            rule = self._rules[(msg.frame_id, sig_name)] = _SignalRule.of(msg, sig_name)
        return rule.check(value)


class _SignalRule(NamedTuple):
    """What the encoder accepts for one signal, compiled once from the DBC."""

    signal: str
    message: str
    choices: frozenset[int] | None  # enum signals: the raw values of the value table
    choice_names: frozenset[str]
    choice_text: str
    not_available: bool
    lo: float
    hi: float
    tol: float

    @classmethod
    def of(cls, msg: Message, sig_name: str) -> _SignalRule:
        try:
            sig = msg.get_signal_by_name(sig_name)
        except KeyError:
            raise WireError(f'signal "{sig_name}" is not in message "{msg.name}"') from None
        choices = {int(k): str(v) for k, v in (sig.choices or {}).items()}
        not_available = not_available_raw(sig.length, choices) is not None
        is_enum = bool(choices) and not not_available
        return cls(
            signal=sig_name,
            message=msg.name,
            choices=frozenset(choices) if is_enum else None,
            choice_names=frozenset(choices.values()) if is_enum else frozenset(),
            choice_text=", ".join(f"{v}={k}" for k, v in sorted(choices.items())),
            not_available=not_available,
            lo=-math.inf if sig.minimum is None else float(sig.minimum),
            hi=math.inf if sig.maximum is None else float(sig.maximum),
            # cantools' own tolerance: a millionth of a step
            tol=abs(float(sig.scale)) * 1e-6,
        )

    def check(self, value: Any) -> Any:
        """The value to hand to cantools, or WireError naming signal, value, bounds, message."""
        if value is None:
            if self.not_available:
                return NOT_AVAILABLE_NAME
            raise WireError(
                f'signal "{self.signal}" of message "{self.message}" has no "not available" value'
            )
        if self.choices is not None:
            if isinstance(value, str):
                if value not in self.choice_names:
                    raise WireError(
                        f'signal "{self.signal}" value "{value}" is not one of '
                        f'{self.choice_text} in message "{self.message}"'
                    )
                return value
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not float(value).is_integer()
                or int(value) not in self.choices
            ):
                raise WireError(
                    f'signal "{self.signal}" value {value} is not one of '
                    f'{self.choice_text} in message "{self.message}"'
                )
            return int(value)
        if isinstance(value, str) or not isinstance(value, (int, float)):
            raise WireError(
                f'signal "{self.signal}" value {value!r} is not a number '
                f'in message "{self.message}"'
            )
        if not self.lo - self.tol <= value <= self.hi + self.tol:  # also rejects NaN
            raise WireError(
                f'signal "{self.signal}" value {value} outside [{self.lo}, {self.hi}] '
                f'in message "{self.message}"'
            )
        return value


def diag_counters(
    stats: FrameStats,
    *,
    timeouts: int,
    rejected_cmds: int,
    overruns: int,
    implausible: int = 0,
    second_sender: int = 0,
    stuck_sensor: int = 0,
    sensor_inconsistent: int | None = None,
    model_misfit: int | None = None,
) -> dict[str, int]:
    """EstimatorDiag counters from a checker's total :class:`FrameStats`.

    ``timeouts``, ``rejected_cmds``, ``overruns``, ``implausible``, ``second_sender`` and
    ``stuck_sensor`` are the daemon's own counts (the checker has no clock, does not know
    which frames are commands, and judges one frame at a time). ``sensor_inconsistent`` is
    the vehicle estimator's (ICD v1.3, page 6), and ``model_misfit`` too (ICD v1.4, page 7);
    None, a per-corner estimator's, sends 0.
    """
    return {
        "RxFrames": stats.received,
        "LostFrames": stats.lost,
        "CrcErrors": stats[FrameClass.CRC_ERROR],
        "Timeouts": timeouts,
        "RejectedCmds": rejected_cmds,
        "Overruns": overruns,
        "RepeatedFrames": stats[FrameClass.REPEATED],
        "WrongDlc": stats[FrameClass.WRONG_DLC],
        "OutOfRange": stats[FrameClass.OUT_OF_RANGE],
        "StatusNotOk": stats[FrameClass.STATUS_NOT_OK],
        "Implausible": implausible,
        "SecondSender": second_sender,
        "StuckSensor": stuck_sensor,
        "SensorInconsistent": sensor_inconsistent or 0,
        "ModelMisfit": model_misfit or 0,
    }


def decode_reference(frame_id: int, data: bytes | bytearray) -> dict[str, Value]:
    """Decode a frame with cantools itself (the reference the fast path is tested against).

    Payload signals only (no CRC / Counter); not-available value signals are None.
    No E2E or range check.

    Raises
    ------
    WireError
        On an unknown ID or a payload cantools cannot decode.
    """
    db = load_database()
    try:
        msg = db.get_message_by_frame_id(frame_id)
        decoded = msg.decode(bytes(data), decode_choices=False, scaling=True)
    except Exception as err:
        raise WireError(f"cannot decode frame 0x{frame_id:03X}: {err}") from err
    if not isinstance(decoded, dict):
        raise WireError(f"frame 0x{frame_id:03X} is a container message, not in ICD v1")
    out: dict[str, Value] = {}
    for key, value in decoded.items():
        if key in E2E_SIGNALS:
            continue
        if not isinstance(value, (int, float)):
            raise WireError(f'signal "{key}" decoded to {value!r}, not a number')
        sig = msg.get_signal_by_name(key)
        raw = sig.conversion.numeric_scaled_to_raw(value)
        na_raw = not_available_raw(sig.length, dict(sig.choices or {}))
        if na_raw is not None and raw == na_raw:
            out[key] = None
        else:
            out[key] = value
    return out


def decimals_of(scale: float) -> int:
    """Decimal places a signal of resolution ``scale`` needs (0.1 -> 1, 0.005 -> 3, 2 -> 0)."""
    text = f"{scale:.10f}".rstrip("0")
    return len(text.split(".")[1]) if "." in text else 0


def rounded_values(frame_id: int, values: Mapping[str, Value]) -> dict[str, Value]:
    """``values`` of a frame with each scaled signal rounded to its DBC resolution.

    For output meant for people and tools (JSON, metrics, logs): 838.9, not the
    838.9000000000001 that raw x 0.1 gives. Integers and None pass unchanged.
    """
    msg = load_database().get_message_by_frame_id(frame_id)
    out: dict[str, Value] = {}
    for name, value in values.items():
        scale = msg.get_signal_by_name(name).scale
        out[name] = round(value, decimals_of(scale)) if isinstance(value, float) else value
    return out


def readable_values(frame_id: int, values: Mapping[str, Value]) -> dict[str, Value | str]:
    """:func:`rounded_values`, and the name of each value that the DBC's value table names.

    ``{"EstStatus": "CONVERGED", "SprungMass": 838.9, ...}`` for JSON and people; a value
    the table does not name (an out-of-table status is not accepted anyway) stays a number.
    """
    msg = load_database().get_message_by_frame_id(frame_id)
    out: dict[str, Value | str] = {}
    for name, value in rounded_values(frame_id, values).items():
        choices = msg.get_signal_by_name(name).choices
        named = choices.get(value) if choices and isinstance(value, int) else None
        out[name] = value if named is None else str(named)
    return out
