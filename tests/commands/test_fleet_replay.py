"""``can-mass replay --per-file`` over a fleet of real logs written by ``can-mass simulate``.

One row per file and corner in --summary (CSV or JSON lines), a damaged file and a file of
unknown IDs among good ones (named, with the line, the others go on, exit status 1), and the
same rows from --jobs 2 and --dask local as from --jobs 1.
"""

from __future__ import annotations

import csv
import json
import shutil
import time
from pathlib import Path

import can
import pytest

from can_mass.cli import main
from can_mass.commands import replay as replay_command
from can_mass.services.replay import SUMMARY_COLUMNS
from can_mass.wire.logs import write_log

# The paper's estimator: the tests are about files and processes, and it starts in no time.
PAPER = ("--method", "paper")
DRIVES = (".log", ".blf", ".trc")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Three 12 s drives, one per format, as `can-mass simulate --log` writes them."""
    folder = tmp_path_factory.mktemp("fleet")
    for seed, suffix in enumerate(DRIVES):
        path = folder / f"drive{seed}{suffix}"
        args = ["simulate", "--duration", "12", "--seed", str(seed), "--log", str(path)]
        assert main(args) == 0
    return folder


def _summary_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    return [dict(zip(SUMMARY_COLUMNS, r, strict=True)) for r in rows[1:]]


def _damaged_copy(src, dst, line):
    lines = src.read_text().splitlines(keepends=True)
    lines[line - 1] = "(1.0) can0 11#garbage\n"
    dst.write_text("".join(lines))


def test_a_damaged_file_and_a_file_of_unknown_ids_fail_alone(fleet, tmp_path, capsys):
    batch = tmp_path / "batch"
    shutil.copytree(fleet, batch)
    _damaged_copy(fleet / "drive0.log", batch / "damaged.log", line=5000)
    foreign = [
        can.Message(timestamp=0.005 * i, arbitration_id=aid, is_extended_id=ext, data=b"\0" * 8)
        for i in range(400)
        for aid, ext in ((0x18FEF100, True), (0x7AB, False))
    ]
    write_log(batch / "foreign.log", foreign)
    summary = tmp_path / "masses.csv"
    status = main(["replay", str(batch), "--per-file", "--summary", str(summary), *PAPER])
    assert status == 1
    out = capsys.readouterr().out
    rows = _summary_csv(summary)
    by_file = {}
    for row in rows:
        by_file.setdefault(row["file"].rsplit("/", 1)[-1], []).append(row)
    names = ["damaged.log", "drive0.log", "drive1.blf", "drive2.trc", "foreign.log"]
    assert sorted(by_file) == names
    assert all([r["corner"] for r in rs] == ["FL", "FR", "RL", "RR"] for rs in by_file.values())
    for name in ("drive0.log", "drive1.blf", "drive2.trc"):
        assert {r["error"] for r in by_file[name]} == {""}
        assert {r["frames"] for r in by_file[name]} == {"9600"}
        assert all(float(r["mass_kg"]) > 0 and r["status"] for r in by_file[name])
    damaged = by_file["damaged.log"][0]
    assert "line 5000" in damaged["error"] and damaged["bad_frames"] == "1"
    assert damaged["frames"] == "9599" and float(damaged["mass_kg"]) > 0  # the rest was read
    unknown = by_file["foreign.log"]
    assert unknown[0]["frames"] == "800" and "800 of unknown or extended IDs" in unknown[0]["error"]
    assert {r["mass_kg"] for r in unknown} == {""} and {r["status"] for r in unknown} == {""}
    assert "damaged.log: error:" in out and "foreign.log: error: no usable frame" in out
    assert "2 failed" in out


def test_a_good_batch_exits_0_and_the_jsonl_summary_has_the_csv_rows(fleet, tmp_path):
    csv_path, jsonl_path = tmp_path / "s.csv", tmp_path / "s.jsonl"
    assert main(["replay", str(fleet), "--per-file", "--summary", str(csv_path), *PAPER]) == 0
    assert main(["replay", str(fleet), "--per-file", "--summary", str(jsonl_path), *PAPER]) == 0
    as_csv = _summary_csv(csv_path)
    as_json = [json.loads(line) for line in jsonl_path.read_text().splitlines()]
    assert len(as_json) == 4 * len(DRIVES) and all(tuple(r) == SUMMARY_COLUMNS for r in as_json)
    # The same values; CSV writes a missing value as an empty field.
    assert [{k: "" if v is None else str(v) for k, v in r.items()} for r in as_json] == as_csv


def test_a_file_of_unknown_ids_alone_is_an_error(tmp_path, capsys):
    path = tmp_path / "j1939.log"
    write_log(
        path,
        [
            can.Message(timestamp=0.01 * i, arbitration_id=0x0CF00400, is_extended_id=True)
            for i in range(50)
        ],
    )
    assert main(["replay", str(path), *PAPER]) == 1
    assert "no usable frame: 50 frames, 50 of unknown or extended IDs" in capsys.readouterr().out


def test_the_exit_status_is_in_the_help(capsys):
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "exit status: 0 when every file was read whole and had usable frames; 1 when" in text


def _rows(fleet, tmp_path, *extra):
    summary = tmp_path / f"s{len(list(tmp_path.iterdir()))}.csv"
    assert main(["replay", str(fleet), "--per-file", "--summary", str(summary), *extra]) == 0
    return _summary_csv(summary)


@pytest.fixture(scope="module")
def dask_offload_thread():
    """distributed's process-wide offload thread, started before the test's thread census:
    it is the library's for the life of the process (a LocalCluster's client starts it)."""
    utils = pytest.importorskip("distributed.utils", reason="the dask extra")
    utils._offload_executor.submit(int).result()


@pytest.mark.slow
def test_jobs_2_and_dask_local_give_the_rows_of_jobs_1(fleet, tmp_path, dask_offload_thread):
    one = _rows(fleet, tmp_path, *PAPER)
    t0 = time.perf_counter()
    assert _rows(fleet, tmp_path, "--jobs", "2", *PAPER) == one
    t1 = time.perf_counter()
    assert _rows(fleet, tmp_path, "--dask", "local", "--jobs", "1", *PAPER) == one
    print(f"jobs 2 {t1 - t0:.1f} s, dask {time.perf_counter() - t1:.1f} s")


class _FakeTqdm:
    """Records what a tqdm bar is given."""

    def __init__(self, total, **kw):
        self.total, self.n, self.kw, self.closed = total, 0, kw, False

    def update(self, n):
        assert n > 0
        self.n += n

    def close(self):
        self.closed = True


def test_the_progress_bar_counts_bytes_read_forward_to_the_total(fleet, monkeypatch):
    files = sorted(str(p) for p in fleet.iterdir())
    monkeypatch.setattr(replay_command.sys.stderr, "isatty", lambda: False, raising=False)
    assert isinstance(replay_command._progress(files), replay_command._Plain)
    bar = replay_command._Bar(files, _FakeTqdm)
    sizes = [Path(f).stat().st_size for f in files]
    assert bar._bar.total == sum(sizes) and bar._bar.kw["unit"] == "B"
    bar.bytes(files[0], 1000)
    bar.bytes(files[0], 400)  # a drive handed to the streaming path reads its file again
    assert bar._bar.n == 1000
    for f in files:
        bar.done(type("Result", (), {"file": f})())
    assert bar._bar.n == sum(sizes)
