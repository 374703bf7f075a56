"""How tests/data/replay_guard.blf was made (run once, on main at 5a1ec74; kept as a record).

``python tests/data/make_replay_guard.py OUT.blf`` writes a 30 s four-corner drive whose
frames exercise every path of the estimator node: a SampleIndex wrap, a long and a short
sensor dropout, SATURATED and stuck (FAULT) sensors, random bit flips, lost and repeated
frames, EstimatorCmd HOLD / RESUME / RESET and rejected commands, three seconds of bus
silence followed by a jump ahead in SampleIndex, a restart of every sensor at index 0 and
one sensor module rebooting alone.

The committed log is frozen: rerunning this script after a change to the simulator gives
another log, and the expected CSV (tests/data/replay_guard.csv, from ``can-mass replay``
on main at 5a1ec74) only describes the committed one.
"""

from __future__ import annotations

import sys

import can
import numpy as np

from can_mass.sim import Scenario, SensorFault, simulate
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import SUSP_ACCEL_NAMES, Command, load_database
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.logs import write_log

TS = 0.005
START_INDEX = 65000  # wraps after 536 samples
SILENCE = (20.0, 23.0)  # every sensor silent [s]
JUMP = 600  # SampleIndex skipped over the silence, besides its own 600 samples
RESTART_AT = 26.0  # every sensor restarts at SampleIndex 0
REBOOT_AT = 28.0  # FL alone restarts at SampleIndex 100


def _sample_index(k: int, t: float) -> int:
    """SampleIndex (unwrapped) every sensor sends for sample ``k`` at ``t`` [s]."""
    if t >= RESTART_AT:
        return k - round(RESTART_AT / TS)
    return START_INDEX + k + (JUMP if t >= SILENCE[1] else 0)


def _frames() -> list[can.Message]:
    scenario = Scenario(
        model="quarter-car",  # the world the frozen log was made in
        duration=30.0,
        masses=(803.0, 880.0, 1100.0, 1250.0),
        seed=5,
        sensor_faults=(
            SensorFault("dropout", 1, 5.0, 5.6),
            SensorFault("dropout", 2, 8.0, 8.012),
            SensorFault("saturation", 3, 12.0, 12.5),
            SensorFault("stuck", 0, 14.0, 14.3),
        ),
    )
    res = simulate(scenario)
    enc = Encoder()
    frames = []
    for k in range(res.time.size):
        t = k * TS
        if SILENCE[0] <= t < SILENCE[1]:
            continue
        index = _sample_index(k, t)
        for c in range(4):
            if not res.present[k, c]:
                continue
            index_c = 100 + k - round(REBOOT_AT / TS) if c == 0 and t >= REBOOT_AT else index
            frames.append(
                enc.encode(
                    SUSP_ACCEL_NAMES[c],
                    {
                        "SensorStatus": int(res.sensor_status[k, c]),
                        "SampleIndex": index_c % 65536,
                        "SprungAccel": float(res.zs_dd[k, c]),
                        "UnsprungAccel": float(res.zu_dd[k, c]),
                    },
                    timestamp=t,
                )
            )
    return frames


def _commands(enc: Encoder) -> list[can.Message]:
    def cmd(t: float, command: int, mask: int) -> can.Message:
        return enc.encode("EstimatorCmd", {"Command": command, "CornerMask": mask}, timestamp=t)

    bad_crc = cmd(17.0, Command.RESET, 0xF)
    bad_crc.data[0] ^= 0x5A
    return [
        cmd(9.0, Command.HOLD, 0b0011),
        cmd(11.0, Command.RESUME, 0b0011),
        cmd(16.0, Command.RESET, 0b1000),
        bad_crc,
        _no_corner_hold(18.0),
    ]


def _no_corner_hold(t: float) -> can.Message:
    """HOLD for CornerMask 0, outside the DBC's range: valid E2E, rejected and counted."""
    msg = load_database().get_message_by_name("EstimatorCmd")
    fields = {"CRC": 0, "Counter": 7, "Command": int(Command.HOLD), "CornerMask": 0}
    payload = bytearray(msg.encode(fields, strict=False))
    payload[0] = e2e_crc(msg.frame_id, payload)
    return can.Message(
        timestamp=t, arbitration_id=msg.frame_id, is_extended_id=False, data=bytes(payload)
    )


def _damage(frames: list[can.Message], rng: np.random.Generator) -> list[can.Message]:
    out = []
    for frame in frames:
        r = rng.random()
        if r < 0.005:
            continue  # lost
        f = frame
        if r < 0.008:
            data = bytearray(frame.data)
            data[int(rng.integers(1, 8))] ^= 1 << int(rng.integers(0, 8))
            f = can.Message(
                timestamp=frame.timestamp,
                arbitration_id=frame.arbitration_id,
                is_extended_id=False,
                data=bytes(data),
            )
        out.append(f)
        if 0.008 <= r < 0.010:
            out.append(f)  # repeated
    return out


def main(path: str) -> int:
    frames = _damage(_frames(), np.random.default_rng(2009))
    frames += _commands(Encoder())
    frames.sort(key=lambda m: m.timestamp)  # stable: a command goes after its sample's frames
    print(f"{write_log(path, frames)} frames written to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
