"""The estimator node: CAN frames in, CAN frames out, for the daemon and for replay alike.

    can.Message -> FrameChecker (E2E, counter, DLC, range, status)
                -> SenderWatch, PlausibilityFilter (a second sender, implausible samples)
                   EstimatorCmd: rate limit, CommandAuthenticator (MAC, freshness),
                   the accepted freshness saved, then obeyed; EstimatorCmdAck back
                -> EstimatorPipeline (align, bridge, PCE step, status)
                -> Encoder -> MassEst_* + VehicleMass (every 100 ms of sample time)
                              [+ EstimateAuth with a signing key, ICD v1.3]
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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from can_mass.core.estimates import BodyEstimate, EstimateBatch
from can_mass.core.j1939 import J1939Publisher
from can_mass.core.pipeline import EstimatorPipeline, PipelineConfig
from can_mass.core.plausibility import PlausibilityFilter, PlausibilityLimits, SenderWatch
from can_mass.core.state import count_of, expect_kind, values_of
from can_mass.core.vehicle_inputs import VehicleInputAdapter, combined_stats
from can_mass.errors import StateFileError, reading_state
from can_mass.vehicles.inputs import VehicleInputs
from can_mass.wire.bus import CanFilter, exact_filters
from can_mass.wire.codec import (
    Encoder,
    FrameChecker,
    FrameClass,
    FrameStats,
    diag_counters,
)
from can_mass.wire.dbc import (
    AXLE_LOAD_NAME,
    BODY_MESSAGE_IDS,
    DAMPER_EST_NAME,
    ESTIMATE_AUTH_NAME,
    ESTIMATOR_CMD_ACK_NAME,
    ESTIMATOR_CMD_ID,
    ESTIMATOR_DIAG_NAME,
    FRAME_LENGTH,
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
from can_mass.wire.e2e import (
    COUNTER_INVALID,
    COUNTER_MAX,
    COUNTER_MODULUS,
    crc_from_register,
    id_register,
)
from can_mass.wire.j1939 import request_filters
from can_mass.wire.secoc import CmdResult, CommandAuthenticator, EstimateSigner, TokenBucket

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
    ESTIMATOR_CMD_ACK_NAME,
    ESTIMATE_AUTH_NAME,
    *BODY_MESSAGE_IDS,
)
#: Commands whose MAC is checked, per second of the node's clock, and back to back
#: (issue 21): a genuine sender sends a few a minute; past this a flood of forged frames
#: is counted (RejectedCmds, and ``rate_limited_cmds``) and dropped unchecked. An
#: accepted command gives its check back.
CMD_CHECKS_PER_S = 10.0
CMD_CHECK_BURST = 20.0
#: RATE_LIMITED acknowledgements per second: the sender hears of it, the bus is not flooded.
RATE_LIMITED_ACKS_PER_S = 1.0
_RATE_LIMITED_KEY = CmdResult.RATE_LIMITED.name.lower()
#: FrameClass.OK as a plain int: an enum member's look-up is 0.3 us on Python 3.11, a tenth
#: of a forged command's cost past the budget (``tools/fuzz_node.py --reject-cost``).
_OK = int(FrameClass.OK)


@dataclass(frozen=True)
class Published:
    """One estimate batch and the frames that carry it."""

    batch: EstimateBatch
    frames: tuple[can.Message, ...]


@dataclass(frozen=True)
class NodeOptions:
    """What a node is told besides the pipeline's configuration: the command key, whether
    to obey ICD v1 commands without one, the plausibility limits, the vehicle's own input
    signals and the one channel to take (see :class:`EstimatorNode`). Picklable, so that
    replay's workers get the same."""

    command_key: bytes | None = None
    insecure_commands: bool = False
    limits: PlausibilityLimits = field(default_factory=PlausibilityLimits)
    signer: EstimateSigner | None = None
    inputs: VehicleInputs | None = None
    channel: str | None = None
    input_speedup: float = 1.0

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
            signer=self.signer,
            inputs=self.inputs,
            channel=self.channel,
            input_speedup=self.input_speedup,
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
    signer : EstimateSigner, optional
        Sign each estimate cycle with an EstimateAuth frame (ICD v1.3, ``--sign-key-file``).
    inputs : VehicleInputs, optional
        Take the accelerations from the vehicle's own messages instead of SuspAccel_*
        (a profile's ``[inputs]``; :mod:`can_mass.core.vehicle_inputs`).
    channel : str, optional
        Take only frames of this channel (``str(Message.channel)``); the others are
        counted (``other_channel_frames``) and dropped.
    input_speedup : float
        With ``inputs``: the sensors run this many times faster than their timestamps say
        (``estimate --speedup`` beside a sped-up simulator); 1 on a vehicle and in replay.

    Attributes
    ----------
    save_freshness : callable or None
        Called with an authentic command's freshness value before the command is obeyed
        (the daemon's :class:`~can_mass.core.state.AcceptedFreshnessFile`); a
        :class:`~can_mass.errors.StateFileError` from it means the command is not obeyed
        (NOT_SAVED). None: kept in memory only (replay, tests).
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
        signer: EstimateSigner | None = None,
        inputs: VehicleInputs | None = None,
        channel: str | None = None,
        input_speedup: float = 1.0,
    ) -> None:
        self.pipeline = EstimatorPipeline(config)
        self.inputs = (
            None
            if inputs is None
            else VehicleInputAdapter(inputs, self.pipeline.config.sample_time, input_speedup)
        )
        self.channel = channel
        #: Frames go first to :meth:`_channel_or_inputs` (one test on the hot path).
        self._diverts = channel is not None or self.inputs is not None
        self.j1939 = j1939
        # Replay and tests read what was published; the daemon only sends it.
        self.keep_published = keep_published
        self.authenticator = None if command_key is None else CommandAuthenticator(command_key)
        self.insecure_commands = insecure_commands and command_key is None
        #: Commands refused: no key, a wrong MAC or a stale freshness (ICD v1.2).
        self.unauthenticated_cmds = 0
        #: Commands dropped unchecked past the check budget (issue 21; in RejectedCmds too).
        self.rate_limited_cmds = 0
        #: Every command judged, by result (the daemon's stats line, /metrics).
        self.cmd_results = dict.fromkeys((r.name.lower() for r in CmdResult), 0)
        self.save_freshness: Callable[[int], None] | None = None
        self.signer = signer
        self._cmd_checks = TokenBucket(CMD_CHECKS_PER_S, CMD_CHECK_BURST)
        #: Commands go through :meth:`_command_frame` (all but an ICD v1 bench daemon's).
        self._budgeted_commands = not self.insecure_commands
        self._cmd_crc_register = id_register(ESTIMATOR_CMD_ID)
        #: When [s, the node's clock] the next RATE_LIMITED acknowledgement may go: a
        #: bucket of one, as a time (one comparison a frame under a flood).
        self._next_limited_ack_s = -math.inf
        self.plausibility = PlausibilityFilter(limits or PlausibilityLimits(), len(SUSP_ACCEL_IDS))
        self.senders = [SenderWatch() for _ in SUSP_ACCEL_IDS]
        #: Frames none of ours, by kind (in the daemon's stats line; all are in RxFrames).
        self.foreign = dict.fromkeys(
            ("error_frames", "remote_frames", "extended_frames", "unknown_id_frames"), 0
        )
        #: Frames of another channel than ``channel`` (dropped before any check).
        self.other_channel_frames = 0
        self.checker = FrameChecker(ids=(*SUSP_ACCEL_IDS, ESTIMATOR_CMD_ID))
        self.encoder = Encoder()
        self._corner_of = {fid: i for i, fid in enumerate(SUSP_ACCEL_IDS)}
        self.overruns = 0
        self.published: list[Published] = []  # drained by the caller
        self._last_sensor_at: float | None = None  # any sensor frame with E2E good
        self._last_usable_at: float | None = None  # one the pipeline may take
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
        if self.inputs is not None:
            filters += self.inputs.can_filters()
        if self.j1939 is not None:
            filters += request_filters(self.j1939.config.source_address)
        return filters

    # ------------------------------------------------------------------ input
    def receive(self, msg: can.Message, now: float) -> list[can.Message]:  # noqa: PLR0911  (one return per kind of frame)
        """Check one received frame and act on it; returns the frames to send."""
        if self._diverts and (handled := self._channel_or_inputs(msg, now)) is not None:
            return handled
        if msg.arbitration_id == ESTIMATOR_CMD_ID and self._budgeted_commands:
            return self._command_frame(msg, now)
        self._new_sequence_if_due(msg.arbitration_id, now)
        res = self.checker.check(msg)
        if res.frame_class == FrameClass.UNKNOWN_ID:
            return self._not_ours(msg, now)
        corner = self._corner_of.get(res.frame_id)
        if corner is not None:
            values = res.values
            if values is not None:
                self._last_sensor_at = now
                return self._sample(corner, bytes(msg.data), values, now)
            if res.frame_class == FrameClass.REPEATED:
                self.senders[corner].repeated(bytes(msg.data))
            elif res.frame_class == FrameClass.STATUS_NOT_OK and res.status is not None:
                self._last_sensor_at = self._last_usable_at = now
                self.pipeline.sensor_status(corner, res.status)
            return []
        if res.frame_id == ESTIMATOR_CMD_ID and res.values is not None:
            return self._command(msg.data, res.values, now)
        return []

    def _new_sequence_if_due(self, fid: int, now: float) -> None:
        """Forget a frame ID's last E2E counter where it no longer tells anything."""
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

    def _channel_or_inputs(self, msg: can.Message, now: float) -> list[can.Message] | None:
        """A frame of another channel (dropped), or a vehicle's own input frame (a profile's
        ``[inputs]``); None for the ICD's path."""
        if self.channel is not None and str(msg.channel) != self.channel:
            self.other_channel_frames += 1
            return []
        taken = None if self.inputs is None else self.inputs.receive(msg)
        if taken is None:
            return None
        if not taken.accepted:
            return []
        samples = taken.samples
        self._last_sensor_at = now
        self._last_idle_at = None
        out: list[can.Message] = []
        for corner, index, zu, zs in samples:
            out += self._checked_sample(corner, index, zu, zs, now)
        return out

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
        return self._checked_sample(corner, index, zu, zs, now)

    def _checked_sample(
        self, corner: int, index: int, zu: float, zs: float, now: float
    ) -> list[can.Message]:
        """A sample from a sender judged alone: its plausibility, then the pipeline."""
        # A frame the pipeline may use: the sensors are not silent. A taken-over ID's
        # frames are not: with every corner taken over (a second simulator on the bus)
        # the silence makes tick() publish them FAULT, values not available (ICD), where
        # the last estimates, with values, were left standing (issue 21).
        self._last_sensor_at = self._last_usable_at = now  # also a vehicle's own inputs
        self._last_idle_at = None
        if not self.plausibility.plausible(corner, index, zu, zs):
            return []
        batches = self.pipeline.push(corner, index, zu, zs)
        return self._publish(batches, now) if batches else []

    def _command_frame(self, msg: can.Message, now: float) -> list[can.Message]:
        """An EstimatorCmd frame when commands need a MAC: the check budget comes before
        the decode, so that a flood of forged frames costs little more than any frame.

        Past the budget a frame whose E2E is good (length, CRC, counter) is counted as
        such and dropped undecoded, its MAC unchecked (defect 1 of issue 21), but for
        one a second that is decoded and answered RATE_LIMITED; a frame within the
        budget, or with a bad E2E, gets the full check.
        """
        data = msg.data
        # The E2E checks of FrameChecker.check_frame that need no history, written out here:
        # this path is the flood's per-frame cost (tools/fuzz_node.py --live-flood, issue 21's
        # 5 % of a core measured with it); keep the two in step.
        e2e_good = (
            len(data) == FRAME_LENGTH
            and data[0] == crc_from_register(self._cmd_crc_register, data)
            and data[1] & 0x0F != COUNTER_INVALID
            and not (msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd)
        )
        budget = e2e_good and self._cmd_checks.take(now)
        if e2e_good and not budget:
            if now < self._next_limited_ack_s:
                self.checker.count(ESTIMATOR_CMD_ID, _OK)
                self.rate_limited_cmds += 1
                self.cmd_results[_RATE_LIMITED_KEY] += 1
                return []
            self._next_limited_ack_s = now + 1.0 / RATE_LIMITED_ACKS_PER_S
        # Commands come from more than one sender, and a sender's counter is its
        # freshness modulo 15: the freshness, not the E2E counter, tells a replay,
        # so a counter equal to the previous command's is no reason to refuse.
        self.checker.reset(ESTIMATOR_CMD_ID)
        res = self.checker.check(msg)
        if e2e_good and not budget and res.values is not None:
            # A RATE_LIMITED acknowledgement (one a second): decoded, so that it echoes
            # a command that is one.
            self.rate_limited_cmds += 1
            self.cmd_results[_RATE_LIMITED_KEY] += 1
            return [self._ack(data, CmdResult.RATE_LIMITED, now)]
        if res.values is None:
            if budget:  # out of range: it needed no check after all
                self._cmd_checks.give_back()
            return []
        return self._command(data, res.values, now)

    def _command(
        self, data: bytes | bytearray, values: dict[str, Any], now: float
    ) -> list[can.Message]:
        """An EstimatorCmd whose E2E and ranges are good, within the check budget (a
        check taken by :meth:`_command_frame`): obeyed only if authentic.

        Returns its EstimatorCmdAck (none for an ICD v1 bench daemon).
        """
        if self.authenticator is None and self.insecure_commands:
            self.pipeline.command(int(values["Command"]), int(values["CornerMask"]))
            return []
        result = self._judge(data)
        self.cmd_results[result.name.lower()] += 1
        if result is CmdResult.ACCEPTED:
            self._cmd_checks.give_back()
            self.pipeline.command(int(values["Command"]), int(values["CornerMask"]))
        else:
            self.unauthenticated_cmds += 1
        return [self._ack(data, result, now)]

    def _judge(self, data: bytes | bytearray) -> CmdResult:
        """MAC and freshness; an authentic command's freshness is saved before it counts."""
        auth = self.authenticator
        if auth is None:
            return CmdResult.NO_KEY
        verdict = auth.check(data)
        if verdict.result is not CmdResult.ACCEPTED:
            return verdict.result
        if self.save_freshness is not None:
            try:
                self.save_freshness(verdict.freshness)
            except StateFileError:
                # Obeyed unsaved, a kill -9 would let the same frame be obeyed again.
                return CmdResult.NOT_SAVED
        auth.accept(verdict.freshness)
        return CmdResult.ACCEPTED

    def _ack(self, data: bytes | bytearray, result: CmdResult, now: float) -> can.Message:
        """The EstimatorCmdAck of one command (ICD v1.3)."""
        return self.encoder.encode(
            ESTIMATOR_CMD_ACK_NAME,
            {
                "Result": int(result),
                "CmdCounter": data[1] & 0x0F,
                "CmdCommand": data[1] >> 4,
                "CmdFreshnessTrunc": data[3],
                "LastFreshness": self.cmd_freshness & 0xFFFFFFFF,
            },
            timestamp=now,
        )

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
        last = self._last_usable_at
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
        if self.signer is not None:
            # The cycle's frames, the vehicle estimator's VehicleCg and AxleLoad among them,
            # in the order sent; EstimateAuth is the cycle's last frame (ICD v1.3).
            trunc, tag = self.signer.sign([(f.arbitration_id, bytes(f.data)) for f in frames])
            frames.append(
                self.encoder.encode(
                    ESTIMATE_AUTH_NAME,
                    {"Reserved": 0, "FreshnessTrunc": trunc, "Mac": tag},
                    timestamp=now,
                )
            )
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

    def frame_stats(self) -> FrameStats:
        """Every received frame's class counts: the ICD's checker's and, with ``[inputs]``,
        the vehicle's input frames'."""
        if self.inputs is None:
            return self.checker.total
        return combined_stats(self.checker.total, self.inputs.stats)

    def diag_counters(self) -> dict[str, int]:
        """The EstimatorDiag counters, cumulative since the first start."""
        cmd = self.checker.stats(ESTIMATOR_CMD_ID)
        return diag_counters(
            self.frame_stats(),
            timeouts=self.pipeline.counters.timeouts,
            rejected_cmds=cmd.rejected
            + self.pipeline.counters.rejected_commands
            + self.unauthenticated_cmds
            + self.rate_limited_cmds,
            overruns=self.overruns,
            implausible=self.plausibility.implausible,
            second_sender=self.second_sender_frames,
            stuck_sensor=self.pipeline.counters.stuck_sensors,
            sensor_inconsistent=self.pipeline.counters.sensor_inconsistent,
            model_misfit=self.pipeline.counters.model_misfit,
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
            "rate_limited_cmds": self.rate_limited_cmds,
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
            rate_limited = count_of(state.get("rate_limited_cmds", 0), "rate_limited_cmds")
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
        self.rate_limited_cmds = rate_limited
        self.plausibility.implausible = implausible
        self._second_sender_before = second_sender
        if self.authenticator is not None:
            # Never back: the accepted-freshness file may already be further on.
            self.authenticator.accept(freshness)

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
