"""The estimator daemon's pure core: align, bridge, estimate, judge, publish.

One direction of flow, the same for the live daemon and for log replay::

    checked sensor samples -> align by SampleIndex -> bridge short gaps
        -> one batched PCE step per sample (four corners) -> status per corner
        -> an :class:`EstimateBatch` every ``publish_every`` samples

No bus, no clock, no files: time is the sample index, so a live, a sped-up and a
replayed run of the same frames give identical estimates. The caller says when the
bus has been silent (:meth:`EstimatorPipeline.idle`), because only it has a clock.

Rules (all in samples of ``Ts``; defaults for 200 Hz):

* A sample ``k`` is processed once every corner that is not silent has delivered it,
  or once a sample ``k + bridge_samples`` has arrived (it is then overdue).
* A corner missing at ``k`` whose next sample arrives within ``bridge_samples`` is
  *bridged*: its filter state is propagated with the unsprung acceleration
  interpolated between its neighbours, and ``xi`` is not updated.
* A longer gap is a *long gap*: the corner is DEGRADED; when data resume, its filter
  restarts (``X = 0``, ``xi`` kept) and it re-settles for ``resettle_s`` without
  adapting before it counts as fresh again.
* A corner silent for more than ``silent_samples`` (100 ms) while others go on is
  DEGRADED; for more than ``fault_s`` it is FAULT, and its values are published as not
  available. A stale value is never published with a fresh status.
* A corner that has learnt nothing since the start or a RESET is INIT, its filter's first
  settling included, and its values are not available: the prior's centre is no estimate.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from can_mass.core.axles import AxlePair
from can_mass.core.corners import (
    GAP,
    RESETTLE,
    RUN,
    CornerState,
    Thresholds,
    Validity,
    judge,
    vehicle_validity,
)
from can_mass.core.estimates import (
    NO_VALUES,
    CornerEstimate,
    EstimateBatch,
    body_estimates,
    vehicle_estimate,
)
from can_mass.core.state import expect_kind, values_of
from can_mass.errors import ConfigError, InputError, StateFileError, reading_state
from can_mass.estimation import (
    VehicleConfig,
    VehicleEstimator,
    describe,
    estimator_for,
    method_of,
)
from can_mass.estimation.methods import EstimatorConfigs
from can_mass.wire.dbc import CORNERS, SAMPLE_INDEX_MODULUS, Command, EstStatus, SensorStatus

N_CORNERS = len(CORNERS)
#: Version of :meth:`EstimatorPipeline.state_dict` (2: learned values and counters only).
STATE_VERSION = 2


@dataclass(frozen=True)
class PipelineConfig:
    """How the daemon turns a stream of checked samples into published estimates.

    Parameters
    ----------
    estimator : VehicleConfig, PceMlConfig or PceConfig
        The vehicle estimator (one rigid body for the four corners: ``--model vehicle``, the
        default since issue 19, on the hmmwv of Table I), or
        the estimator of every corner (``--model corner``): PCE maximum likelihood or the
        paper's MIT rule. With ``rear_estimator``: that of the front corners.
    rear_estimator : PceMlConfig or PceConfig, optional
        The estimator of the rear corners where it differs from the front's (a vehicle
        whose axles differ, ``--model corner``: :class:`~can_mass.core.axles.AxlePair`).
    bridge_samples : int
        Longest gap [samples] bridged by interpolation; also how long a sample waits for
        a late corner (latency). 4 samples = 20 ms.
    resettle_s : float
        After a long gap or a reset: time [s] the filter runs before ``xi`` adapts again.
    silent_samples : int
        Samples without a frame after which a corner is DEGRADED (20 = 100 ms).
    fault_s : float
        Silence [s] after which a corner is FAULT and its values not available.
    init_s : float
        Adapting time [s] after a reset during which a corner reports INIT.
    publish_every : int
        Samples between published estimates (20 = 100 ms, 10 Hz).
    resync_samples : int
        A sample this far behind the expected index is not late but a restarted sender:
        the pipeline resynchronizes to it.
    """

    estimator: EstimatorConfigs | VehicleConfig = field(default_factory=VehicleConfig)
    rear_estimator: EstimatorConfigs | None = None
    bridge_samples: int = 4
    resettle_s: float = 2.0
    silent_samples: int = 20
    fault_s: float = 2.0
    init_s: float = 1.0
    publish_every: int = 20
    resync_samples: int = 200

    def __post_init__(self) -> None:
        for name in ("bridge_samples", "silent_samples", "publish_every", "resync_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} {value!r} must be an integer >= 1")
        for name in ("resettle_s", "fault_s", "init_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} {value!r} must be a finite number >= 0")
        rear = self.rear_estimator
        if rear is not None and (
            model_name(rear) != model_name(self.estimator)
            or rear.sample_time != self.estimator.sample_time
        ):
            raise ConfigError(
                f"the rear corners' estimator ({model_name(rear)}, Ts {rear.sample_time:g} s) "
                f"must be the front's method at its sample time ({model_name(self.estimator)}, "
                f"Ts {self.estimator.sample_time:g} s)"
            )
        if self.bridge_samples >= self.silent_samples:
            raise ConfigError(
                f"bridge_samples {self.bridge_samples} must be below "
                f"silent_samples {self.silent_samples}"
            )

    @property
    def sample_time(self) -> float:
        return self.estimator.sample_time

    def samples(self, seconds: float) -> int:
        return round(seconds / self.sample_time)

    def fingerprint(self) -> str:
        d = asdict(self)
        d["estimator"] = {"method": model_name(self.estimator), **self.estimator.to_dict()}
        if self.rear_estimator is None:
            del d["rear_estimator"]  # the fingerprint of a state saved before issue 19
        else:
            rear = self.rear_estimator
            d["rear_estimator"] = {"method": model_name(rear), **rear.to_dict()}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class PipelineCounters:
    """Events the pipeline saw (frame-level faults are counted by the FrameChecker)."""

    samples: int = 0
    bridged: int = 0
    long_gaps: int = 0
    late: int = 0
    duplicates: int = 0
    resyncs: int = 0
    misaligned: int = 0
    estimator_faults: int = 0
    timeouts: int = 0
    commands: int = 0
    rejected_commands: int = 0
    stuck_sensors: int = 0  # times a corner was found stuck (EstimatorDiag.StuckSensor)
    sensor_inconsistent: int = 0  # a corner newly found inconsistent (vehicle estimator)
    model_misfit: int = 0  # the model newly found not to fit the data (vehicle estimator)


@dataclass(slots=True)
class BufferedSample:
    """The frames of one SampleIndex that have arrived so far, per corner (``count`` of 4)."""

    present: list[bool]
    zu: list[float]  # [m/s^2]
    zs: list[float]  # [m/s^2]
    count: int = 0

    @classmethod
    def empty(cls) -> BufferedSample:
        return cls([False] * N_CORNERS, [0.0] * N_CORNERS, [0.0] * N_CORNERS)


def _per_corner(values: Any) -> list[Any]:
    """An estimator's flag or value per corner: the vehicle estimator has one for its body."""
    out: list[Any] = np.broadcast_to(np.asarray(values), (N_CORNERS,)).tolist()
    return out


def _validity(est: Any) -> list[Validity]:
    """Each corner's validity as the estimator states it (the paper's: its std alone)."""
    converged = est.converged.tolist()
    if not hasattr(est, "ready"):
        return [Validity(c) for c in converged]
    inconsistent = getattr(est, "sensor_inconsistent", None)
    misfit = getattr(est, "model_misfit", None)
    flags = zip(
        converged,
        _per_corner(est.ready),
        _per_corner(est.excited),
        _per_corner(est.out_of_prior),
        [False] * N_CORNERS if inconsistent is None else _per_corner(inconsistent),
        [False] * N_CORNERS if misfit is None else _per_corner(misfit),
        strict=True,
    )
    return [Validity(*f) for f in flags]


def _branches(est: Any) -> list[list[float | None]]:
    """The damper branches and sensor noise per corner, or "not available" for an estimator
    without them."""
    if not hasattr(est, "damping_ext"):
        return [[None] * N_CORNERS] * 3
    noise = getattr(est, "noise_std", None)
    return [
        est.damping_ext.tolist(),
        est.damping_cmp.tolist(),
        [None] * N_CORNERS if noise is None else _per_corner(noise),
    ]


def _body_values(est: Any) -> dict[str, float]:
    """The vehicle estimator's body, for :func:`~can_mass.core.estimates.body_estimates`."""
    axle, axle_std = est.axle_load.tolist(), est.axle_load_std.tolist()
    return {
        "total_mass": est.total_mass,
        "total_mass_std": est.total_mass_std,
        "cg_from_front": est.cg_from_front,
        "cg_from_front_std": est.cg_from_front_std,
        "cg_lateral": est.cg_lateral,
        "cg_lateral_std": est.cg_lateral_std,
        "front_load": axle[0],
        "rear_load": axle[1],
        "front_load_std": axle_std[0],
        "rear_load_std": axle_std[1],
        "pitch_inertia": est.pitch_inertia,
        "roll_inertia": est.roll_inertia,
    }


def model_name(config: EstimatorConfigs | VehicleConfig) -> str:
    """``vehicle`` for the vehicle estimator, else the per-corner method (``ml``, ``paper``)."""
    return "vehicle" if isinstance(config, VehicleConfig) else method_of(config)


def describe_estimators(config: PipelineConfig) -> str:
    """One line for people: the estimator(s) ``config`` runs (the daemon's banner)."""
    est = config.estimator
    if isinstance(est, VehicleConfig):
        prior = est.profile.prior
        return (
            f"the vehicle estimator (--model vehicle): one rigid body on the {est.profile.name}, "
            f"total mass prior {prior.total_mass[0]:g}-{prior.total_mass[1]:g} kg, the centre "
            "of gravity, axle and corner loads, inertias"
        )
    line = describe(est)
    rear = config.rear_estimator
    if rear is not None and rear != est:
        line += f"; front springs {est.spring_stiffness:g}, rear {rear.spring_stiffness:g} N/m"
    return line


def corner_estimators(config: PipelineConfig) -> Any:
    """The batch of four corners ``config`` asks for: the vehicle estimator (one body), one
    per-corner estimator of four, or one of two per axle where the rear's configuration
    differs (:class:`~can_mass.core.axles.AxlePair`)."""
    if isinstance(config.estimator, VehicleConfig):
        return VehicleEstimator(config.estimator, count=N_CORNERS)
    rear = config.rear_estimator
    if rear is None or rear == config.estimator:
        return estimator_for(config.estimator, N_CORNERS)
    return AxlePair(config.estimator, rear)


class EstimatorPipeline:
    """Four corners of sprung-mass estimation driven by checked sensor samples.

    The parts, in the order of the flow: *align* (:meth:`push`, :meth:`_place`: unwrap
    SampleIndex, buffer, resynchronize), *bridge* (:meth:`_missing_input`), *estimate*
    (:meth:`_process`, :meth:`_step`: one batched step of the four corners) and *judge*
    (:func:`~can_mass.core.corners.judge`, :meth:`_make_batch`). Each corner's state is a
    :class:`~can_mass.core.corners.CornerState`.
    """

    def __init__(self, config: PipelineConfig | None = None) -> None:
        self.config = config if config is not None else PipelineConfig()
        cfg = self.config
        self.estimator = corner_estimators(cfg)
        self.limits = Thresholds(
            bridge=cfg.bridge_samples,
            silent=cfg.silent_samples,
            fault=cfg.samples(cfg.fault_s),
            resettle=cfg.samples(cfg.resettle_s),
            init=cfg.samples(cfg.init_s),
        )
        self.counters = PipelineCounters()
        #: The estimator is one rigid body (the vehicle estimator): it has a total, a CG.
        self.is_body = hasattr(self.estimator, "cg_from_front")
        self._left_out = [False] * N_CORNERS  # corners left out at the last batch
        self._misfit = False  # the model did not fit at the last batch
        self._new_stream()

    def _new_stream(self) -> None:
        """Forget the stream: the next frame is the first one, every corner in GAP."""
        self.corners = [CornerState() for _ in range(N_CORNERS)]
        self._buffer: dict[int, BufferedSample] = {}
        self._next: int | None = None  # unwrapped index of the next sample to process
        self._newest = -1
        self._elapsed = 0  # samples of sample time since the first, for time_s
        self._pending: list[EstimateBatch] = []

    # ------------------------------------------------------------------ input
    def push(
        self, corner: int, sample_index: int, zu_dd: float, zs_dd: float
    ) -> list[EstimateBatch]:
        """Hand over one accepted sensor sample; returns the batches it completes.

        Parameters
        ----------
        corner : int
            0 FL, 1 FR, 2 RL, 3 RR.
        sample_index : int
            SampleIndex as received (16 bits, wrapping).
        zu_dd, zs_dd : float
            Unsprung and sprung acceleration [m/s^2].
        """
        # Only push() fills _pending, and it empties it each time: an early return has none.
        k = self._place(sample_index, corner)
        if k is None:
            return []
        sample = self._buffer.get(k)
        if sample is None:
            sample = self._buffer[k] = BufferedSample.empty()
        if sample.present[corner]:
            self.counters.duplicates += 1
            return []
        sample.present[corner] = True
        sample.zu[corner] = zu_dd
        sample.zs[corner] = zs_dd
        sample.count += 1
        self._newest = max(self._newest, k)
        # Only a frame of the next sample, or one that makes it overdue, can let it go.
        nxt = self._next
        if k == nxt or (nxt is not None and self._newest - nxt > self.limits.bridge):
            self._drain()
        if not self._pending:
            return []
        out, self._pending = self._pending, []
        return out

    def sensor_status(self, corner: int, status: int) -> None:
        """A frame whose SensorStatus is not OK: no sample, but the corner's health.

        SATURATED makes the corner DEGRADED until it has re-settled; FAULT makes it FAULT
        until good frames return.
        """
        state = self.corners[corner]
        if status in (SensorStatus.FAULT, SensorStatus.NOT_AVAILABLE):
            state.sensor_fault = True
        elif self._next is not None:
            # From the sample being processed: the frame's own index may be anywhere.
            until = self._next + self.limits.resettle
            state.degraded_until = max(state.degraded_until, until)

    def command(self, command: int, corner_mask: int) -> bool:
        """Apply an EstimatorCmd; False (and counted) when it is not a valid command."""
        sel = [bool(corner_mask >> c & 1) for c in range(N_CORNERS)]
        if command not in (Command.RESET, Command.HOLD, Command.RESUME) or not any(sel):
            self.counters.rejected_commands += 1
            return False
        self.counters.commands += 1
        chosen = [state for state, on in zip(self.corners, sel, strict=True) if on]
        if command == Command.RESET:
            self.estimator.reset(np.array(sel))
            for state in chosen:
                state.reset(self.limits.resettle)
        else:
            for state in chosen:
                state.hold = command == Command.HOLD
        return True

    def idle(self, silent_s: float) -> EstimateBatch | None:
        """The bus has carried no sensor frame for ``silent_s`` seconds (caller's clock).

        Returns the last estimates re-judged for the silence (DEGRADED after
        ``silent_samples``, FAULT after ``fault_s``), or None before the first sample of
        this run (a resumed daemon too: see :mod:`can_mass.core.state`).
        """
        if self._next is None:
            return None
        # Rounded up: a silence just over 100 ms must already count as over 100 ms.
        extra = max(0, math.ceil(silent_s / self.config.sample_time - 1e-9))
        return self._make_batch(self._next - 1, extra_silence=extra)

    # ------------------------------------------------------------------ alignment
    def _place(self, sample_index: int, corner: int) -> int | None:
        """Unwrap a 16-bit SampleIndex near the expected one; None if it is not placed.

        A frame far behind or far ahead of the expected index means that a sender (or
        this daemon, resumed from a saved state) restarted. The pipeline resynchronizes
        only when two corners agree on the new index (one, if only one corner is alive):
        a single sensor module that rebooted must not take the other three with it. Its
        frames are dropped (``misaligned``) until it agrees with the others again.
        """
        if self._next is None:
            self._start(sample_index)
            return sample_index
        half = SAMPLE_INDEX_MODULUS // 2
        delta = (sample_index - self._next + half) % SAMPLE_INDEX_MODULUS - half
        k = self._next + delta
        if -self.config.resync_samples <= delta < 0:
            self.counters.late += 1
            return None
        if 0 <= delta <= self.limits.fault:
            return k
        if not self._agreed(corner, k):
            self.counters.misaligned += 1
            return None
        # Process what is buffered, then move to the new index instead of stepping
        # through the void between them.
        self._flush()
        shift = k - self._next
        if delta < 0:
            self._resync(k)
        else:
            self._jump(k)
        for state in self.corners:
            if state.degraded_until >= 0:
                state.degraded_until += shift
        return k

    def _start(self, k: int) -> None:
        self._next = k
        self._newest = k - 1
        # Every corner counts as heard just before the first sample, so none is taken
        # for silent (and skipped) while the first frames of all four arrive.
        for state in self.corners:
            state.last_k = k - 1

    def _agreed(self, corner: int, k: int) -> bool:
        """Record a far-off index from ``corner``; True once enough corners agree on it."""
        assert self._next is not None
        self.corners[corner].far_index = k
        window = self.config.bridge_samples + 1
        agreeing = sum(
            1 for s in self.corners if s.far_index is not None and abs(s.far_index - k) <= window
        )
        alive = sum(1 for s in self.corners if self._next - s.last_k <= self.limits.fault)
        if agreeing >= (2 if alive >= 2 else 1):
            for state in self.corners:
                state.far_index = None
            return True
        return False

    def _resync(self, k: int) -> None:
        self._flush()
        self.counters.resyncs += 1
        self._next = k
        self._newest = k - 1
        self._elapsed += 1
        for state in self.corners:
            state.mode = GAP
            state.last_k = k - 1

    def _jump(self, k: int) -> None:
        assert self._next is not None
        self._elapsed += k - self._next
        self._next = k
        self._newest = max(self._newest, k - 1)
        for state in self.corners:
            if state.mode is not GAP:
                state.mode = GAP
                self.counters.long_gaps += 1
            # As at the start: wait for every corner's first frame after the jump.
            state.last_k = k - 1

    def _flush(self) -> None:
        """Process every buffered sample, whatever is missing."""
        while self._buffer:
            self._newest = max(self._buffer)
            self._drain(force=True)

    def _drain(self, force: bool = False) -> None:
        silent = self.limits.silent
        while self._next is not None and self._next <= self._newest:
            k = self._next
            sample = self._buffer.get(k)
            # Overdue once a sample beyond the bridge window has arrived: a corner missing
            # then cannot be bridged any more, so it is processed without it.
            if not (force or self._newest - k > self.limits.bridge):
                # Not overdue: wait until every corner that is not silent has delivered it.
                if sample is None:
                    break
                if sample.count < N_CORNERS and not all(
                    sample.present[c] or k - state.last_k > silent
                    for c, state in enumerate(self.corners)
                ):
                    break
            if sample is None:
                sample = BufferedSample.empty()
            else:
                del self._buffer[k]
            batch = self._process(k, sample)
            if batch is not None:
                self._pending.append(batch)

    # ------------------------------------------------------------------ estimation
    def _process(self, k: int, sample: BufferedSample) -> EstimateBatch | None:
        present, zu = sample.present, sample.zu
        u = zu.copy()  # the input of a present corner is its own sample
        adapt = [False] * N_CORNERS
        restart = [False] * N_CORNERS
        resettle = self.limits.resettle
        for c, state in enumerate(self.corners):
            if present[c]:
                state.watch(zu[c], sample.zs[c])
                restart[c] = state.heard(k, zu[c], resettle)
                adapt[c] = state.mode is RUN and not state.hold  # HOLD: no update
            else:
                u[c] = self._missing_input(c, k)
        if any(restart):
            self.estimator.restart_filter(np.array(restart))
        adapted = self._step(u, sample.zs, adapt)
        for c, state in enumerate(self.corners):
            if adapted[c]:
                state.adapted += 1
            if present[c] and state.mode is RESETTLE:
                state.settled_one()
        self.counters.samples += 1
        publish = self._elapsed % self.config.publish_every == 0
        self._elapsed += 1
        self._next = k + 1
        return self._make_batch(k) if publish else None

    def _missing_input(self, corner: int, k: int) -> float:
        """The unsprung input of a corner whose sample ``k`` is missing [m/s^2].

        Bridged (interpolated to its next sample) when that one arrives within
        ``bridge_samples``; otherwise the corner has a long gap and its last input is held.
        """
        state = self.corners[corner]
        gap = k - state.last_k
        if gap > self.limits.silent and not state.timed_out:
            state.timed_out = True
            self.counters.timeouts += 1
        if state.mode is RUN:
            after = self._next_present(corner, k)
            if after is not None and after - state.last_k <= self.limits.bridge + 1:
                frac = gap / (after - state.last_k)
                nxt = self._buffer[after].zu[corner]
                self.counters.bridged += 1
                return state.last_u + frac * (nxt - state.last_u)
            state.mode = GAP
            self.counters.long_gaps += 1
        # Long gap: the filter runs on with the last input; it restarts on resumption.
        return state.last_u

    def _next_present(self, corner: int, k: int) -> int | None:
        for j in range(k + 1, k + self.limits.bridge + 1):
            sample = self._buffer.get(j)
            if sample is not None and sample.present[corner]:
                return j
        return None

    def _step(self, u: list[float], z: list[float], adapt: list[bool]) -> list[bool]:
        """One estimator step of the four corners; returns which corners adapted."""
        try:
            self.estimator.step(u, z, adapt=None if all(adapt) else np.array(adapt))
        except InputError:
            # An update that would not be finite (only absurd gains or ranges get here;
            # the estimator has kept its state): propagate the filters, adapt nothing.
            self.counters.estimator_faults += 1
            try:
                self.estimator.step(u, z, adapt=np.zeros(N_CORNERS, dtype=bool))
            except InputError:
                pass  # inputs no estimator takes (not from the wire: its range is +-164)
            return [False] * N_CORNERS
        return adapt

    # ------------------------------------------------------------------ judgement
    def _make_batch(self, k: int, extra_silence: int = 0) -> EstimateBatch:
        est = self.estimator
        values = list(
            zip(
                est.mass.tolist(),
                est.damping.tolist(),
                est.mass_std.tolist(),
                *_branches(est),
                strict=True,
            )
        )
        corners = []
        stuck, judged = vehicle_validity(self.corners, _validity(est))
        for c, (state, validity) in enumerate(zip(self.corners, judged, strict=True)):
            if stuck[c]:
                status = EstStatus.FAULT
                if not state.stuck_counted:
                    state.stuck_counted = True
                    self.counters.stuck_sensors += 1
            else:
                status = judge(state, k, self.limits, validity, extra_silence)
            if status in NO_VALUES:
                corners.append(CornerEstimate(c, status, None, None, None))
            else:
                corners.append(CornerEstimate(c, status, *values[c]))
        time_s = (self._elapsed - 1 + extra_silence) * self.config.sample_time
        if not self.is_body:
            return EstimateBatch(time_s, k, tuple(corners), vehicle_estimate(corners))
        left_out = [v.sensor_inconsistent for v in judged]
        # Counted when a corner is newly named: the same at the same samples in the
        # streaming and the bulk pipelines, which publish at the same samples.
        self.counters.sensor_inconsistent += sum(
            now and not before for now, before in zip(left_out, self._left_out, strict=True)
        )
        self._left_out = left_out
        misfit = judged[0].model_misfit  # the vehicle's: the same on every corner
        self.counters.model_misfit += int(misfit and not self._misfit)
        self._misfit = misfit
        vehicle, body = body_estimates(corners, left_out, _body_values(est))
        return EstimateBatch(time_s, k, tuple(corners), vehicle, body)

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """What was learned (JSON-friendly); see :mod:`can_mass.core.state` for the choice."""
        return {
            "kind": "EstimatorPipeline",
            "version": STATE_VERSION,
            "fingerprint": self.config.fingerprint(),
            "estimator": self.estimator.state_dict(),
            "adapted": [state.adapted for state in self.corners],
            "counters": asdict(self.counters),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the learned values of :meth:`state_dict`; StateFileError if it does not fit.

        Everything else starts afresh, as at a first start: the next frame is the first
        of a stream, every filter restarts and re-settles, and no HOLD is in force.
        """
        state = expect_kind(state, "EstimatorPipeline", "state is not an EstimatorPipeline state")
        if state.get("fingerprint") != self.config.fingerprint():
            raise StateFileError(
                f"state was saved with configuration {state.get('fingerprint')}, "
                f"this daemon has {self.config.fingerprint()}"
            )
        with reading_state("state"):
            adapted = values_of(state, "adapted", int, N_CORNERS)
            counters = PipelineCounters(**{k: int(v) for k, v in state["counters"].items()})
            estimator = corner_estimators(self.config)
            estimator.load_state_dict(state["estimator"])
        self._new_stream()
        self.estimator = estimator
        self.counters = counters
        for corner, n in zip(self.corners, adapted, strict=True):
            corner.adapted = n
