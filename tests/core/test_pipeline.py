import json

import numpy as np
import pytest

from can_mass.core.pipeline import EstimatorPipeline, PipelineConfig
from can_mass.errors import ConfigError, StateFileError
from can_mass.estimation import PceConfig, estimator_for
from can_mass.wire.dbc import Command, EstStatus, SensorStatus
from tests.estimation.linear_source import base_excitation_data

MASSES = (760.0, 820.0, 1150.0, 1300.0)


@pytest.fixture(scope="module")
def record():
    """Four corners of noise-free linear data, quantized to the wire's 0.005 m/s^2."""
    cols = [
        base_excitation_data(mass=m, damping=7000.0, duration=90.0, seed=20 + c)
        for c, m in enumerate(MASSES)
    ]
    zu = np.round(np.stack([c[0] for c in cols], axis=1) / 0.005) * 0.005
    zs = np.round(np.stack([c[1] for c in cols], axis=1) / 0.005) * 0.005
    return zu, zs


def feed(pipe, zu, zs, start=0, first_index=0, skip=None):
    """Push samples start.. in bus order (FL, FR, RL, RR per cycle); skip(k, c) drops."""
    batches = []
    for k in range(start, zu.shape[0]):
        for c in range(4):
            if skip is not None and skip(k, c):
                continue
            idx = (first_index + k) % 65536
            batches.extend(pipe.push(c, idx, float(zu[k, c]), float(zs[k, c])))
    return batches


def test_clean_stream_equals_the_bare_estimator(record):
    zu, zs = (a[:6000] for a in record)
    cfg = PipelineConfig(resettle_s=0.0)
    batches = feed(EstimatorPipeline(cfg), zu, zs)
    # The reference: the same estimator stepped directly, holding xi on the first sample
    # (the pipeline restarts each corner's filter on its first frame and re-settles).
    ref = estimator_for(cfg.estimator, 4)
    masses = []
    for k in range(zu.shape[0]):
        ref.step(zu[k], zs[k], adapt=np.full(4, k > 0))
        masses.append(ref.mass.copy())
    # Complete samples are processed at once: one batch per 20, from sample 0.
    assert len(batches) == (zu.shape[0] + 19) // 20
    for b in batches:
        for ce, mass in zip(b.corners, masses[b.sample], strict=True):
            # INIT: nothing learnt yet, so no value is published (ICD), else the estimator's.
            assert ce.mass == (None if ce.status == EstStatus.INIT else mass)
    assert batches[-1].corners[0].status != EstStatus.INIT
    times = [b.time_s for b in batches]
    np.testing.assert_allclose(np.diff(times), 0.1)
    assert times[0] == 0.0


def test_converges_and_reports_status(record):
    zu, zs = record
    pipe = EstimatorPipeline()
    batches = feed(pipe, zu, zs)
    first, last = batches[0], batches[-1]
    # The first settling of the filters, and until 5 s of data: INIT without values
    # (issue 22: it was DEGRADED at the prior's centre, then INIT at the prior's centre).
    for batch in (first, batches[25]):  # 0 and 2.5 s
        assert [ce.status for ce in batch.corners] == [EstStatus.INIT] * 4
        assert [ce.mass for ce in batch.corners] == [None] * 4
        assert [ce.mass_std for ce in batch.corners] == [None] * 4
        assert batch.vehicle.status == EstStatus.INIT and batch.vehicle.total_mass is None
    for ce, true in zip(last.corners, MASSES, strict=True):
        assert ce.status == EstStatus.CONVERGED
        assert abs(ce.mass / true - 1) < 0.03
    assert last.vehicle.status == EstStatus.CONVERGED and last.vehicle.corner_mask == 0xF
    assert last.vehicle.total_mass == pytest.approx(sum(ce.mass for ce in last.corners))


def test_short_gaps_are_bridged_without_status_change(record):
    zu, zs = (a[:12000] for a in record)
    rng = np.random.default_rng(5)
    drop = rng.random((zu.shape[0], 4)) < 0.01
    drop[:600] = False
    # No two consecutive drops of a corner here, so every gap is 1 sample long.
    drop[1:] &= ~drop[:-1]
    pipe = EstimatorPipeline()
    batches = feed(pipe, zu, zs, skip=lambda k, c: drop[k, c])
    assert pipe.counters.bridged == int(drop[: zu.shape[0] - 5].sum())
    assert pipe.counters.long_gaps == 0
    late = [b for b in batches if b.time_s > 5.0]
    assert all(ce.status != EstStatus.DEGRADED for b in late for ce in b.corners)
    clean = feed(EstimatorPipeline(), zu, zs)
    for a, b in zip(batches[-1].corners, clean[-1].corners, strict=True):
        assert a.mass == pytest.approx(b.mass, rel=0.01)


@pytest.mark.parametrize("method", ["ml", "paper"])
def test_long_gap_degrades_one_corner_and_leaves_the_others_alone(record, method):
    zu, zs = (a[:10000] for a in record)
    gap = range(4000, 4200)  # FR silent for 1 s
    cfg = PipelineConfig() if method == "ml" else PipelineConfig(estimator=PceConfig())
    pipe = EstimatorPipeline(cfg)
    batches = feed(pipe, zu, zs, skip=lambda k, c: c == 1 and k in gap)
    clean = feed(EstimatorPipeline(cfg), zu, zs)
    assert pipe.counters.long_gaps == 1 and pipe.counters.timeouts == 1
    by_sample = {b.sample: b for b in batches}
    # The corners share only PCE-ML's pooled damper information: a gap on FR moves the
    # others' masses by ~1e-6 there (measured), not at all with the paper's method.
    tolerance = 1e-4 if method == "ml" else 0.0
    for b in clean:
        g = by_sample[b.sample]
        for c in (0, 2, 3):
            if b.corners[c].mass is None:  # INIT
                assert g.corners[c].mass is None
                continue
            assert g.corners[c].mass == pytest.approx(b.corners[c].mass, rel=tolerance)
    during = [b for b in batches if 4000 <= b.sample < 4200]
    assert during and all(b.corners[1].status == EstStatus.DEGRADED for b in during)
    assert all(b.vehicle.status == EstStatus.DEGRADED for b in during)
    # After the gap, re-settling for 2 s without adapting: the mass is held.
    resettle = [b for b in batches if 4200 <= b.sample < 4600]
    assert all(b.corners[1].status == EstStatus.DEGRADED for b in resettle)
    assert len({b.corners[1].mass for b in during + resettle}) == 1
    assert batches[-1].corners[1].status in (EstStatus.CONVERGING, EstStatus.CONVERGED)


def test_silent_corner_becomes_fault_with_values_not_available(record):
    zu, zs = (a[:4000] for a in record)
    pipe = EstimatorPipeline()
    batches = feed(pipe, zu, zs, skip=lambda k, c: c == 3 and k >= 1000)
    assert batches[-1].corners[3].status == EstStatus.FAULT
    assert batches[-1].corners[3].mass is None and batches[-1].corners[3].mass_std is None
    mid = [b for b in batches if 1021 <= b.sample < 1400]  # silent > 100 ms, < 2 s
    assert all(b.corners[3].status == EstStatus.DEGRADED for b in mid)
    assert batches[-1].vehicle.corner_mask == 0b0111
    assert batches[-1].vehicle.status == EstStatus.DEGRADED
    # Three corners keep their pace: the silent one does not hold them up.
    assert pipe.counters.samples == 4000


def test_sensor_status_frames_degrade_or_fault_the_corner(record):
    zu, zs = (a[:3000] for a in record)
    pipe = EstimatorPipeline()
    feed(pipe, zu[:1000], zs[:1000])
    pipe.sensor_status(2, SensorStatus.SATURATED)
    pipe.sensor_status(0, SensorStatus.FAULT)
    batches = feed(pipe, zu, zs, start=1000, skip=lambda k, c: k == 1000 and c in (0, 2))
    assert batches[0].corners[0].status == EstStatus.FAULT
    assert batches[0].corners[2].status == EstStatus.DEGRADED
    # Good frames clear the sensor fault.
    assert batches[5].corners[0].status != EstStatus.FAULT


def test_commands_hold_resume_reset_and_reject(record):
    zu, zs = (a[:8000] for a in record)
    pipe = EstimatorPipeline()
    feed(pipe, zu[:4000], zs[:4000])
    assert pipe.command(Command.HOLD, 0b0001)
    held = feed(pipe, zu, zs, start=4000)[:-1]
    assert all(b.corners[0].status == EstStatus.HOLD for b in held)
    assert len({b.corners[0].mass for b in held}) == 1
    assert len({b.corners[1].mass for b in held}) > 1
    assert pipe.command(Command.RESUME, 0b0001)
    assert pipe.command(Command.RESET, 0b1000)
    assert pipe.estimator.mass[3] == pytest.approx(1008.0)
    assert not pipe.command(9, 0b0001)
    assert not pipe.command(Command.HOLD, 0)
    assert pipe.counters.commands == 3 and pipe.counters.rejected_commands == 2


def test_sample_index_wraps_and_late_and_duplicate_frames_are_dropped(record):
    zu, zs = (a[:2000] for a in record)
    pipe = EstimatorPipeline()
    batches = feed(pipe, zu, zs, first_index=65000)
    assert pipe.counters.resyncs == 0 and pipe.counters.long_gaps == 0
    assert batches[-1].time_s == pytest.approx((len(batches) - 1) * 0.1)
    nxt = (65000 + 2000) % 65536
    assert pipe.push(0, nxt, 0.0, 0.0) == []  # waits for the other three corners
    assert pipe.push(0, nxt, 0.0, 0.0) == [] and pipe.counters.duplicates == 1
    assert pipe.push(1, (nxt - 50) % 65536, 0.0, 0.0) == [] and pipe.counters.late == 1


def test_a_saved_state_keeps_what_was_learned_and_restarts_the_filters(record):
    zu, zs = (a[:9000] for a in record)
    first = EstimatorPipeline()
    feed(first, zu[:3000], zs[:3000])
    state = json.loads(json.dumps(first.state_dict()))
    # Straight on, or after a restart 10 s later (kill -9, reboot): the same.
    for start in (3000, 5000):
        later = EstimatorPipeline()
        later.load_state_dict(state)
        kept = later.estimator.mass.copy()
        # To 0.05 %: PCE-ML pools the dampers at its checks (every 2 s) and applies the shift in
        # between; a loaded state pools afresh at the saved estimate (measured: 0.04 %, 0.3 kg).
        np.testing.assert_allclose(kept, first.estimator.mass, rtol=6e-4)
        assert later.counters == first.counters
        out = feed(later, zu, zs, start=start)
        # A new stream, not a gap: every filter restarts and re-settles for 2 s, holding
        # the learned mass, and the corners then adapt on without a second INIT.
        assert later.counters.long_gaps == first.counters.long_gaps
        settling = [b for b in out if b.time_s < 2.0]
        assert all(ce.status == EstStatus.DEGRADED for b in settling for ce in b.corners)
        for b in settling:
            np.testing.assert_array_equal([c.mass for c in b.corners], kept)
        assert all(ce.status != EstStatus.INIT for b in out for ce in b.corners)
        assert out[-1].corners[0].status in (EstStatus.CONVERGING, EstStatus.CONVERGED)


def test_state_of_another_configuration_is_refused():
    state = EstimatorPipeline().state_dict()
    other = EstimatorPipeline(PipelineConfig(estimator=PceConfig(order=5)))
    with pytest.raises(StateFileError, match=r"saved with configuration .* this daemon has"):
        other.load_state_dict(state)
    with pytest.raises(StateFileError, match=r"not an EstimatorPipeline state"):
        EstimatorPipeline().load_state_dict({"kind": "x"})
    with pytest.raises(StateFileError, match=r"'adapted' has 3 values, expected 4"):
        EstimatorPipeline().load_state_dict({**state, "adapted": [0, 0, 0]})


def test_idle_bus_degrades_then_faults(record):
    zu, zs = (a[:500] for a in record)
    pipe = EstimatorPipeline()
    assert pipe.idle(1.0) is None
    feed(pipe, zu, zs)
    assert all(c.status == EstStatus.DEGRADED for c in pipe.idle(0.15).corners)
    assert all(c.status == EstStatus.FAULT for c in pipe.idle(2.5).corners)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"bridge_samples": 0}, r"bridge_samples 0 must be an integer >= 1"),
        ({"publish_every": 2.5}, r"publish_every 2.5 must be an integer >= 1"),
        ({"resettle_s": -1.0}, r"resettle_s -1.0 must be a finite number >= 0"),
        ({"fault_s": float("inf")}, r"fault_s inf must be a finite number >= 0"),
        ({"bridge_samples": 30}, r"bridge_samples 30 must be below silent_samples 20"),
    ],
)
def test_pipeline_config_refuses_invalid_values(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        PipelineConfig(**kwargs)


def test_one_rebooted_sensor_does_not_take_the_other_corners_with_it(record):
    zu, zs = (a[:8000] for a in record)
    pipe = EstimatorPipeline()
    feed(pipe, zu[:4000], zs[:4000], first_index=30000)
    # FL's module reboots: its SampleIndex restarts at 0, the other three go on.
    batches = []
    for k in range(4000, 8000):
        for c in range(4):
            idx = (k - 4000) if c == 0 else (30000 + k) % 65536
            batches.extend(pipe.push(c, idx, float(zu[k, c]), float(zs[k, c])))
    assert pipe.counters.resyncs == 0 and pipe.counters.misaligned == 4000
    last = batches[-1]
    assert last.corners[0].status == EstStatus.FAULT
    assert all(
        last.corners[c].status in (EstStatus.CONVERGING, EstStatus.CONVERGED) for c in (1, 2, 3)
    )
    assert np.diff([b.time_s for b in batches]).max() < 0.11


@pytest.mark.parametrize(("first_index", "resyncs", "jumps"), [(6000, 1, 0), (30000, 0, 4)])
def test_a_restart_of_every_sensor_resynchronizes_once(record, first_index, resyncs, jumps):
    zu, zs = (a[:8000] for a in record)
    pipe = EstimatorPipeline()
    feed(pipe, zu[:4000], zs[:4000], first_index=first_index)
    pipe.sensor_status(0, SensorStatus.SATURATED)
    batches = feed(pipe, zu, zs, start=4000, first_index=-4000)  # all restart at index 0
    # From 10000 back to 0 is a resync; from 34000 to 0 reads as a jump ahead (the wrap
    # cannot tell). Either is taken once two corners agree (FL's first frame waited).
    assert pipe.counters.misaligned == 1
    assert pipe.counters.resyncs == resyncs and pipe.counters.long_gaps == jumps
    # Re-settled after the restart, SATURATED's hold included: fresh again 3 s on.
    after = [b for b in batches if b.time_s > batches[0].time_s + 3.0]
    assert after and all(ce.status != EstStatus.DEGRADED for b in after for ce in b.corners)
    assert np.all(np.diff([b.time_s for b in batches]) > 0)


def test_hold_and_waiting_samples_do_not_survive_a_restart(record):
    zu, zs = (a[:6000] for a in record)
    first = EstimatorPipeline()
    feed(first, zu[:3000], zs[:3000])
    assert first.command(Command.HOLD, 0b1111)
    for c in range(2):  # FL and FR of sample 3000 are waiting for RL and RR
        first.push(c, 3000, float(zu[3000, c]), float(zs[3000, c]))
    resumed = EstimatorPipeline()
    resumed.load_state_dict(json.loads(json.dumps(first.state_dict())))
    assert not any(corner.hold for corner in resumed.corners)
    assert resumed.counters.commands == 1
    tail = []
    for k in range(3000, 6000):
        for c in range(4):
            if k == 3000 and c < 2:
                continue
            tail.extend(resumed.push(c, k, float(zu[k, c]), float(zs[k, c])))
    assert tail and all(ce.status != EstStatus.HOLD for b in tail for ce in b.corners)
    # Adapting again once re-settled: the HOLD of the daemon before is not in force.
    assert len({b.corners[0].mass for b in tail}) > 1
    assert tail[-1].corners[0].status in (EstStatus.CONVERGING, EstStatus.CONVERGED)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_an_update_that_would_overflow_is_contained(record):
    # Accelerations near the wire's limit and a gain near float's: e * gamma * grad
    # overflows, which a configuration may ask for but a frame must never crash.
    zu, zs = (np.clip(20 * a[:2000], -163.0, 163.0) for a in record)
    pipe = EstimatorPipeline(PipelineConfig(estimator=PceConfig(gains=(1e308, 1e308))))
    batches = feed(pipe, zu, zs)  # must not raise
    assert pipe.counters.estimator_faults > 0
    assert all(np.isfinite(ce.mass) for b in batches for ce in b.corners if ce.mass is not None)
