"""One corner's place in the pipeline: its mode, what it last sent, and its status.

A corner is in one of three modes (:class:`Mode`):

* ``RUN``: frames arrive; the estimator adapts (unless HOLD);
* ``GAP``: a gap too long to bridge, or no frame yet; the filter runs on with the last
  input and restarts when frames resume;
* ``RESETTLE``: frames are back (or a RESET came); the filter runs for ``resettle``
  samples without adapting, so its transient does not teach ``xi`` a wrong mass.

:func:`judge` turns a corner's state into the :class:`~can_mass.wire.dbc.EstStatus` it
publishes. All times are in samples of ``Ts``; nothing here knows a clock.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

from can_mass.wire.dbc import EstStatus


class Mode(enum.Enum):
    """What a corner's filter is doing (see the module docstring)."""

    RUN = "run"
    GAP = "gap"
    RESETTLE = "resettle"


#: Samples (1 s) a signal must stay exactly the same to count as stuck.
STUCK_SAMPLES = 200

# Module globals for the per-sample code: an attribute of an Enum class costs some 70 ns
# a look-up here, a global a few (the trick of wire/codec.py's frame classes).
RUN, GAP, RESETTLE = Mode.RUN, Mode.GAP, Mode.RESETTLE


@dataclass(frozen=True)
class Thresholds:
    """The pipeline's time limits in samples (from :class:`~can_mass.core.pipeline.PipelineConfig`).

    Attributes
    ----------
    bridge : int
        Longest gap bridged by interpolation.
    silent : int
        Silence after which a corner is DEGRADED.
    fault : int
        Silence after which a corner is FAULT.
    resettle : int
        Samples a filter runs without adapting after a long gap or a reset.
    init : int
        Adapting samples after a reset during which a corner reports INIT.
    """

    bridge: int
    silent: int
    fault: int
    resettle: int
    init: int


@dataclass(slots=True)
class CornerState:
    """Everything the pipeline keeps about one corner between samples.

    Attributes
    ----------
    last_k : int
        Unwrapped SampleIndex of the corner's last sample.
    last_u : float
        Its unsprung acceleration [m/s^2] (the input held through a long gap).
    mode : Mode
    resettle_left : int
        Samples still to run in ``RESETTLE``.
    adapted : int
        Samples adapted since the last RESET (decides INIT).
    hold : bool
        EstimatorCmd HOLD is in force.
    sensor_fault : bool
        The sensor reported FAULT or NOT_AVAILABLE; cleared by its next good sample.
    degraded_until : int
        The corner is DEGRADED before this sample (after a SATURATED report); -1: never.
    timed_out : bool
        The current silence has already been counted as a timeout.
    far_index : int or None
        A far-off SampleIndex this corner sent, waiting for a second corner to agree.
    last_zu, last_zs : float
        The corner's last sample [m/s^2], for :meth:`watch` (NaN before the first).
    same_for : int
        Samples in a row in which one of the two signals has not moved (a stuck sensor
        when it reaches :data:`STUCK_SAMPLES`).
    stuck_counted : bool
        This stuck stretch has been counted (StuckSensor).
    """

    last_k: int = -(10**9)
    last_u: float = 0.0
    mode: Mode = GAP
    resettle_left: int = 0
    adapted: int = 0
    hold: bool = False
    sensor_fault: bool = False
    degraded_until: int = -1
    timed_out: bool = False
    far_index: int | None = None
    last_zu: float = math.nan
    last_zs: float = math.nan
    same_zu: int = 0
    same_zs: int = 0
    stuck_counted: bool = False

    def watch(self, zu_dd: float, zs_dd: float) -> None:
        """Follow the corner's signals: how long each has stayed exactly the same."""
        self.same_zu = self.same_zu + 1 if zu_dd == self.last_zu else 0
        self.same_zs = self.same_zs + 1 if zs_dd == self.last_zs else 0
        self.last_zu, self.last_zs = zu_dd, zs_dd
        if not self.stuck:
            self.stuck_counted = False

    @property
    def stuck(self) -> bool:
        """One of its signals has not moved for :data:`STUCK_SAMPLES` samples: no sensor
        on a moving vehicle reads exactly the same value for 1 s (the wire's resolution
        is 0.005 m/s^2), a stuck or dead one does (issue 21)."""
        return max(self.same_zu, self.same_zs) >= STUCK_SAMPLES

    def heard(self, k: int, zu_dd: float, resettle: int) -> bool:
        """Take the corner's sample ``k``; True when its filter must restart first."""
        self.sensor_fault = False
        restart = self.mode is GAP
        if restart:
            self.resettle_for(resettle)
        self.last_k = k
        self.last_u = zu_dd
        self.timed_out = False
        return restart

    def resettle_for(self, samples: int) -> None:
        self.mode = RESETTLE
        self.resettle_left = samples

    def settled_one(self) -> None:
        """One sample of the corner's own has gone through the filter."""
        if self.mode is RESETTLE:
            self.resettle_left -= 1
            if self.resettle_left <= 0:
                self.mode = RUN

    def reset(self, resettle: int) -> None:
        """EstimatorCmd RESET: back to the prior, HOLD lifted, re-settle if it is running."""
        self.adapted = 0
        self.hold = False
        if self.mode is not GAP:
            self.resettle_for(resettle)


@dataclass(frozen=True, slots=True)
class Validity:
    """What the estimator says of one corner's estimate (see ``PceMlEstimator``).

    Attributes
    ----------
    converged : bool
        Its std is small enough (and, for PCE-ML, nothing is being verified).
    ready : bool
        It has learnt enough to give an estimate at all.
    excited : bool
        The road excites the suspension; False: parked, nothing is learnt (HOLD).
    out_of_prior : bool
        The mass lies beyond the prior; the value is the prior's edge.
    sensor_inconsistent : bool
        The vehicle estimator found this corner's sensor at odds with the rigid body of the
        other three, and left it out (issue 19).
    model_misfit : bool
        The vehicle estimator's residual-misfit test found that its model does not fit the
        data (a wrong spring law, sensor gain or profile; issue 20): the estimate is DEGRADED.
    """

    converged: bool
    ready: bool = True
    excited: bool = True
    out_of_prior: bool = False
    sensor_inconsistent: bool = False
    model_misfit: bool = False


def judge(
    corner: CornerState, k: int, limits: Thresholds, validity: Validity, extra_silence: int = 0
) -> EstStatus:
    """The status a corner publishes at sample ``k``.

    In this order: FAULT (sensor fault, silent too long; a stuck sensor is judged by
    :func:`vehicle_validity`), DEGRADED (a gap, silent, a saturated sensor, a mass beyond
    the prior, or a sensor the vehicle estimator found inconsistent with the others: never
    a silent wrong value), HOLD (by
    command), INIT (too little learnt), HOLD (parked: nothing is learnt), CONVERGED or
    CONVERGING.

    Parameters
    ----------
    corner : CornerState
    k : int
        Unwrapped index of the sample published.
    limits : Thresholds
    validity : Validity
        The estimator's own verdict for this corner.
    extra_silence : int
        Samples of bus silence after ``k`` (the caller's clock; see ``idle``).
    """
    silence = k - corner.last_k + extra_silence
    if corner.sensor_fault or silence > limits.fault:
        return EstStatus.FAULT
    # A filter settling after a start or a RESET, with nothing learnt, is INIT (ICD): it
    # has no estimate to call degraded. Re-settling after a gap or a restart from a state
    # file is DEGRADED: there an estimate exists and is not fresh.
    first_settle = corner.mode is RESETTLE and corner.adapted == 0
    stale = (corner.mode is not RUN and not first_settle) or silence > limits.silent
    # validity.sensor_inconsistent: the vehicle estimator's sensor check named this corner;
    # validity.model_misfit: its model does not fit the data (issue 20).
    flagged = validity.sensor_inconsistent or validity.model_misfit
    if stale or corner.degraded_until > k or validity.out_of_prior or flagged:
        return EstStatus.DEGRADED
    if corner.hold:
        return EstStatus.HOLD
    if first_settle or corner.adapted < limits.init or not validity.ready:
        return EstStatus.INIT
    if not validity.excited:
        return EstStatus.HOLD
    return EstStatus.CONVERGED if validity.converged else EstStatus.CONVERGING


def vehicle_validity(
    corners: list[CornerState], validity: list[Validity]
) -> tuple[list[bool], list[Validity]]:
    """The four corners judged together: which are stuck, and the validity to judge by.

    A corner whose sensor is stuck (:attr:`CornerState.stuck`) while another corner is
    excited is FAULT: on a moving vehicle its quiet is the sensor's, not the road's
    (issue 21: a stuck FL read as parked). And a vehicle is parked only when all four
    axles are quiet: a quiet corner beside excited ones is judged as excited (its
    estimate stands as it is; the estimator learns only from excited data anyway).

    Returns
    -------
    stuck : list of bool
        Per corner: FAULT for a stuck sensor.
    validity : list of Validity
        Per corner: ``validity`` with ``excited`` True when any corner is excited.
    """
    excited = [v.excited for v in validity]
    moving = any(excited)
    stuck = [
        state.stuck and any(e for j, e in enumerate(excited) if j != c)
        for c, state in enumerate(corners)
    ]
    judged = [v if v.excited or not moving else replace(v, excited=True) for v in validity]
    return stuck, judged
