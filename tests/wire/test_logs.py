"""Log files through python-can (.log/.asc/.blf), and the stock cantools decoder on them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from can_mass.errors import LogFileError
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from can_mass.wire.dbc import CORNERS, EstStatus, SensorStatus
from can_mass.wire.logs import LOG_SUFFIXES, open_log_writer, read_log, write_log

REPO = Path(__file__).resolve().parents[2]


def _frames(n_samples=25, seed=5):
    rng = np.random.default_rng(seed)
    enc = Encoder()
    frames = []
    for k in range(n_samples):
        for i, corner in enumerate(CORNERS):
            frames.append(
                enc.encode(
                    f"SuspAccel_{corner}",
                    {
                        "SensorStatus": SensorStatus.OK,
                        "SampleIndex": k,
                        "SprungAccel": round(float(rng.normal(0, 3)), 3),
                        "UnsprungAccel": round(float(rng.normal(0, 9)), 3),
                    },
                    timestamp=1000.0 + k * 0.005 + i * 1e-4,
                )
            )
    return frames


@pytest.mark.parametrize("suffix", LOG_SUFFIXES)
def test_write_then_read_every_format(tmp_path, suffix):
    frames = _frames()
    path = tmp_path / f"drive{suffix}"
    assert write_log(path, frames) == len(frames)
    back = list(read_log(path))
    assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in back] == [
        (m.arbitration_id, bytes(m.data), False) for m in frames
    ]
    # .asc and .blf store times relative to the file's start.
    t0, s0 = back[0].timestamp, frames[0].timestamp
    assert [m.timestamp - t0 for m in back] == pytest.approx(
        [m.timestamp - s0 for m in frames], abs=1e-5
    )
    checker = FrameChecker()
    assert all(checker.check(m).frame_class == FrameClass.OK for m in back)


def test_open_log_writer_is_a_listener(tmp_path):
    path = tmp_path / "w.log"
    frames = _frames(2)
    with open_log_writer(path) as writer:
        for frame in frames:
            writer.on_message_received(frame)
    assert len(list(read_log(path))) == len(frames)


def test_a_python_can_candump_log_decodes_with_stock_cantools(tmp_path):
    enc = Encoder()
    frames = [
        enc.encode(
            "SuspAccel_FL",
            {"SensorStatus": 0, "SampleIndex": 5, "SprungAccel": 1.23, "UnsprungAccel": -3.5},
            timestamp=1.0,
        ),
        enc.encode(
            "MassEst_FR",
            {
                "EstStatus": EstStatus.CONVERGED,
                "SprungMass": 412.7,
                "Damping": 1500,
                "MassStd": None,
            },
            timestamp=1.1,
        ),
        enc.encode(
            "VehicleMass",
            {"EstStatus": 1, "TotalMass": 1650.5, "TotalMassStd": 20.1, "CornerMask": 15},
            timestamp=1.2,
        ),
        enc.encode("EstimatorDiag", {"DiagPage": 1, "CrcErrors": 5, "Timeouts": 7}, timestamp=1.3),
        enc.encode("EstimatorCmd", {"Command": "HOLD", "CornerMask": 0b0101}, timestamp=1.4),
    ]
    log = tmp_path / "drive.log"
    write_log(log, frames)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cantools",
            "decode",
            "--single-line",
            str(REPO / "dbc" / "can_mass.dbc"),
        ],
        input=log.read_text(),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout.splitlines()
    assert len(out) == 5
    decoded = [_parse(line) for line in out]
    crcs = [f.data[0] for f in frames]
    assert decoded[0] == (
        "SuspAccel_FL",
        {
            "CRC": crcs[0],
            "Counter": 0,
            "SensorStatus": "OK",
            "SampleIndex": 5,
            "SprungAccel": (pytest.approx(1.23), "m/s^2"),
            "UnsprungAccel": (pytest.approx(-3.5), "m/s^2"),
        },
    )
    assert decoded[1] == (
        "MassEst_FR",
        {
            "CRC": crcs[1],
            "Counter": 0,
            "EstStatus": "CONVERGED",
            "SprungMass": (pytest.approx(412.7), "kg"),
            "Damping": (1500, "N*s/m"),
            "MassStd": "NOT_AVAILABLE",
        },
    )
    assert decoded[2] == (
        "VehicleMass",
        {
            "CRC": crcs[2],
            "Counter": 0,
            "EstStatus": "CONVERGING",
            "TotalMass": (pytest.approx(1650.5), "kg"),
            "TotalMassStd": (pytest.approx(20.1), "kg"),
            "CornerMask": 15,
        },
    )
    assert decoded[3] == (
        "EstimatorDiag",
        {
            "CRC": crcs[3],
            "Counter": 0,
            "DiagPage": 1,
            "CrcErrors": 5,
            "Timeouts": 7,
        },
    )
    assert decoded[4] == (
        "EstimatorCmd",
        {
            "CRC": crcs[4],
            "Counter": 0,
            "Command": "HOLD",
            "CornerMask": 5,
            "Reserved": "ZERO",
            "FreshnessTrunc": 0,
            "Mac": 0,
        },
    )


def _parse(line):
    """``... :: Name(A: 1, B: 2.5 kg, C: OK)`` -> ("Name", {"A": 1, "B": (2.5, "kg"), ...})."""
    text = line.split(" :: ", 1)[1]
    name, body = text[:-1].split("(", 1)
    fields = {}
    for item in body.split(", "):
        key, value = item.split(": ", 1)
        number, _, unit = value.partition(" ")
        try:
            parsed = int(number)
        except ValueError:
            try:
                parsed = float(number)
            except ValueError:
                fields[key] = value
                continue
        fields[key] = (parsed, unit) if unit else parsed
    return name, fields


def test_missing_file(tmp_path):
    with pytest.raises(LogFileError, match=r"log file .*nope\.log not found"):
        read_log(tmp_path / "nope.log")


@pytest.mark.parametrize("name", ["drive.csv", "drive"])
def test_unknown_suffix(tmp_path, name):
    path = tmp_path / name
    path.write_text("x")
    with pytest.raises(
        LogFileError, match=r"unknown suffix .* expected one of \.log, \.asc, \.blf"
    ):
        read_log(path)
    with pytest.raises(LogFileError, match=rf"log file .*{name}: unknown suffix"):
        write_log(path, [])


def test_missing_directory(tmp_path):
    with pytest.raises(LogFileError, match=r"directory .*no-such-dir does not exist"):
        write_log(tmp_path / "no-such-dir" / "x.log", [])


@pytest.mark.parametrize(
    ("name", "content"),
    [("garbage.log", b"this is not a candump line\n"), ("garbage.blf", b"\x00" * 200)],
)
def test_a_damaged_file_is_a_log_file_error(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(LogFileError, match=rf"log file .*{name} cannot be read"):
        list(read_log(path))


def test_messages_are_plain_python_can_messages(tmp_path):
    path = tmp_path / "one.asc"
    write_log(path, _frames(1))
    assert all(isinstance(m, can.Message) for m in read_log(path))
