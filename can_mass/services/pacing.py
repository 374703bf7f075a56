"""Never send a message more often than its ICD cycle, whatever arrives (issue 11).

The node publishes on sample time: every 20 samples, an estimate batch. Samples that
arrive faster than real time (a bridge loop, a spoofer, a sender catching up) would make
it publish faster than the ICD's 100 ms: in a storm of 10 000 frames/s the daemon sent
40 000 MassEst frames in 15 s against 40 per second. :class:`SendPacer` holds each message
(each page of EstimatorDiag, each corner's DamperEst) to its cycle with a token bucket of
:func:`burst` frames, so over any window of ``T`` seconds a message goes out at most
``T / cycle + burst`` times; the burst absorbs the jitter of a live stream (a batch a few
ms early is not delayed) and a daemon catching up after a stall: :data:`BURST_S` of the
message's ICD cycles, at least :data:`BURST` frames (MassEst 10, EstimatorDiag 2). With 2
for every message, a loaded machine (load 8 on 2 cores) held back 13 % of the estimates of
a 5x sped-up drive that main sent in full (tests/commands/test_processes.py).
A frame held back waits for its turn, and a newer frame of the same message replaces it:
receivers always get the newest estimate, at the ICD's rate, and see the frames skipped
as a counter jump.
"""

from __future__ import annotations

import can

from can_mass.errors import ConfigError
from can_mass.wire.dbc import DAMPER_EST_ID, ESTIMATOR_DIAG_ID, MESSAGE_IDS, cycle_time_s

#: Fewest frames of one message that may go out back to back (then one per cycle).
BURST = 2.0
#: ICD time [s] of frames that may go out back to back, when that is more than BURST.
BURST_S = 1.0


def burst(nominal_cycle_s: float) -> float:
    """Frames of a message of this ICD cycle [s] that may go out back to back."""
    return max(BURST, BURST_S / nominal_cycle_s)
#: Messages of several frames per cycle, told apart by bits 12-15 (DiagPage, Corner).
_SUB_FRAMED = frozenset({ESTIMATOR_DIAG_ID, DAMPER_EST_ID})


def _key(frame: can.Message) -> tuple[int, int]:
    """A message, or one frame of a message of several per cycle (its bits 12-15)."""
    fid = frame.arbitration_id
    sub = frame.data[1] >> 4 if fid in _SUB_FRAMED and len(frame.data) > 1 else 0
    return fid, sub


class SendPacer:
    """Token buckets per message; see the module docstring. Times [s] are the caller's.

    Parameters
    ----------
    speedup : float
        The sensors run this many times faster than real time (a simulator's
        ``--speedup``): each message may go out ``speedup`` times per ICD cycle.
    """

    def __init__(self, speedup: float = 1.0) -> None:
        if not (isinstance(speedup, int | float) and 0 < speedup < float("inf")):
            raise ConfigError(f"send speed-up {speedup!r} must be a finite number > 0")
        self._cycle: dict[int, float] = {}
        self._burst: dict[int, float] = {}
        for name, fid in MESSAGE_IDS.items():
            cycle = cycle_time_s(name)
            if cycle:
                self._cycle[fid] = cycle / speedup
                self._burst[fid] = burst(cycle)
        self._tokens: dict[tuple[int, int], float] = {}
        self._stamp: dict[tuple[int, int], float] = {}
        self._held: dict[tuple[int, int], can.Message] = {}
        #: Frames replaced by a newer one of the same message before their turn came.
        self.skipped = 0

    def offer(self, frame: can.Message, now: float) -> bool:
        """True: send ``frame`` now. False: it is held (see :meth:`due`)."""
        cycle = self._cycle.get(frame.arbitration_id)
        if cycle is None:  # an event message: not paced
            return True
        key = _key(frame)
        if key in self._held:
            self.skipped += 1
            self._held[key] = frame
            return False
        if self._take(key, cycle, now):
            return True
        self._held[key] = frame
        return False

    def due(self, now: float) -> list[can.Message]:
        """The held frames whose turn has come (to send now)."""
        if not self._held:
            return []
        out = []
        for key, frame in list(self._held.items()):
            if self._take(key, self._cycle[key[0]], now):
                del self._held[key]
                out.append(frame)
        return out

    @property
    def held(self) -> int:
        """Frames waiting for their turn."""
        return len(self._held)

    def _take(self, key: tuple[int, int], cycle: float, now: float) -> bool:
        last = self._stamp.get(key)
        top = self._burst[key[0]]
        tokens = top if last is None else self._tokens[key] + (now - last) / cycle
        tokens = min(top, tokens)
        self._stamp[key] = now
        if tokens >= 1.0:
            self._tokens[key] = tokens - 1.0
            return True
        self._tokens[key] = tokens
        return False


__all__ = ["BURST", "BURST_S", "SendPacer", "burst"]
