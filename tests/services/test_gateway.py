"""The gateway view: refuses what lies outside the DBC's physical limits, and says why."""

import can

from can_mass.services.gateway import GatewayView
from can_mass.wire.e2e import e2e_crc


def test_a_random_frame_with_a_good_crc_is_refused_beyond_the_physical_limits():
    # Issue 11 defect 8: main showed SprungMass 5958.5 kg as a valid estimate.
    view = GatewayView()
    data = bytearray(8)
    data[1] = 0x10  # Counter 0, EstStatus CONVERGING
    data[2:4] = (59585).to_bytes(2, "little")
    data[0] = e2e_crc(0x300, data)
    assert view.receive(can.Message(arbitration_id=0x300, is_extended_id=False, data=data)) is None
    assert view.corners[0] is None
    assert view.refusal == "MassEst_FL: SprungMass 5958.5 kg outside the DBC's [0, 4000]"
    assert "refused 1 frames out of range, the latest: MassEst_FL: SprungMass" in view.render()


def test_a_gateway_without_history_keeps_the_latest_values_only():
    # tools/soak.py: `can-mass gateway` grew by 19 MB/h, keeping every estimate.
    from can_mass.wire.codec import Encoder  # noqa: PLC0415

    enc, view = Encoder(), GatewayView(keep_history=False)
    values = {"EstStatus": 1, "SprungMass": 900.0, "Damping": 5000.0, "MassStd": 20.0}
    for _ in range(100):
        assert view.receive(enc.encode("MassEst_FL", values)) is not None
    assert view.traces[0].frames == 100 and view.traces[0].mass == []
    assert view.corners[0]["SprungMass"] == 900.0
