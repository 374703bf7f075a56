"""The bulk pipeline against the streaming one: the same batches from the same samples.

Both take the samples a FrameChecker accepted from a real drive with faults (drops, CRC
damage, repeats, a corner silent for 3 s, a hole of the whole bus); every published batch
must match, statuses exactly and values to 1e-9 relative, for both estimators.
"""

from __future__ import annotations

import can
import numpy as np
import pytest

from can_mass.core.bulk import BulkPipeline, StreamingNeeded
from can_mass.core.pipeline import EstimatorPipeline, PipelineConfig
from can_mass.estimation import PceConfig, PceMlConfig, VehicleConfig
from can_mass.wire.codec import FrameChecker
from can_mass.wire.dbc import SUSP_ACCEL_IDS

PAPER = PipelineConfig(estimator=PceConfig())
ML = PipelineConfig(estimator=PceMlConfig())
VEHICLE = PipelineConfig(estimator=VehicleConfig())  # the default since issue 19


def faulty(frames, seed, dropout=True):
    """Drops, CRC damage, repeats and foreign frames; with ``dropout``, RL silent for 3 s
    from frame 4000 and every corner silent for 6 samples from frame 9000."""
    rng = np.random.default_rng(seed)
    out = []
    for i, frame in enumerate(frames):
        f, r = frame, rng.random()
        if dropout and 4000 <= i < 4000 + 4 * 600 and f.arbitration_id == 0x112:
            continue
        if dropout and 9000 <= i < 9024:
            continue
        if r < 0.01:
            continue
        if r < 0.015:
            data = bytearray(f.data)
            data[int(rng.integers(1, 8))] ^= 1 << int(rng.integers(0, 8))
            f = can.Message(
                timestamp=f.timestamp, arbitration_id=f.arbitration_id, data=bytes(data)
            )
        out.append(f)
        if r > 0.997:
            out.append(f)
        if r > 0.995:
            out.append(
                can.Message(
                    timestamp=f.timestamp,
                    arbitration_id=0x18FEF100,
                    is_extended_id=True,
                    data=b"\x01" * 8,
                )
            )
    return out


def _accepted(frames):
    checker = FrameChecker(ids=SUSP_ACCEL_IDS)
    out = []
    for f in frames:
        values = checker.check(f).values
        if values is not None:
            out.append(
                (
                    SUSP_ACCEL_IDS.index(f.arbitration_id),
                    int(values["SampleIndex"]),
                    float(values["UnsprungAccel"]),
                    float(values["SprungAccel"]),
                )
            )
    return out


def _streamed(samples, config):
    pipe = EstimatorPipeline(config)
    return [b for s in samples for b in pipe.push(*s)], pipe


def _bulk(samples, config, chunk):
    pipe = BulkPipeline(config)
    batches = []
    for start in range(0, len(samples), chunk):
        part = samples[start : start + chunk]
        c, k, zu, zs = (np.array(x) for x in zip(*part, strict=True))
        batches += pipe.push_frames(c, k, zu, zs)
    return batches + pipe.finish(), pipe


def _same(a, b):
    assert (a.time_s, a.sample) == (b.time_s, b.sample)
    for x, y in zip(a.corners, b.corners, strict=True):
        assert x.status == y.status
        for u, v in zip(
            (x.mass, x.mass_std, x.damping, x.damping_ext, x.damping_cmp),
            (y.mass, y.mass_std, y.damping, y.damping_ext, y.damping_cmp),
            strict=True,
        ):
            assert (u is None) == (v is None)
            if u is not None:
                assert u == pytest.approx(v, rel=1e-9)
    assert (a.vehicle.status, a.vehicle.corner_mask) == (b.vehicle.status, b.vehicle.corner_mask)
    assert (a.body is None) == (b.body is None)
    if a.body is not None:
        assert a.body.status == b.body.status
        for u, v in zip(
            (a.vehicle.total_mass, a.body.cg_from_front, a.body.cg_lateral, *a.body.axle_load),
            (b.vehicle.total_mass, b.body.cg_from_front, b.body.cg_lateral, *b.body.axle_load),
            strict=True,
        ):
            assert (u is None) == (v is None)
            if u is not None:
                assert u == pytest.approx(v, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    ("config", "seconds", "chunk"),
    [(PAPER, 30.0, 5000), (ML, 12.0, 1777), (VEHICLE, 30.0, 1777)],
    ids=["paper", "ml", "vehicle"],
)
def test_bulk_batches_equal_the_streamed_ones_on_a_drive_with_faults(
    frames, config, seconds, chunk
):
    samples = _accepted(faulty(frames[: int(800 * seconds)], seed=3))
    want, streamed = _streamed(samples, config)
    got, bulk = _bulk(samples, config, chunk)
    assert len(got) == len(want) > 0
    for a, b in zip(got, want, strict=True):
        _same(a, b)
    assert bulk.counters == streamed.counters
    c = streamed.counters
    assert c.bridged > 0 and c.long_gaps > 0 and c.timeouts > 0
    statuses = {ce.status.name for b in want for ce in b.corners}
    assert {"FAULT", "DEGRADED", "INIT"} <= statuses


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        (lambda s: [*s[:103], s[104], s[103], *s[105:]], "behind a later sample"),
        (lambda s: [*s[:100], s[99], *s[100:]], "twice"),
        (lambda s: s[:100] + [(c, (k + 5000) % 65536, u, z) for c, k, u, z in s[100:]], "jumps"),
    ],
    ids=["out of order", "repeated sample", "jump"],
)
def test_what_the_bulk_pipeline_cannot_take_is_handed_back(frames, change, reason):
    samples = change(_accepted(frames[:800]))
    c, k, zu, zs = (np.array(x) for x in zip(*samples, strict=True))
    with pytest.raises(StreamingNeeded, match=reason):
        BulkPipeline(PAPER).push_frames(c, k, zu, zs)


def test_a_pipeline_that_got_no_sample_finishes_with_nothing():
    pipe = BulkPipeline(PAPER)
    empty = np.array([], dtype=np.int64)
    assert pipe.push_frames(empty, empty, empty.astype(float), empty.astype(float)) == []
    assert pipe.finish() == []
