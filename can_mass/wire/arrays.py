"""The :class:`~can_mass.wire.codec.FrameChecker` over arrays of frames, for the fast replay.

:class:`ArrayChecker` classifies a chunk of frames (:class:`~can_mass.wire.logs.FrameArrays`)
exactly as ``FrameChecker.check`` would one by one, in the same order, and counts into the
same checker: its per-ID counter state, its :class:`~can_mass.wire.codec.FrameStats` and
``lost`` are the checker's own, carried from chunk to chunk. The CRC is the table of
:mod:`~can_mass.wire.e2e` applied to a column of bytes at a time, the counter rules of
:mod:`~can_mass.wire.codec` are evaluated per ID with cumulative sums, and the signals are
decoded from each payload as one little-endian 64-bit word, from the checker's compiled
signals. tests/wire/test_arrays.py holds it to ``FrameChecker`` on streams with every
kind of fault.

The caller's time rule goes in too: ``reset_after`` [s] per ID restarts that ID's counter
sequence when it was silent for longer (the estimator node's rule, as ``FrameChecker.reset``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from can_mass.errors import WireError
from can_mass.wire.codec import FrameChecker, FrameClass, _Sig
from can_mass.wire.e2e import COUNTER_INVALID, COUNTER_MODULUS, CRC8_TABLE

_TABLE = np.array(CRC8_TABLE, dtype=np.uint8)
_XOROUT = 0xFF


@dataclass
class Accepted:
    """The frames of one ID whose values were handed on (or whose status was not OK).

    ``row`` is the frame's place in the chunk; ``values`` maps signal names to arrays
    (physical values, float64 for scaled signals, int64 for raw ones).
    """

    frame_id: int
    row: NDArray[np.intp]
    values: dict[str, NDArray[np.float64] | NDArray[np.int64]]
    status_row: NDArray[np.intp]  # SuspAccel frames of class status_not_ok


def crc_column(register: int, data: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The E2E CRC of each 8-byte payload of one ID, ``data`` (n, 8) -> (n,).

    As :func:`~can_mass.wire.e2e.crc_from_register`, a column at a time.
    """
    crc = _TABLE[register ^ data[:, 1]]
    for j in range(2, 8):
        crc = _TABLE[crc ^ data[:, j]]
    out: NDArray[np.uint8] = crc ^ np.uint8(_XOROUT)
    return out


class ArrayChecker:
    """Check chunks of frames into ``checker`` (see the module docstring).

    Parameters
    ----------
    checker : FrameChecker
        Counts and counter state go here.
    reset_after : mapping of int to float
        Per frame ID: silence [s] after which the next frame starts a new sequence.
    """

    def __init__(self, checker: FrameChecker, reset_after: Mapping[int, float]) -> None:
        self.checker = checker
        self.reset_after = dict(reset_after)
        # The checker's compiled messages and per-ID state: shared on purpose, so that
        # both checkers count into one set of statistics.
        self._specs = checker._specs
        self._state = checker._state
        for spec in self._specs.values():
            if spec.mux is not None:
                raise WireError(f'message "{spec.name}" is multiplexed: not checked as arrays')
        self._signals = {fid: _signals(spec) for fid, spec in self._specs.items()}
        self._ids = np.array(sorted(self._specs), dtype=np.uint32)
        self._last_seen: dict[int, float] = {}

    def check(
        self,
        frame_id: NDArray[np.uint32],
        special: NDArray[np.bool_],
        dlc: NDArray[np.uint8],
        data: NDArray[np.uint8],
        timestamp: NDArray[np.float64],
    ) -> list[Accepted]:
        """Classify and count a chunk of ``n`` frames; returns what each ID accepted."""
        known = ~special & np.isin(frame_id, self._ids)
        self.checker.total.counts[FrameClass.UNKNOWN_ID] += int(known.size - known.sum())
        out = []
        for fid in self._specs:
            rows = np.flatnonzero(known & (frame_id == fid))
            if rows.size:
                out.append(self._check_id(fid, rows, dlc[rows], data[rows], timestamp[rows]))
        return out

    def crc_ok(self, fid: int, data: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """Which rows of ``data`` (n, 8), frames of ``fid``, carry a right CRC-8."""
        ok: NDArray[np.bool_] = data[:, 0] == crc_column(self._specs[fid].crc_register, data)
        return ok

    def _check_id(
        self,
        fid: int,
        rows: NDArray[np.intp],
        dlc: NDArray[np.uint8],
        data: NDArray[np.uint8],
        t: NDArray[np.float64],
    ) -> Accepted:
        """Frames of one ID, in order: the counter rules of FrameChecker.check_frame.

        (Over 50 lines: one pass over the classes, in the order check_frame takes them.)
        """
        st, spec = self._state[fid], self._specs[fid]
        n = rows.size
        # Restarted sequences: before the first frame of each, the state is forgotten.
        reset = np.zeros(n, dtype=bool)
        limit = self.reset_after.get(fid)
        if limit is not None:
            before = np.concatenate([[self._last_seen.get(fid, np.inf)], t[:-1]])
            reset = t - before > limit
        self._last_seen[fid] = float(t[-1])
        segment = np.cumsum(reset)
        wrong_dlc = dlc != 8
        crc_error = ~wrong_dlc & (data[:, 0] != crc_column(spec.crc_register, data))
        counter = (data[:, 1] & 0x0F).astype(np.int64)
        invalid = ~wrong_dlc & ~crc_error & (counter == COUNTER_INVALID)
        early = wrong_dlc | crc_error | invalid  # rejected before the counter is read
        valid = np.flatnonzero(~early)
        # The counter of the previous counter-valid frame of the same sequence (-1: none).
        previous = np.full(valid.size, -1, dtype=np.int64)
        if valid.size:
            previous[1:] = np.where(
                segment[valid[1:]] == segment[valid[:-1]], counter[valid[:-1]], -1
            )
            if segment[valid[0]] == 0 and st.last is not None:
                previous[0] = st.last
        repeated = (previous >= 0) & (counter[valid] == previous)
        advancing = valid[~repeated]
        lost, rejected_left = self._lost(
            st.rejected, early, segment, advancing, previous[~repeated], counter
        )
        classes = np.full(n, FrameClass.OK, dtype=np.int64)
        classes[wrong_dlc] = FrameClass.WRONG_DLC
        classes[crc_error] = FrameClass.CRC_ERROR
        classes[invalid] = FrameClass.OUT_OF_RANGE
        classes[valid[repeated]] = FrameClass.REPEATED
        values, in_range = _decode(self._signals[fid], data[advancing])
        adv_class = np.where(lost > 0, FrameClass.COUNTER_JUMP, FrameClass.OK)
        status = values.get("SensorStatus") if spec.status_signal is not None else None
        not_ok = (
            np.zeros(advancing.size, dtype=bool) if status is None else in_range & (status != 0)
        )
        adv_class[not_ok] = FrameClass.STATUS_NOT_OK
        adv_class[~in_range] = FrameClass.OUT_OF_RANGE
        classes[advancing] = adv_class
        self._count(st, classes, int(lost.sum()), spec.cyclic)
        # The state after the last frame, as check_frame leaves it.
        last_segment = segment[-1]
        in_last = valid[segment[valid] == last_segment]
        if in_last.size:
            st.last = int(counter[in_last[-1]])
        elif last_segment > 0:
            st.last = None
        st.rejected = rejected_left
        accepted = (adv_class == FrameClass.OK) | (adv_class == FrameClass.COUNTER_JUMP)
        return Accepted(
            frame_id=fid,
            row=rows[advancing[accepted]],
            values={k: v[accepted] for k, v in values.items()},
            status_row=rows[advancing[not_ok]],
        )

    @staticmethod
    def _lost(
        carried: int,
        early: NDArray[np.bool_],
        segment: NDArray[np.int64],
        advancing: NDArray[np.intp],
        previous: NDArray[np.int64],
        counter: NDArray[np.int64],
    ) -> tuple[NDArray[np.int64], int]:
        """Frames lost before each advancing frame, and the rejections left over at the end.

        ``lost = max(gap - r, 0)``: ``r`` frames rejected before their counter since the
        previous advancing frame of the sequence (codec's module docstring).
        """
        before = np.concatenate([[0], np.cumsum(early)])  # before[i]: early frames in [0, i)
        # Where each advancing frame's count of rejections starts: after the previous
        # advancing frame of its sequence, or at the start of its sequence.
        n = early.size
        starts = np.flatnonzero(np.diff(segment, prepend=-1))  # first row of each sequence
        from_row = starts[segment[advancing]] if advancing.size else advancing
        if advancing.size > 1:
            same = segment[advancing[1:]] == segment[advancing[:-1]]
            from_row[1:] = np.where(same, advancing[:-1] + 1, from_row[1:])
        rejected = before[advancing] - before[from_row]
        first_of_carry = (segment[advancing] == 0) & (from_row == 0)
        rejected = rejected + np.where(first_of_carry, carried, 0)
        gap = (counter[advancing] - previous - 1) % COUNTER_MODULUS
        lost = np.where(previous >= 0, np.maximum(gap - rejected, 0), 0)
        # Left at the end: rejections after the last advancing frame of the last sequence.
        last_start = int(starts[-1])
        tail_from = last_start
        if advancing.size and segment[advancing[-1]] == segment[-1]:
            tail_from = int(advancing[-1]) + 1
        left = int(before[n] - before[tail_from])
        if segment[-1] == 0 and not (advancing.size and segment[advancing[-1]] == 0):
            left += carried
        return lost, left

    def _count(self, st: object, classes: NDArray[np.int64], lost: int, cyclic: bool) -> None:
        counts = np.bincount(classes, minlength=len(FrameClass)).tolist()
        stats = st.stats  # type: ignore[attr-defined]
        for cls, count in enumerate(counts):
            stats.counts[cls] += count
            self.checker.total.counts[cls] += count
        stats.lost += lost
        if cyclic:  # as check_frame: an event message's gaps are no lost frames
            self.checker.total.lost += lost


def _signals(spec: object) -> tuple[_Sig, ...]:
    """The compiled payload signals of a message the array decoder can take."""
    sigs: tuple[_Sig, ...] = spec.signals  # type: ignore[attr-defined]
    for s in sigs:
        if s.not_available:
            raise WireError(f'signal "{s.name}" has a "not available" value: not decoded as arrays')
    return sigs


def _decode(
    sigs: tuple[_Sig, ...], data: NDArray[np.uint8]
) -> tuple[dict[str, NDArray[np.float64] | NDArray[np.int64]], NDArray[np.bool_]]:
    """Physical values of each signal of (n, 8) payloads, and which rows are in range."""
    word = np.ascontiguousarray(data).view("<u8").ravel()
    ok = np.ones(word.size, dtype=bool)
    values: dict[str, NDArray[np.float64] | NDArray[np.int64]] = {}
    for s in sigs:
        raw = ((word >> np.uint64(s.shift)) & np.uint64(s.mask)).astype(np.int64)
        if s.sign:
            raw = np.where(raw & s.sign, raw - (s.mask + 1), raw)
        if s.choices is not None:
            ok &= np.isin(raw, np.array(sorted(s.choices), dtype=np.int64))
        else:
            ok &= (raw >= s.raw_lo) & (raw <= s.raw_hi)
        if s.scaled:
            scaled = raw * s.scale
            values[s.name] = (scaled + s.offset if s.offset else scaled).astype(np.float64)
        else:
            values[s.name] = raw
    return values, ok
