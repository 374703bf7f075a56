"""The estimator node: CAN frames in, CAN frames out, for the daemon and for replay alike.

    can.Message -> FrameChecker (E2E, counter, DLC, range, status)
                -> SenderWatch, PlausibilityFilter (a second sender, implausible samples)
                   EstimatorCmd: CommandAuthenticator (MAC, freshness; ICD v1.2)
                -> EstimatorPipeline (align, bridge, PCE step, status)
                -> Encoder -> MassEst_* + VehicleMass (every 100 ms of sample time)
                              DamperEst, EstimatorDiag (every 1 s of sample time)
                              the vehicle estimator's (ICD v1.3): VehicleCg, AxleLoad
                              (100 ms), VehicleInertia and EstimatorDiag page 6 (1 s)
                -> with J1939 (optional): VW front/rear + CVW (every 1 s of sample
                   time, and in answer to a PGN 59904 Request; core/j1939.py)

The node has no bus and no clock of its own: the caller hands it each frame with the
time it arrived (``now``, seconds on any monotonic clock) and calls :meth:`tick` now
and then. ``now`` only decides what happens while the sensors are silent; estimates
depend on the frames alone, so the live daemon and ``can-mass replay`` give identical
numbers for the same frames.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import can

from can_mass.core.estimates import BodyEstimate, EstimateBatch
from can_mass.core.j1939 import J1939Publisher
from can_mass.core.pipeline import EstimatorPipeline, PipelineConfig
from can_mass.core.plausibility import PlausibilityFilter, PlausibilityLimits, SenderWatch
from can_mass.core.state import count_of, expect_kind, values_of
from can_mass.errors import StateFileError, reading_state
from can_mass.wire.bus import CanFilter, exact_filters
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass, diag_counters
from can_mass.wire.dbc import (
    AXLE_LOAD_NAME,
    BODY_MESSAGE_IDS,
    DAMPER_EST_NAME,
    ESTIMATOR_CMD_ID,
    ESTIMATOR_DIAG_NAME,
    MASS_EST_NAMES,
    SAMPLE_PERIOD_S,
    SUSP_ACCEL_IDS,
    SUSP_ACCEL_NAMES,
    VEHICLE_CG_NAME,
    VEHICLE_INERTIA_NAME,
    VEHICLE_MASS_NAME,
    SensorStatus,
    cycle_time_s,
    signal_range,
)
from can_mass.wire.e2e import COUNTER_MAX, COUNTER_MODULUS
from can_mass.wire.j1939 import request_filters
from can_mass.wire.secoc import CommandAuthenticator

#: Sensor silence [s] after which the node re-publishes its estimates as stale.
IDLE_AFTER_S = 0.1
#: Estimate batches between EstimatorDiag cycles (10 x 100 ms = 1 s).
DIAG_EVERY = 10
#: The messages the node sends, whose E2E counters a saved state carries on.
_SENT_NAMES = (
    *MASS_EST_NAMES,
    DAMPER_EST_NAME,
    VEHICLE_MASS_NAME,
    ESTIMATOR_DIAG_NAME,
    *BODY_MESSAGE_IDS,
)


@dataclass(frozen=True)
class Published:
    """One estimate batch and the frames that carry it."""

    batch: EstimateBatch
    frames: tuple[can.Message, ...]


@dataclass(frozen=True)
class NodeOptions:
    """What a node is told besides the pipeline's configuration: the command key, whether
    to obey ICD v1 commands without one, the plausibility limits (see
    :class:`EstimatorNode`). Picklable, so that replay's workers get the same."""

    command_key: bytes | None = None
    insecure_commands: bool = False
    limits: PlausibilityLimits = field(default_factory=PlausibilityLimits)

    def node(
        self,
        config: PipelineConfig,
        keep_published: bool = True,
        j1939: J1939Publisher | None = None,
    ) -> EstimatorNode:
        return EstimatorNode(
            config,
            keep_published,
            j1939,
            command_key=self.command_key,
            insecure_commands=self.insecure_commands,
            limits=self.limits,
        )


class EstimatorNode:
    """Frames in, frames out. See the module docstring.

    Parameters
    ----------
    config : PipelineConfig, optional
    keep_published : bool
        Keep every published batch for :meth:`take_published` (replay, tests).
    j1939 : J1939Publisher, optional
        Also send the J1939 weight messages (``--j1939``).
    command_key : bytes, optional
        The 16-byte EstimatorCmd key (ICD v1.2): only commands with a right MAC and a
        fresh freshness value are obeyed. Without one every command is refused and
        counted, unless ``insecure_commands``.
    insecure_commands : bool
        Obey unauthenticated (ICD v1) commands when there is no key: bench use only.
    limits : PlausibilityLimits, optional
        What a sensor sample may be (:mod:`can_mass.core.plausibility`).
    """

    def __init__(
        self,
        config: PipelineConfig | None = None,
        keep_published: bool = True,
        j1939: J1939Publisher | None = None,
        *,
        command_key: bytes | None = None,
        insecure_commands: bool = False,
        limits: PlausibilityLimits | None = None,
    ) -> None:
        self.pipeline = EstimatorPipeline(config)
        self.j1939 = j1939
        # Replay and tests read what was published; the daemon only sends it.
        self.keep_published = keep_published
        self.authenticator = None if command_key is None else CommandAuthenticator(command_key)
        self.insecure_commands = insecure_commands and command_key is None
        #: Commands refused: no key, a wrong MAC or a stale freshness (ICD v1.2).
        self.unauthenticated_cmds = 0
        self.plausibility = PlausibilityFilter(limits or PlausibilityLimits(), len(SUSP_ACCEL_IDS))
        self.senders = [SenderWatch() for _ in SUSP_ACCEL_IDS]
        #: Frames none of ours, by kind (in the daemon's stats line; all are in RxFrames).
        self.foreign = dict.fromkeys(
            ("error_frames", "remote_frames", "extended_frames", "unknown_id_frames"), 0
        )
        self.checker = FrameChecker(ids=(*SUSP_ACCEL_IDS, ESTIMATOR_CMD_ID))
        self.encoder = Encoder()
        self._corner_of = {fid: i for i, fid in enumerate(SUSP_ACCEL_IDS)}
        self.overruns = 0
        self.published: list[Published] = []  # drained by the caller
        self._last_sensor_at: float | None = None
        self._last_idle_at: float | None = None
        self._last_idle_diag_at: float | None = None
        self._last_publish_at: float | None = None
        self._started_at: float | None = None
        self._last_frame_at: dict[int, float] = {}
        self._reset_after = {
            fid: (COUNTER_MODULUS - 0.5) * (cycle_time_s(name) or SAMPLE_PERIOD_S)
            for fid, name in zip(SUSP_ACCEL_IDS, SUSP_ACCEL_NAMES, strict=True)
        }
        self._batches = 0
        self._freshness = 0
        self._second_sender_before = 0  # counted before a restart

    def can_filters(self) -> list[CanFilter]:
        """python-can filters for exactly the frames the node takes (the kernel's, on
        SocketCAN): SuspAccel_*, EstimatorCmd, and with J1939 the Requests to it."""
        filters = exact_filters(self.checker.frame_ids)
        if self.j1939 is not None:
            filters += request_filters(self.j1939.config.source_address)
        return filters

    # ------------------------------------------------------------------ input
    def receive(self, msg: can.Message, now: float) -> list[can.Message]:
        """Check one received frame and act on it; returns the frames to send."""
        fid = msg.arbitration_id
        reset_after = self._reset_after.get(fid)
        if reset_after is not None:
            last = self._last_frame_at.get(fid)
            if last is not None and now - last > reset_after:
                # Silent for 15 cycles or more: the 0..14 counter may have come round
                # unseen, so the next frame starts a new sequence instead of being judged
                # (say, REPEATED) against a stale counter. The samples missed are in
                # the SampleIndex, and the silence in Timeouts.
                self.checker.reset(fid)
            self._last_frame_at[fid] = now
        res = self.checker.check(msg)
        if res.frame_class == FrameClass.UNKNOWN_ID:
            return self._not_ours(msg, now)
        corner = self._corner_of.get(res.frame_id)
        if corner is not None:
            values = res.values
            if values is not None:
                self._last_sensor_at = now
                self._last_idle_at = None
                return self._sample(corner, bytes(msg.data), values, now)
            if res.frame_class == FrameClass.REPEATED:
                self.senders[corner].repeated(bytes(msg.data))
            elif res.frame_class == FrameClass.STATUS_NOT_OK and res.status is not None:
                self._last_sensor_at = now
                self.pipeline.sensor_status(corner, res.status)
            return []
        if res.frame_id == ESTIMATOR_CMD_ID and res.values is not None:
            self._command(msg.data, res.values)
        return []

    def _not_ours(self, msg: can.Message, now: float) -> list[can.Message]:
        """A frame of no ICD ID: a J1939 Request for the weights (answered), or foreign."""
        if self.j1939 is not None and msg.is_extended_id:
            answer = self.j1939.answer(msg, now)
            if answer:
                return answer
        self._foreign(msg)
        return []

    def _foreign(self, msg: can.Message) -> None:
        """Count a frame that is none of ours by kind (issue 11: they showed only in RxFrames)."""
        if msg.is_error_frame:
            kind = "error_frames"
        elif msg.is_remote_frame:
            kind = "remote_frames"
        elif msg.is_extended_id:
            kind = "extended_frames"
        else:
            kind = "unknown_id_frames"
        self.foreign[kind] += 1

    def _sample(
        self, corner: int, data: bytes, values: dict[str, Any], now: float
    ) -> list[can.Message]:
        """An accepted SuspAccel frame: judged for a second sender and for plausibility."""
        index = int(values["SampleIndex"])
        zu, zs = float(values["UnsprungAccel"]), float(values["SprungAccel"])
        if self.senders[corner].sample(data, index):
            # Two senders on the ID: neither can be trusted, so the corner is FAULT
            # (SecondSender in EstimatorDiag says why) until one alone is left.
            self.pipeline.sensor_status(corner, SensorStatus.FAULT)
            return []
        if not self.plausibility.plausible(corner, index, zu, zs):
            return []
        batches = self.pipeline.push(corner, index, zu, zs)
        return self._publish(batches, now) if batches else []

    def _command(self, data: bytes | bytearray, values: dict[str, Any]) -> None:
        """An EstimatorCmd whose E2E and ranges are good: obeyed only if authentic."""
        if self.authenticator is not None:
            if self.authenticator.verify(data) is None:
                self.unauthenticated_cmds += 1
                return
        elif not self.insecure_commands:
            self.unauthenticated_cmds += 1
            return
        self.pipeline.command(int(values["Command"]), int(values["CornerMask"]))

    @property
    def last_sensor_at(self) -> float | None:
        """``now`` of the last sensor frame taken (a good sample or a sensor status), on
        the caller's clock; None before the first. Frames of other IDs do not count."""
        return self._last_sensor_at

    @property
    def second_sender_frames(self) -> int:
        """Sensor frames dropped while a second sender was on their ID (four IDs)."""
        return self._second_sender_before + sum(watch.dropped for watch in self.senders)

    @property
    def taken_over(self) -> list[bool]:
        """Per corner: a second sender is on its ID right now (the corner is FAULT)."""
        return [watch.taken_over for watch in self.senders]

    def tick(self, now: float) -> list[can.Message]:
        """What to send while the sensors are silent (the caller's clock ``now`` [s]).

        * Every 100 ms: the last estimates, re-judged for the silence (DEGRADED after
          100 ms, FAULT with values not available after 2 s), once there are estimates.
        * Every second: EstimatorDiag, whenever the sample-driven one has stopped, even
          before the first good sample (a bus of corrupt frames is then explained).
        """
        if self._started_at is None:
            self._started_at = now
        frames: list[can.Message] = []
        last = self._last_sensor_at
        silent = last is None or now - last > IDLE_AFTER_S
        if silent and (self._last_idle_at is None or now - self._last_idle_at >= IDLE_AFTER_S):
            self._last_idle_at = now
            batch = self.pipeline.idle(now - (self._started_at if last is None else last))
            if batch is not None:
                frames = self._estimate_frames(batch, now)
                if self.j1939 is not None:
                    frames.extend(self.j1939.on_batch(batch, now))
                if self.keep_published:
                    self.published.append(Published(batch, tuple(frames)))
        quiet_since = (
            self._last_publish_at if self._last_publish_at is not None else self._started_at
        )
        if now - quiet_since >= 1.0 and (
            self._last_idle_diag_at is None or now - self._last_idle_diag_at >= 1.0
        ):
            self._last_idle_diag_at = now
            frames.extend(self.diag_frames(now))
        return frames

    # ------------------------------------------------------------------ output
    def _publish(self, batches: list[EstimateBatch], now: float) -> list[can.Message]:
        out: list[can.Message] = []
        for batch in batches:
            frames = self._estimate_frames(batch, now)
            self._batches += 1
            if self._batches % DIAG_EVERY == 0:
                frames.extend(self._damper_frames(batch, now))
                if batch.body is not None:
                    frames.append(self._inertia_frame(batch.body, now))
                frames.extend(self.diag_frames(now))
            if self.j1939 is not None:
                frames.extend(self.j1939.on_batch(batch, now))
            if self.keep_published:
                self.published.append(Published(batch, tuple(frames)))
            out.extend(frames)
        self._last_publish_at = now
        return out

    def _estimate_frames(self, batch: EstimateBatch, now: float) -> list[can.Message]:
        frames = [
            self._encode_fitted(
                MASS_EST_NAMES[ce.corner],
                int(ce.status),
                {"SprungMass": ce.mass, "Damping": ce.damping, "MassStd": ce.mass_std},
                now,
            )
            for ce in batch.corners
        ]
        v = batch.vehicle
        frames.append(
            self._encode_fitted(
                VEHICLE_MASS_NAME,
                int(v.status),
                {"TotalMass": v.total_mass, "TotalMassStd": v.total_std},
                now,
                {"CornerMask": v.corner_mask},
            )
        )
        if batch.body is not None:
            frames.extend(self._body_frames(batch.body, now))
        return frames

    def _body_frames(self, body: BodyEstimate, now: float) -> list[can.Message]:
        """VehicleCg and AxleLoad of the vehicle estimator (ICD v1.3, every 100 ms)."""
        (front, rear), (front_std, rear_std) = body.axle_load, body.axle_load_std
        cg = {
            "CgFromFront": body.cg_from_front,
            "CgLateral": body.cg_lateral,
            "CgFromFrontStd": body.cg_from_front_std,
            "CgLateralStd": body.cg_lateral_std,
        }
        axles = {
            "FrontAxleLoad": front,
            "RearAxleLoad": rear,
            "FrontAxleLoadStd": front_std,
            "RearAxleLoadStd": rear_std,
        }
        return [
            self._encode_fitted(name, int(body.status), values, now)
            for name, values in ((VEHICLE_CG_NAME, cg), (AXLE_LOAD_NAME, axles))
        ]

    def _encode_fitted(
        self,
        name: str,
        status: int,
        values: dict[str, float | None],
        now: float,
        plain: dict[str, int] | None = None,
    ) -> can.Message:
        """A frame whose estimates are fitted to their signals: a 1-sigma beyond its range
        is sent as the range's top (docs/icd.md: read it as "at least"; the vehicle
        estimator's start from the whole prior), an estimate beyond it as not available;
        never a WireError from an estimate. ``plain`` signals go as they are."""
        fitted: dict[str, Any] = {"EstStatus": status, **(plain or {})}
        for signal, value in values.items():
            lo, hi = _signal_range(name, signal)
            if value is None or not math.isfinite(value):
                fitted[signal] = None
            elif lo <= value <= hi:
                fitted[signal] = value
            elif signal.endswith("Std"):
                fitted[signal] = min(max(value, lo), hi)
            else:
                fitted[signal] = None
        return self.encoder.encode(name, fitted, timestamp=now)

    def _inertia_frame(self, body: BodyEstimate, now: float) -> can.Message:
        """VehicleInertia (ICD v1.3, every second with EstimatorDiag)."""
        values = {"PitchInertia": body.pitch_inertia, "RollInertia": body.roll_inertia}
        return self._encode_fitted(VEHICLE_INERTIA_NAME, int(body.status), values, now)

    def _damper_frames(self, batch: EstimateBatch, now: float) -> list[can.Message]:
        """DamperEst of the four corners (every second, with EstimatorDiag; ICD v1.1).

        Not sent by an estimator without damper branches (the paper's method).
        """
        if all(ce.damping_ext is None for ce in batch.corners):
            return []
        return [
            self.encoder.encode(
                DAMPER_EST_NAME,
                {
                    "Corner": ce.corner,
                    "DampingExt": _on_wire(ce.damping_ext, 65534.0),
                    "DampingCmp": _on_wire(ce.damping_cmp, 65534.0),
                    "SensorNoise": _on_wire(ce.noise_std, 65.534),
                },
                timestamp=now,
            )
            for ce in batch.corners
        ]

    def diag_counters(self) -> dict[str, int]:
        """The EstimatorDiag counters, cumulative since the first start."""
        cmd = self.checker.stats(ESTIMATOR_CMD_ID)
        return diag_counters(
            self.checker.total,
            timeouts=self.pipeline.counters.timeouts,
            rejected_cmds=cmd.rejected
            + self.pipeline.counters.rejected_commands
            + self.unauthenticated_cmds,
            overruns=self.overruns,
            implausible=self.plausibility.implausible,
            second_sender=self.second_sender_frames,
            sensor_inconsistent=(
                self.pipeline.counters.sensor_inconsistent if self.pipeline.is_body else None
            ),
        )

    def diag_frames(self, now: float) -> list[can.Message]:
        return self.encoder.encode_diag(self.diag_counters(), timestamp=now)

    def take_published(self) -> list[Published]:
        out, self.published = self.published, []
        return out

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """The pipeline's state and the frame counters (for EstimatorDiag)."""
        total = self.checker.total
        cmd = self.checker.stats(ESTIMATOR_CMD_ID)
        return {
            "kind": "EstimatorNode",
            "version": 1,
            "pipeline": self.pipeline.state_dict(),
            "frame_counts": list(total.counts),
            "frames_lost": total.lost,
            "cmd_counts": list(cmd.counts),
            "overruns": self.overruns,
            "batches": self._batches,
            # The last accepted command freshness: a replayed command stays stale after a
            # restart (ICD v1.2). The other ICD v1.2 counters start afresh.
            "cmd_freshness": self.cmd_freshness,
            "guard_counts": [
                self.unauthenticated_cmds,
                self.plausibility.implausible,
                self.second_sender_frames,
            ],
            "counters": {name: self.encoder.next_counter(name) for name in _SENT_NAMES},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume from :meth:`state_dict`; StateFileError if it does not fit."""
        state = expect_kind(
            state, "EstimatorNode", "state file does not hold an estimator daemon state"
        )
        pipeline = EstimatorPipeline(self.pipeline.config)
        pipeline.load_state_dict(state.get("pipeline"))  # type: ignore[arg-type]
        with reading_state("state"):
            counts = values_of(state, "frame_counts", int, len(FrameClass))
            cmd_counts = values_of(state, "cmd_counts", int, len(FrameClass))
            lost = int(state["frames_lost"])
            overruns = int(state["overruns"])
            batches = int(state["batches"])
            counters = {str(k): int(v) for k, v in state["counters"].items()}
            freshness = count_of(state.get("cmd_freshness", 0), "cmd_freshness")  # v1.2 on
            guards = values_of(state, "guard_counts", int, 3) if "guard_counts" in state else []
            unauthenticated, implausible, second_sender = guards or (0, 0, 0)
        for name, value in counters.items():
            if name not in _SENT_NAMES or not 0 <= value <= COUNTER_MAX:
                raise StateFileError(f"state counter {name!r} = {value} is not valid")
        for name, value in counters.items():
            self.encoder.set_counter(name, value)
        self.pipeline = pipeline
        self.checker.total.counts[:] = counts
        self.checker.total.lost = lost
        self.checker.stats(ESTIMATOR_CMD_ID).counts[:] = cmd_counts
        self.overruns = overruns
        self._batches = batches
        self._freshness = freshness
        self.unauthenticated_cmds = unauthenticated
        self.plausibility.implausible = implausible
        self._second_sender_before = second_sender
        if self.authenticator is not None:
            self.authenticator.last_freshness = freshness

    @property
    def cmd_freshness(self) -> int:
        """The last command freshness value accepted (kept across restarts)."""
        auth = self.authenticator
        return self._freshness if auth is None else max(auth.last_freshness, self._freshness)


@functools.cache
def _signal_range(name: str, signal: str) -> tuple[float, float]:
    """The DBC's range of a signal, looked up once (the encoder's hot path)."""
    return signal_range(name, signal)


def _on_wire(value: float | None, top: float) -> float | None:
    """A value for a signal whose range ends at ``top``: None (not available) beyond it."""
    return None if value is None or not 0.0 <= value <= top else value


__all__ = ["EstimatorNode", "Published"]
