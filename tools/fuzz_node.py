"""Fuzz the estimator node and the gateway with random frames on every ID they read.

    python tools/fuzz_node.py                   # 10^6 fuzz frames, seed 0
    python tools/fuzz_node.py --frames 10000 --seed 3

The fuzz frames are interleaved with a genuine four-corner drive (so that there are
estimates to corrupt), in bursts: for 1 s of every 5 s of the drive one fuzz frame after
each genuine frame, for the other 4 s one after every 16th (a corner that the burst put
to FAULT as taken over by a second sender is estimated again, under fuzz). Of the fuzz
frames, on an ID
drawn from every ID the node reads (SuspAccel_*, EstimatorCmd) and the gateway reads
(MassEst_*, DamperEst, VehicleMass, EstimatorDiag):

* a half carry random bytes (any length 0..8 one time in ten),
* a half carry random bytes with a valid E2E CRC, a quarter of those with a counter
  that follows the ID's previous one (so that the counter check lets them in).

Every frame goes to an :class:`EstimatorNode` (with a command key, as in production)
and to a :class:`GatewayView`. The run fails, exit 1, on any exception, on any
published mass outside the estimator's prior (PCE-ML reports a mass beyond it at the
prior's edge) or not finite, and on any value the gateway accepts outside the DBC's
physical limits. It prints the frames per second and what the node counted.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass.core.node import EstimatorNode
from can_mass.services.gateway import GatewayView
from can_mass.services.simulator import log_frames
from can_mass.sim import Scenario
from can_mass.wire.dbc import (
    DAMPER_EST_ID,
    ESTIMATOR_CMD_ID,
    ESTIMATOR_DIAG_ID,
    MASS_EST_IDS,
    SUSP_ACCEL_IDS,
    VEHICLE_MASS_ID,
    signal_range,
)
from can_mass.wire.e2e import COUNTER_MODULUS, e2e_crc

#: Every ID the node or the gateway reads.
FUZZ_IDS = (
    *SUSP_ACCEL_IDS,
    ESTIMATOR_CMD_ID,
    *MASS_EST_IDS,
    DAMPER_EST_ID,
    VEHICLE_MASS_ID,
    ESTIMATOR_DIAG_ID,
)
#: The drive the fuzz frames are mixed into [s] (repeated, SampleIndex running on).
DRIVE_S = 60.0
#: Genuine frames per fuzz cycle (5 s), of which the first BURST each carry a fuzz frame
#: and the others one in SPARSE_EVERY.
CYCLE, BURST, SPARSE_EVERY = 4000, 800, 16


@dataclass
class FuzzReport:
    """What a run found: ``failures`` is empty when it found nothing."""

    frames: int = 0
    fuzz_frames: int = 0
    seconds: float = 0.0
    estimates: int = 0  # published corner masses checked against the prior
    failures: list[str] = field(default_factory=list)
    diag: dict[str, int] = field(default_factory=dict)


def _fuzz_frame(rng: np.random.Generator, counters: dict[int, int], t: float) -> can.Message:
    fid = int(FUZZ_IDS[rng.integers(len(FUZZ_IDS))])
    length = int(rng.integers(0, 9)) if rng.random() < 0.1 else 8
    data = bytearray(rng.integers(0, 256, length, dtype=np.uint8).tobytes())
    if length == 8 and rng.random() < 0.5:
        if rng.random() < 0.25:
            counter = (counters.get(fid, 0) + 1) % COUNTER_MODULUS
            counters[fid] = counter
            data[1] = (data[1] & 0xF0) | counter
        data[0] = e2e_crc(fid, data)
    return can.Message(timestamp=t, arbitration_id=fid, is_extended_id=False, data=bytes(data))


def _check_published(node: EstimatorNode, lo: float, hi: float, report: FuzzReport) -> None:
    for pub in node.take_published():
        for ce in pub.batch.corners:
            m = ce.mass
            if m is not None and not (math.isfinite(m) and lo - 1e-6 <= m <= hi + 1e-6):
                report.failures.append(f"corner {ce.corner} mass {m} outside [{lo}, {hi}]")
            elif m is not None:
                report.estimates += 1


def _check_gateway(view: GatewayView, got: object, limit: float, report: FuzzReport) -> None:
    if got is None:
        return
    _, values, _ = got  # type: ignore[misc]
    mass = values.get("SprungMass")
    if mass is not None and not 0.0 <= mass <= limit:
        report.failures.append(f"gateway accepted SprungMass {mass}")


def fuzz(n_frames: int, seed: int = 0, key: bytes = bytes(range(16))) -> FuzzReport:
    """Run ``n_frames`` fuzz frames among genuine ones; see the module docstring."""
    rng = np.random.default_rng(seed)
    genuine = list(log_frames(Scenario(duration=DRIVE_S, seed=seed)))
    period = genuine[-1].timestamp + 0.005
    node = EstimatorNode(command_key=key)
    lo, hi = node.pipeline.config.estimator.mass_range
    view = GatewayView()
    limit = signal_range("MassEst_FL", "SprungMass")[1]
    report = FuzzReport()
    counters: dict[int, int] = {}
    start = time.perf_counter()
    i = 0
    while report.fuzz_frames < n_frames:
        lap, j = divmod(i, len(genuine))
        real = genuine[j]
        t = real.timestamp + lap * period
        phase = i % CYCLE
        i += 1
        msgs = [
            can.Message(
                timestamp=t,
                arbitration_id=real.arbitration_id,
                is_extended_id=False,
                data=_next_lap(real.arbitration_id, real.data, lap),
            )
        ]
        if phase < BURST or phase % SPARSE_EVERY == 0:
            msgs.append(_fuzz_frame(rng, counters, t))
            report.fuzz_frames += 1
        for msg in msgs:
            try:
                node.receive(msg, t)
                node.tick(t)
                _check_published(node, lo, hi, report)
                _check_gateway(view, view.receive(msg), limit, report)
            except Exception:  # noqa: BLE001  (the point: any exception is a finding)
                report.failures.append(f"frame {msg}: {traceback.format_exc(limit=3)}")
            report.frames += 1
        if len(report.failures) > 20:
            break
    report.seconds = time.perf_counter() - start
    report.diag = node.diag_counters()
    return report


def _next_lap(fid: int, data: bytearray, lap: int) -> bytes:
    """A genuine frame of a later lap of the drive: SampleIndex moved on, CRC anew."""
    if not lap:
        return bytes(data)
    out = bytearray(data)
    index = int.from_bytes(out[2:4], "little")
    shift = round(DRIVE_S / 0.005) * lap
    out[2:4] = ((index + shift) % 65536).to_bytes(2, "little")
    out[0] = e2e_crc(fid, out)
    return bytes(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="fuzz frames")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    report = fuzz(args.frames, args.seed)
    rate = report.frames / report.seconds if report.seconds else float("nan")
    print(
        f"fuzz_node: {report.fuzz_frames} fuzz frames among {report.frames} frames, seed "
        f"{args.seed}, in {report.seconds:.1f} s ({rate:,.0f} frames/s); "
        f"{report.estimates} published corner masses checked against the prior"
    )
    print("fuzz_node: node counted " + ", ".join(f"{k} {v}" for k, v in report.diag.items()))
    for failure in report.failures[:20]:
        print(f"fuzz_node: FAILURE {failure}")
    print(f"fuzz_node: {len(report.failures)} failures")
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())
