"""Log files through python-can (.log/.asc/.blf), and the stock cantools decoder on them."""

from __future__ import annotations

import gzip
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from can_mass.errors import LogFileError
from can_mass.wire.codec import Encoder, FrameChecker, FrameClass
from can_mass.wire.dbc import CORNERS, EstStatus, SensorStatus
from can_mass.wire.logs import (
    LOG_SUFFIXES,
    ReadReport,
    frames_to_chunks,
    open_log_writer,
    read_chunks,
    read_log,
    scan_log,
    scan_numbered,
    write_log,
)
from tests.support import run_while_working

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
    if suffix == ".mf4":
        pytest.importorskip("asammdf", reason="the mf4 extra")
    frames = _frames()
    path = tmp_path / f"drive{suffix}"
    assert write_log(path, frames) == len(frames)
    back = list(read_log(path))
    assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in back] == [
        (m.arbitration_id, bytes(m.data), False) for m in frames
    ]
    # .asc and .blf store times relative to the file's start; .trc in milliseconds.
    t0, s0 = back[0].timestamp, frames[0].timestamp
    assert [m.timestamp - t0 for m in back] == pytest.approx(
        [m.timestamp - s0 for m in frames], abs=1e-3 if ".trc" in suffix else 1e-5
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
    dbc = str(REPO / "dbc" / "can_mass.dbc")
    done = run_while_working(
        [sys.executable, "-m", "cantools", "decode", "--single-line", dbc], input=log.read_text()
    )
    assert done.returncode == 0, done.stderr
    out = done.stdout.splitlines()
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


@pytest.mark.parametrize("name", ["drive.txt", "drive", "drive.blf.gz"])
def test_unknown_suffix(tmp_path, name):
    path = tmp_path / name
    path.write_text("x")
    with pytest.raises(LogFileError, match=r"unknown suffix .* expected one of \.log, \.asc, "):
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


def _damaged_copy(path, tmp_path):
    """The log at ``path`` with a line in the middle cut in half and the last line cut."""
    lines = path.read_text().splitlines(True)
    middle = len(lines) // 2
    lines[middle] = lines[middle][: len(lines[middle]) // 2] + "\n"
    lines[-1] = lines[-1][:12]
    out = tmp_path / ("damaged" + "".join(path.suffixes))
    out.write_text("".join(lines))
    return out, middle + 1, len(lines)


@pytest.mark.parametrize("suffix", [".log", ".trc", ".csv"])
def test_a_damaged_line_is_skipped_with_its_number_and_the_rest_is_read(tmp_path, suffix):
    frames = _frames(10)
    clean = tmp_path / f"clean{suffix}"
    write_log(clean, frames)
    damaged, bad_line, last_line = _damaged_copy(clean, tmp_path)
    report = ReadReport(damaged)
    back = list(scan_log(damaged, report))
    assert len(back) == len(frames) - 2
    assert report.damaged_at[0] == bad_line
    assert report.truncated_at == last_line
    problems = report.problems()
    assert f"line {bad_line}" in problems[0] and f"truncated at line {last_line}" in problems
    with pytest.raises(LogFileError, match=rf"damaged\..* cannot be read: .*line {bad_line}"):
        list(read_log(damaged))


def test_time_going_backwards_is_counted(tmp_path):
    frames = _frames(4)
    frames[5].timestamp, frames[9].timestamp = 1.0, 2.0
    path = tmp_path / "shuffled.csv"
    write_log(path, frames)
    report = ReadReport(path)
    assert len(list(scan_log(path, report))) == len(frames)
    assert report.backwards == 2 and report.first_backwards_at == 7  # header + 6th frame
    assert "time goes backwards 2 times (first at line 7)" in report.problems()


def test_a_truncated_gzip_log_is_read_up_to_the_cut(tmp_path):
    path = tmp_path / "drive.log.gz"
    write_log(path, _frames(200))
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    report = ReadReport(cut)
    back = list(scan_log(cut, report))
    assert 0 < len(back) < 800 and report.truncated_at is not None


def test_a_blf_cut_short_is_truncated(tmp_path):
    path = tmp_path / "drive.blf"
    write_log(path, _frames(2000))
    cut = tmp_path / "cut.blf"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    report = ReadReport(cut)
    back = list(scan_log(cut, report))
    assert 0 < len(back) < 8000
    assert report.truncated_at is not None or report.failed_at is not None
    assert report.problems()


@pytest.mark.parametrize("suffix", [".log", ".log.gz"])
def test_the_numpy_candump_reader_gives_python_cans_frames(tmp_path, suffix):
    """Plain lines, other layouts (remote, extended, FD, error, spacing) and damage."""
    path = tmp_path / f"mixed{suffix}"
    write_log(path, _frames(30))
    extra = [
        "(1.5) can1 1FFFFFFF#0011223344556677 R",
        "(1.6) vcan0 123#R",
        "(1.7) vcan0 123##1112233",
        "(1.8) vcan0 20000080#0000000000000000",
        "(1.9)  vcan0  110#3100000057003100",
        "not a candump line at all",
        "(2.0) vcan0 110#31000000570031F",
        "(2.1) vcan0 110#310000005700",
        "",
        "(123456789.123456) vcan0 110#0102030405060708 T",
    ]
    opener = gzip.open if suffix.endswith(".gz") else open
    with opener(path, "at") as f:
        f.write("\n".join(extra) + "\n")
    report_numpy, report_can = ReadReport(path), ReadReport(path)
    (fast,) = read_chunks(path, report_numpy)
    (ref,) = frames_to_chunks(scan_numbered(path, report_can))
    for a, b in zip(fast, ref, strict=True):
        assert a.tolist() == b.tolist()
    assert report_numpy.damaged_at == report_can.damaged_at != []
    assert report_numpy.problems() == report_can.problems()
