"""The vehicle estimator's body in a batch: a corner whose sensor is inconsistent is DEGRADED
and left out of the total's CornerMask, without degrading the body fitted without it."""

from __future__ import annotations

from can_mass.core.corners import RUN, CornerState, Thresholds, Validity, judge
from can_mass.core.estimates import CornerEstimate, body_estimates
from can_mass.wire.dbc import EstStatus

LIMITS = Thresholds(bridge=4, silent=20, fault=400, resettle=400, init=200)
BODY = {
    "total_mass": 4600.0,
    "total_mass_std": 12.0,
    "cg_from_front": 1.9,
    "cg_from_front_std": 0.01,
    "cg_lateral": 0.06,
    "cg_lateral_std": 0.004,
    "front_load": 1951.5,
    "rear_load": 2648.5,
    "front_load_std": 6.0,
    "rear_load_std": 7.0,
    "pitch_inertia": 7000.0,
    "roll_inertia": 1800.0,
}


def _corners(*statuses):
    return [
        CornerEstimate(c, st, None if st is EstStatus.FAULT else 1150.0, 3000.0, 5.0)
        for c, st in enumerate(statuses)
    ]


def test_a_corner_found_inconsistent_is_degraded():
    state = CornerState(last_k=1000, mode=RUN, adapted=1000)
    fine = Validity(converged=True)
    assert judge(state, 1000, LIMITS, fine) is EstStatus.CONVERGED
    odd = Validity(converged=True, sensor_inconsistent=True)
    assert judge(state, 1000, LIMITS, odd) is EstStatus.DEGRADED


def test_the_body_goes_on_without_the_corner_it_left_out():
    c, d = EstStatus.CONVERGED, EstStatus.DEGRADED
    vehicle, body = body_estimates(_corners(d, c, c, c), [True, False, False, False], BODY)
    assert vehicle.status is c and vehicle.corner_mask == 0b1110
    assert vehicle.total_mass == 4600.0 and vehicle.total_std == 12.0  # its own, not a sum
    assert body.status is c and body.axle_load == (1951.5, 2648.5)
    assert body.cg_from_front == 1.9 and body.pitch_inertia == 7000.0
    # A corner degraded for another reason (a gap) degrades the body that needs it.
    vehicle, body = body_estimates(_corners(d, c, c, c), [False] * 4, BODY)
    assert vehicle.status is d and body.status is d and vehicle.corner_mask == 0b1111


def test_a_body_whose_corners_are_all_faulted_has_no_values():
    f = EstStatus.FAULT
    vehicle, body = body_estimates(_corners(f, f, f, f), [False] * 4, BODY)
    assert vehicle.status is f and vehicle.total_mass is None and vehicle.corner_mask == 0
    assert body.cg_from_front is None and body.axle_load == (None, None)
