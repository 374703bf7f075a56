"""The send pacer: no message more often than its ICD cycle; the newest frame goes out."""

import can

from can_mass.services.pacing import SendPacer, burst
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import ESTIMATOR_CMD_NAME


def _mass_est(enc: Encoder, mass: float) -> can.Message:
    values = {"EstStatus": 1, "SprungMass": mass, "Damping": 1000.0, "MassStd": 10.0}
    return enc.encode("MassEst_FL", values)


def test_a_message_goes_out_at_most_once_per_cycle_plus_the_burst_and_the_newest_wins():
    enc, pacer = Encoder(), SendPacer()
    sent = []
    now = 0.0
    for k in range(1000):  # one frame per ms: 10x the MassEst cycle, for 1 s
        now = k * 0.001
        frame = _mass_est(enc, 500.0 + k)
        if pacer.offer(frame, now):
            sent.append((now, frame))
        sent.extend((now, f) for f in pacer.due(now))
    assert len(sent) <= 1.0 / 0.1 + burst(0.1)
    assert len(sent) >= 1.0 / 0.1 - 1
    # The frame still held is the newest one offered, and it goes out when its turn comes.
    assert pacer.held == 1 and pacer.skipped > 900
    later = pacer.due(now + 0.1)
    assert later == [frame] and pacer.held == 0


def test_the_frame_held_back_is_the_newest_and_event_messages_are_not_paced():
    enc, pacer = Encoder(), SendPacer()
    # MassEst may go out 10 times back to back (1 s of its cycle), then it is held.
    frames = [_mass_est(enc, 600.0 + m) for m in range(13)]
    assert [pacer.offer(f, 0.0) for f in frames] == [True] * 10 + [False] * 3
    assert pacer.due(0.05) == []
    assert pacer.due(0.1) == [frames[-1]]
    cmd = Encoder().encode(ESTIMATOR_CMD_NAME, {"Command": 1, "CornerMask": 1})
    assert all(pacer.offer(cmd, 0.0) for _ in range(10))


def test_the_pages_of_estimator_diag_are_paced_apart():
    enc, pacer = Encoder(), SendPacer()
    counters = dict.fromkeys(
        (
            "RxFrames",
            "LostFrames",
            "CrcErrors",
            "Timeouts",
            "RejectedCmds",
            "Overruns",
            "RepeatedFrames",
            "WrongDlc",
            "OutOfRange",
            "StatusNotOk",
            "Implausible",
            "SecondSender",
            "StuckSensor",  # page 6, ICD v1.3
            "SensorInconsistent",
            "ModelMisfit",  # page 7, ICD v1.4
        ),
        0,
    )
    for _ in range(2):
        assert all(pacer.offer(f, 0.0) for f in enc.encode_diag(counters))
    assert not any(pacer.offer(f, 0.0) for f in enc.encode_diag(counters))


def test_the_four_corners_of_damper_est_are_paced_apart():
    enc, pacer = Encoder(), SendPacer()
    values = {"DampingExt": 3000.0, "DampingCmp": 9000.0, "SensorNoise": 0.5}
    frames = [enc.encode("DamperEst", {"Corner": c, **values}) for c in range(4)]
    assert all(pacer.offer(f, 0.0) for f in frames)
