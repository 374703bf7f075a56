"""Sensor samples that pass E2E but cannot be physical, and a second sender on one ID.

E2E (CRC-8, counter) says a frame was not damaged; it says nothing of whether the value
could come from a suspension, nor of who sent it. Two checks stand between the frame
checker and the pipeline (issue 11):

* **Plausibility** (:class:`PlausibilityLimits`): an acceleration beyond ``max_accel``
  (default 80 m/s^2, half the wire's full scale: the calibrated off-road drive peaks at
  47 m/s^2 on the axle) or a change from the corner's previous sample beyond ``max_step``
  in one 5 ms sample (default 100 m/s^2, a jerk of 20 000 m/s^3; a class E road at
  25 m/s makes 69) is *implausible*: counted, dropped, never estimated from.
* **A second sender** (:class:`SenderWatch`): one sensor module sends SampleIndex
  +1 per frame and a new E2E counter every frame. A frame whose counter repeats the
  previous one's with *another payload*, or whose SampleIndex does not step forward
  (a sender that restarts steps back once, two interleaved senders at every other
  frame), is evidence of a second sender on the ID. Three pieces of evidence within
  ``window`` frames of the ID and the corner is taken over: FAULT, its samples
  dropped, until ``window`` frames pass without evidence.

No bus, no clock: frames and samples are the only time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from can_mass.errors import ConfigError
from can_mass.wire.dbc import SAMPLE_INDEX_MODULUS

#: Evidence of a second sender needed within a window before the corner is FAULT.
EVIDENCE_TO_FAULT = 3


@dataclass(frozen=True)
class PlausibilityLimits:
    """What a suspension accelerometer can report.

    Parameters
    ----------
    max_accel : float
        Largest plausible magnitude of either acceleration [m/s^2].
    max_step : float
        Largest plausible change of either acceleration between consecutive samples
        (5 ms) [m/s^2].
    """

    max_accel: float = 80.0
    max_step: float = 100.0

    def __post_init__(self) -> None:
        for name in ("max_accel", "max_step"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} {value!r} must be a finite number > 0 [m/s^2]")


class PlausibilityFilter:
    """Judges each corner's samples against :class:`PlausibilityLimits`.

    Parameters
    ----------
    limits : PlausibilityLimits
    n_corners : int
    """

    def __init__(self, limits: PlausibilityLimits, n_corners: int) -> None:
        self.limits = limits
        self.implausible = 0
        # The last plausible sample of each corner: (SampleIndex, zu, zs).
        self._last: list[tuple[int, float, float] | None] = [None] * n_corners

    def plausible(self, corner: int, sample_index: int, zu: float, zs: float) -> bool:
        """True if the sample may go to the estimator; False (and counted) if not."""
        bound = self.limits.max_accel
        ok = -bound <= zu <= bound and -bound <= zs <= bound
        last = self._last[corner]
        if ok and last is not None and (sample_index - last[0]) % SAMPLE_INDEX_MODULUS == 1:
            step = self.limits.max_step
            ok = abs(zu - last[1]) <= step and abs(zs - last[2]) <= step
        if not ok:
            self.implausible += 1
            return False
        self._last[corner] = (sample_index, zu, zs)
        return True


class SenderWatch:
    """Evidence of a second sender on one sensor ID (see the module docstring).

    Parameters
    ----------
    window : int
        Frames of the ID within which :data:`EVIDENCE_TO_FAULT` pieces of evidence take
        the corner over, and without evidence before it is released (200 = 1 s).
    """

    def __init__(self, window: int = 200) -> None:
        self.window = window
        self.evidence = 0
        #: Accepted frames dropped because the ID was taken over (EstimatorDiag.SecondSender).
        self.dropped = 0
        self._frames = 0
        self._last_data: bytes | None = None
        self._last_index: int | None = None
        self._recent: list[int] = []  # frame numbers of the latest evidence
        self.taken_over = False

    def repeated(self, data: bytes) -> None:
        """A frame the checker dropped as a repeat of the previous counter."""
        self._frames += 1
        if self._last_data is not None and data != self._last_data:
            self._note()
        self._update_state()

    def sample(self, data: bytes, sample_index: int) -> bool:
        """An accepted frame; True while the ID is taken over (its sample not to be used)."""
        self._frames += 1
        self._last_data = data
        last, self._last_index = self._last_index, sample_index
        if last is not None:
            half = SAMPLE_INDEX_MODULUS // 2
            delta = (sample_index - last + half) % SAMPLE_INDEX_MODULUS - half
            if delta <= 0:
                self._note()
        taken = self._update_state()
        self.dropped += taken
        return taken

    def _note(self) -> None:
        self.evidence += 1
        self._recent = [*self._recent[-(EVIDENCE_TO_FAULT - 1) :], self._frames]

    def _update_state(self) -> bool:
        recent = self._recent
        newest = recent[-1] if recent else None
        if len(recent) >= EVIDENCE_TO_FAULT and self._frames - recent[0] <= self.window:
            self.taken_over = True
        elif self.taken_over and newest is not None and self._frames - newest > self.window:
            self.taken_over = False
        return self.taken_over


__all__ = ["EVIDENCE_TO_FAULT", "PlausibilityFilter", "PlausibilityLimits", "SenderWatch"]
