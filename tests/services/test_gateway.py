"""The gateway's view and records: JSON by name and resolution, J1939 decoded, its filters;
what lies outside the DBC's physical limits is refused, and the view says why."""

import io
import json

import can

from can_mass.services.gateway import GatewayView, RecordWriter
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import MASS_EST_NAMES, SUSP_ACCEL_IDS, EstStatus
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.j1939 import FRONT_AXLE, REAR_AXLE, Indicator, J1939Encoder


def _mass_est(encoder, mass):
    values = {"EstStatus": EstStatus.CONVERGED, "SprungMass": mass, "Damping": 3500, "MassStd": 4.2}
    return encoder.encode(MASS_EST_NAMES[0], values)


def _records(frames, view=None):
    out = io.StringIO()
    writer = RecordWriter(view or GatewayView(), out, "json")
    for frame in frames:
        writer.on_message_received(frame)
    return [json.loads(line) for line in out.getvalue().splitlines()]


def test_json_names_the_status_and_rounds_values_to_their_dbc_resolution():
    (rec,) = _records([_mass_est(Encoder(), 838.9)])
    assert rec["message"] == "MassEst_FL"
    # 838.9 kg on the wire is 8389 x 0.1 kg: 838.9000000000001 as a float product.
    assert rec["SprungMass"] == 838.9 and rec["MassStd"] == 4.2
    assert rec["EstStatus"] == "CONVERGED"


def test_j1939_weights_of_its_source_address_are_decoded_others_ignored():
    ours, theirs = J1939Encoder(0x2A), J1939Encoder(0x2B)
    frames = [
        ours.vehicle_weight(FRONT_AXLE, 1683.4),
        ours.vehicle_weight(REAR_AXLE, Indicator.NOT_AVAILABLE),
        ours.combination_weight(4051.0, Indicator.ERROR),
        theirs.vehicle_weight(FRONT_AXLE, 99.0),
    ]
    view = GatewayView(j1939_source_address=0x2A)
    recs = _records(frames, view)
    assert [r["message"] for r in recs] == ["VW", "VW", "CVW"]
    assert recs[0]["source_address"] == 0x2A
    assert recs[0]["AxleLocation"] == "FRONT_AXLE" and recs[0]["AxleWeight"] == 1683.5
    assert recs[1]["AxleWeight"] is None and recs[1]["TrailerWeight"] is None
    assert recs[2] == {**recs[2], "PoweredVehicleWeight": 4050.0}
    assert recs[2]["GrossCombinationVehicleWeight"] == "ERROR"
    assert view.weights == {"front": 1683.5, "rear": None, "powered": 4050.0, "gross": "ERROR"}
    assert "J1939 (SA 0x2A): front 1683.5 kg, rear n/a, powered 4050.0 kg, gross ERROR" in (
        view.render()
    )


def test_its_filters_pass_exactly_what_it_decodes():
    view = GatewayView(j1939_source_address=0x2A)
    sender = can.Bus(interface="virtual", channel="gw-filters")
    gateway = can.Bus(interface="virtual", channel="gw-filters", can_filters=view.can_filters())
    try:
        wanted = [
            _mass_est(Encoder(), 900.0),
            J1939Encoder(0x2A).vehicle_weight(FRONT_AXLE, 1000.0),
            J1939Encoder(0x2A).combination_weight(2000.0, 2000.0),
        ]
        unwanted = [
            can.Message(arbitration_id=SUSP_ACCEL_IDS[0], is_extended_id=False, data=bytes(8)),
            J1939Encoder(0x2B).vehicle_weight(FRONT_AXLE, 1000.0),
            # The same 11-bit value as a 29-bit ID: not MassEst_FL.
            can.Message(arbitration_id=wanted[0].arbitration_id, is_extended_id=True),
        ]
        for frame in unwanted[:1] + wanted[:1] + unwanted[1:] + wanted[1:]:
            sender.send(frame)
        got = []
        while (msg := gateway.recv(timeout=0.1)) is not None:
            got.append((msg.arbitration_id, msg.is_extended_id))
        assert got == [(m.arbitration_id, m.is_extended_id) for m in wanted]
    finally:
        sender.shutdown()
        gateway.shutdown()


def test_a_random_frame_with_a_good_crc_is_refused_beyond_the_physical_limits():
    # Issue 11 defect 8: main showed SprungMass 5958.5 kg as a valid estimate. ICD v1.3 lets a
    # 12 t truck's corner through (6500 kg); 6553.4 kg is still no corner's.
    view = GatewayView()
    data = bytearray(8)
    data[1] = 0x10  # Counter 0, EstStatus CONVERGING
    data[2:4] = (65534).to_bytes(2, "little")
    data[0] = e2e_crc(0x300, data)
    assert view.receive(can.Message(arbitration_id=0x300, is_extended_id=False, data=data)) is None
    assert view.corners[0] is None
    assert view.refusal == "MassEst_FL: SprungMass 6553.4 kg outside the DBC's [0, 6500]"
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


CG = {"CgFromFront": 1.734, "CgLateral": -0.052, "CgFromFrontStd": 0.011, "CgLateralStd": 0.004}
AXLES = {
    "FrontAxleLoad": 1914.0,
    "RearAxleLoad": 2119.0,
    "FrontAxleLoadStd": 7.0,
    "RearAxleLoadStd": 6.0,
}


def _body_frames(encoder):
    """A vehicle estimator's ICD v1.3 frames: total, CG, axle loads, inertias."""
    converged = EstStatus.CONVERGED
    return [
        encoder.encode(
            "VehicleMass",
            {"EstStatus": converged, "TotalMass": 4033.0, "TotalMassStd": 9.5, "CornerMask": 15},
        ),
        encoder.encode("VehicleCg", {"EstStatus": converged, **CG}),
        encoder.encode("AxleLoad", {"EstStatus": converged, **AXLES}),
        encoder.encode(
            "VehicleInertia", {"EstStatus": converged, "PitchInertia": 6402, "RollInertia": None}
        ),
    ]


def test_the_vehicle_estimators_cg_axle_loads_and_inertias_are_shown_and_named_in_json():
    view = GatewayView()
    records = _records(_body_frames(Encoder()), view)
    names = [r["message"] for r in records]
    assert names == ["VehicleMass", "VehicleCg", "AxleLoad", "VehicleInertia"]
    cg, axles, inertia = records[1:]
    # The CG to its 1 mm: -0.052 m, not the -0.052000000000000046 of raw x 0.001 - 2.047.
    assert cg["CgFromFront"] == 1.734 and cg["CgLateral"] == -0.052
    assert cg["EstStatus"] == "CONVERGED"
    assert axles["FrontAxleLoad"] == 1914 and axles["RearAxleLoadStd"] == 6
    assert inertia["PitchInertia"] == 6402 and inertia["RollInertia"] is None
    table = view.render()
    assert "front        1914        7" in table and "rear         2119        6" in table
    assert "CG: 1.734 +/- 0.011 m behind the front axle, -0.052 +/- 0.004 m left of centre" in table
    assert "inertia: pitch 6402 kg*m^2, roll n/a kg*m^2  CONVERGED" in table
