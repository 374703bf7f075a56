"""What the J1939 weights carry (sprung loads + unsprung and towed masses), when, the codes."""

from __future__ import annotations

import pytest

from can_mass.core.estimates import (
    BodyEstimate,
    CornerEstimate,
    EstimateBatch,
    VehicleEstimate,
    vehicle_estimate,
)
from can_mass.core.j1939 import J1939Config, J1939Publisher, vehicle_weights
from can_mass.errors import ConfigError
from can_mass.vehicles import VehicleProfile
from can_mass.wire.dbc import EstStatus
from can_mass.wire.j1939 import (
    FRONT_AXLE,
    PGN_COMBINATION_VEHICLE_WEIGHT,
    PGN_VEHICLE_WEIGHT,
    REAR_AXLE,
    Indicator,
    J1939Decoder,
    request_frame,
)

C, H = EstStatus.CONVERGED, EstStatus.HOLD
#: The sprung sums alone (no unsprung masses added), as most tests below read them.
SPRUNG = {"unsprung_mass_kg": 0.0}


def _batch(statuses, masses=(803.0, 880.0, 1100.0, 1250.0), k=0):
    corners = tuple(
        CornerEstimate(c, st, m, 1000.0, None if m is None else 20.0)
        for c, (st, m) in enumerate(zip(statuses, masses, strict=True))
    )
    return EstimateBatch(k * 0.1, 20 * k, corners, vehicle_estimate(corners))


def test_sums_of_the_sprung_masses_plus_the_configured_unsprung_and_towed_masses():
    w = vehicle_weights(_batch([C, C, H, C]), J1939Config(**SPRUNG))
    assert (w.front, w.rear, w.powered, w.gross) == (1683.0, 2350.0, 4033.0, 4033.0)
    cfg = J1939Config(unsprung_mass_kg=98.0, trailer_mass_kg=7000.0)
    w = vehicle_weights(_batch([C, C, C, C]), cfg)
    assert (w.front, w.rear) == (1683.0 + 196.0, 2350.0 + 196.0)
    assert (w.powered, w.gross) == (4033.0 + 392.0, 4033.0 + 392.0 + 7000.0)


@pytest.mark.parametrize(
    ("statuses", "front", "rear"),
    [
        ([EstStatus.FAULT, C, C, C], Indicator.ERROR, 2350.0),
        ([C, EstStatus.CONVERGING, C, C], Indicator.NOT_AVAILABLE, 2350.0),
        ([C, C, EstStatus.DEGRADED, EstStatus.INIT], 1683.0, Indicator.NOT_AVAILABLE),
        ([C, C, EstStatus.DEGRADED, EstStatus.FAULT], 1683.0, Indicator.ERROR),  # FAULT wins
    ],
)
def test_only_learned_values_are_sent_a_fault_is_an_error(statuses, front, rear):
    w = vehicle_weights(_batch(statuses), J1939Config(trailer_mass_kg=500.0, **SPRUNG))
    assert (w.front, w.rear) == (front, rear)
    expected = Indicator.ERROR if EstStatus.FAULT in statuses else Indicator.NOT_AVAILABLE
    assert w.powered is expected and w.gross is expected


def test_a_corner_without_a_value_is_not_available():
    batch = _batch([C, C, C, C], masses=(803.0, None, 1100.0, 1250.0))
    w = vehicle_weights(batch, J1939Config(**SPRUNG))
    assert w.front is Indicator.NOT_AVAILABLE and w.rear == 2350.0


def test_broadcast_every_period_of_batches_with_the_latest_weights():
    pub = J1939Publisher(J1939Config(period_s=0.5, **SPRUNG))
    dec = J1939Decoder()
    sent = [pub.on_batch(_batch([C] * 4, k=k), timestamp=k) for k in range(1, 11)]
    assert [len(frames) for frames in sent] == [0, 0, 0, 0, 3, 0, 0, 0, 0, 3]
    records = [dec.decode(m) for m in sent[4]]
    assert [(r.name, r.values.get("AxleLocation")) for r in records] == [
        ("VW", FRONT_AXLE),
        ("VW", REAR_AXLE),
        ("CVW", None),
    ]
    assert [r.values.get("AxleWeight") for r in records[:2]] == [1683.0, 2350.0]
    assert records[2].values["PoweredVehicleWeight"] == 4030.0  # 10 kg/bit
    assert all(m.timestamp == 5 for m in sent[4])
    assert J1939Publisher(J1939Config(period_s=0)).on_batch(_batch([C] * 4)) == []


def test_requests_are_answered_at_once_not_available_before_any_batch():
    pub = J1939Publisher(J1939Config(source_address=0x2F, period_s=0, **SPRUNG))
    dec = J1939Decoder(0x2F)
    answer = pub.answer(request_frame(PGN_COMBINATION_VEHICLE_WEIGHT, 0xFF, 0xF9))
    assert [dec.decode(m).values["PoweredVehicleWeight"] for m in answer] == [
        Indicator.NOT_AVAILABLE
    ]
    pub.on_batch(_batch([C] * 4))
    answer = pub.answer(request_frame(PGN_VEHICLE_WEIGHT, 0x2F, 0xF9))
    assert [dec.decode(m).values["AxleWeight"] for m in answer] == [1683.0, 2350.0]
    assert pub.answer(request_frame(PGN_VEHICLE_WEIGHT, 0x30, 0xF9)) == []
    assert pub.answer(request_frame(65262, 0x2F, 0xF9)) == []  # not a PGN it sends


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"source_address": 255}, r"source address 255 is not in \[0, 253\]"),
        ({"unsprung_mass_kg": -1.0}, r"unsprung mass per wheel -1 kg is not in \[0, 9563.75\] kg"),
        ({"unsprung_mass_kg": float("nan")}, "unsprung mass per wheel nan kg"),
        ({"trailer_mass_kg": 700000.0}, r"trailer mass 700000 kg is not in \[0, 616158\]"),
        ({"period_s": 0.05}, r"period 0.05 s is not 0 \(on request only\) or in \[0.1, 3600\]"),
    ],
)
def test_bad_configuration_names_the_value_and_the_bound(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        J1939Config(**kwargs)


def test_the_unsprung_masses_come_from_the_vehicle_profile_per_axle():
    hmmwv = vehicle_weights(_batch([C] * 4), J1939Config())  # 98 kg a wheel (Table I)
    assert (hmmwv.front, hmmwv.rear, hmmwv.powered) == (1683.0 + 196, 2350.0 + 196, 4033.0 + 392)
    truck = J1939Config(profile=VehicleProfile.named("truck"))  # 230 front, 380 rear
    w = vehicle_weights(_batch([C] * 4), truck)
    assert (w.front, w.rear, w.powered) == (1683.0 + 460, 2350.0 + 760, 4033.0 + 1220)


def _body_batch(status, axles=(1914.0, 2119.0), total=4033.0, corner_status=C):
    corners = tuple(CornerEstimate(c, corner_status, 1000.0, 3000.0, 5.0) for c in range(4))
    vehicle = VehicleEstimate(status, total, 9.0, 15)
    body = BodyEstimate(status, 1.7, 0.01, 0.0, 0.01, axles, (7.0, 6.0), 6000.0, 1500.0)
    return EstimateBatch(0.0, 0, corners, vehicle, body)


def test_with_the_vehicle_estimator_the_axle_weights_are_its_axle_loads():
    # Not the corners' sums (4 x 1000 kg here): the axle loads and the total of the body.
    w = vehicle_weights(_body_batch(H), J1939Config())
    assert (w.front, w.rear, w.powered) == (1914.0 + 196, 2119.0 + 196, 4033.0 + 392)
    # A corner left out as inconsistent is DEGRADED; the body, fitted without it, still counts.
    w = vehicle_weights(_body_batch(C, corner_status=EstStatus.DEGRADED), J1939Config(**SPRUNG))
    assert (w.front, w.rear) == (1914.0, 2119.0)
    w = vehicle_weights(_body_batch(EstStatus.CONVERGING), J1939Config())
    assert w.front is Indicator.NOT_AVAILABLE and w.powered is Indicator.NOT_AVAILABLE
    w = vehicle_weights(_body_batch(EstStatus.FAULT, (None, None), None), J1939Config())
    assert w.rear is Indicator.ERROR and w.gross is Indicator.ERROR
