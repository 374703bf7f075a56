"""Issue 21 defect 8: the gateway showed forged estimate frames as valid.

Of 14 000 random valid-CRC frames on the estimate IDs main showed 2 996, 270 of them
CONVERGED with MassStd / SprungMass over 2 % ("RR CONVERGED 3033.9 +- 1892.8"). Now a
CONVERGED frame whose std contradicts it is refused and counted; and with the signing
key (ICD v1.3 EstimateAuth) only estimates whose cycle MAC is right are shown at all.
"""

import can
import numpy as np
import pytest

from can_mass.core.node import EstimatorNode
from can_mass.services.gateway import GatewayView
from can_mass.wire.dbc import (
    AXLE_LOAD_ID,
    DAMPER_EST_ID,
    ESTIMATE_AUTH_ID,
    ESTIMATOR_DIAG_ID,
    MASS_EST_IDS,
    VEHICLE_CG_ID,
    VEHICLE_MASS_ID,
    EstStatus,
)
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.secoc import EstimateSigner, EstimateVerifier

KEY = bytes(range(16, 32))
IDS = (*MASS_EST_IDS, DAMPER_EST_ID, VEHICLE_MASS_ID, ESTIMATOR_DIAG_ID)


def _random_frames(n, seed=8, ids=IDS):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        fid = int(ids[rng.integers(len(ids))])
        data = bytearray(rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
        data[0] = e2e_crc(fid, data)
        out.append(can.Message(arbitration_id=fid, is_extended_id=False, data=bytes(data)))
    return out


def test_no_converged_frame_whose_std_contradicts_it_is_shown():
    view = GatewayView()
    shown = []
    for frame in _random_frames(14_000):
        got = view.receive(frame)
        if got is not None and got[0].startswith("MassEst"):
            shown.append(got[1])
    converged = [v for v in shown if v["EstStatus"] == EstStatus.CONVERGED]
    assert shown, "random frames within the DBC's limits are still shown, unauthenticated"
    assert all(v["MassStd"] <= 0.06 * v["SprungMass"] + 0.1 for v in converged)  # ICD v1.4
    assert view.refused["contradiction"] > 0
    text = view.render()
    assert "estimates unauthenticated (no --verify-key-file)" in text
    assert "refused estimate frames: contradiction" in text and "above the 6 %" in text


def _signed_drive(frames, clock):
    """The frames a node with a signing key sends for ``frames`` (clock[0]: its time [s])."""
    node = EstimatorNode(keep_published=False, signer=EstimateSigner(KEY, lambda: clock[0] * 100))
    out = []
    for f in frames:
        clock[0] = f.timestamp
        out += [(f.timestamp, m) for m in node.receive(f, f.timestamp)]
    return out


def test_with_the_key_only_authentic_cycles_are_shown(frames):
    pytest.importorskip("cryptography")
    clock = [0.0]
    sent = _signed_drive(frames[:8000], clock)
    assert any(m.arbitration_id == ESTIMATE_AUTH_ID for _, m in sent)
    genuine = {(m.arbitration_id, bytes(m.data)) for _, m in sent}
    forged = iter(_random_frames(4000, seed=3, ids=(*IDS, ESTIMATE_AUTH_ID)))
    view = GatewayView(verifier=EstimateVerifier(KEY, lambda: clock[0] * 100))
    released = []
    cycles = 0
    for i, (t, msg) in enumerate(sent):
        clock[0] = t
        cycles += msg.arbitration_id == ESTIMATE_AUTH_ID
        # A forged frame after every third cycle's frames, and in bursts in between.
        stream = [msg, next(forged)] if i % 17 == 0 else [msg]
        for m in stream:
            view.receive(m)
            released += [(r.arbitration_id, bytes(r.data)) for r, *_ in view.take_released()]
    assert released and set(released) <= genuine  # no forged estimate is ever shown
    assert view.authenticated_cycles >= cycles // 2
    assert view.refused["forged"] > 0
    assert "estimates authenticated" in view.render()
    # A replayed cycle, its EstimateAuth included, is stale; the right MAC does not help.
    # (An older cycle than the last: the last one again is a repeated E2E counter.)
    auths = [i for i, (_, m) in enumerate(sent) if m.arbitration_id == ESTIMATE_AUTH_ID]
    # The vehicle estimator's cycle: the corners, the total, the CG and the axle loads.
    old_cycle = [m for _, m in sent[auths[-3] - 7 : auths[-3] + 1]]
    assert [m.arbitration_id for m in old_cycle] == [
        *MASS_EST_IDS,
        VEHICLE_MASS_ID,
        VEHICLE_CG_ID,
        AXLE_LOAD_ID,
        ESTIMATE_AUTH_ID,
    ]
    stale = view.refused["stale"]
    for m in old_cycle:
        view.receive(m)
    assert view.refused["stale"] == stale + 7 and view.take_released() == []


def test_with_the_key_an_unsigned_daemon_is_shown_nothing(frames):
    pytest.importorskip("cryptography")
    node = EstimatorNode(keep_published=False)
    view = GatewayView(verifier=EstimateVerifier(KEY))
    for f in frames[:4000]:
        for m in node.receive(f, f.timestamp):
            view.receive(m)
    assert view.corners == [None] * 4 and view.refused["unsigned"] > 0


def test_a_signing_key_others_can_read_is_refused_by_daemon_and_gateway(tmp_path, capsys):
    from can_mass.cli import main  # noqa: PLC0415

    key = tmp_path / "sign.key"
    key.write_text(KEY.hex() + "\n")
    key.chmod(0o644)
    bus = ["-i", "virtual", "-c", "t-sign", "--duration", "0.1"]
    assert main(["gateway", "--verify-key-file", str(key), *bus]) == 1
    assert f"signing key file {key} has mode 0644" in capsys.readouterr().err
    assert main(["estimate", "--sign-key-file", str(key), "--no-state", *bus]) == 1
    assert f"signing key file {key} has mode 0644" in capsys.readouterr().err
    key.chmod(0o600)
    assert main(["gateway", "--verify-key-file", str(key), *bus]) == 0
    assert "estimates authenticated: 0 cycles" in capsys.readouterr().out
