"""Bit for bit: ``can-mass replay`` of a frozen log gives the estimates it gave on main.

tests/data/replay_guard.blf is a 30 s four-corner drive that takes every path of the node
(tests/data/make_replay_guard.py says how it was made). tests/data/replay_guard.csv and
FRAMES_SHA256 are what ``can-mass replay`` made of it on main at 5a1ec74, before the
restructure of issue 12, with the paper's estimator (then the default, now ``--method
paper``). Any change to an estimate, a status, a counter or an E2E byte of the frames the
daemon would send shows here.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import can

from can_mass.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
#: sha256 of "<timestamp> <ID> <payload>" lines of every frame ``--log-out`` wrote.
#: ICD v1.2 (issue 11) added EstimatorDiag page 5; the other frames, and every page 0..4
#: payload past its E2E bytes, are those main wrote before (checked by comparing the logs).
#: Issue 22: INIT goes out with its values "not available", and a corner's first settling
#: after a start or a RESET is INIT, not DEGRADED; the CSV changed in exactly those rows
#: (154 INIT rows with empty values, 103 of them DEGRADED before; every other row the same).
#: ICD v1.3 (issue 21): LostFrames counts the cyclic messages only, no longer the gaps of
#: the log's EstimatorCmd counters (EstimatorDiag page 0 says 2 frames fewer from 18.9 s
#: on), and EstimatorDiag has a seventh page (StuckSensor, 0 here), so its E2E counters
#: and CRCs move on; every other frame is as before, byte for byte (logs compared).
#: Both together (the merge of issues 21 and 22): the CSV is issue 22's, the frames both changes.
#: ICD v1.4 (issue 20): EstimatorDiag has an eighth page (ModelMisfit, 0 here), so its E2E
#: counters and CRCs move on; the CSV, every other frame, and pages 0..6 past their E2E bytes
#: are as before (logs compared: 1350 other frames and 196 pages 0..6 the same, 28 pages 7).
FRAMES_SHA256 = "d9c07adaff61f10ccbe5aeac08d61d2f27edca87639d24cef3b4751132e60d6a"


def _frames_digest(path: Path) -> str:
    lines = [
        f"{m.timestamp:.6f} {m.arbitration_id:03X} {bytes(m.data).hex()}\n"
        for m in can.LogReader(path)
    ]
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def test_replay_of_the_frozen_log_is_unchanged_bit_for_bit(tmp_path, capsys):
    out_csv, out_log = tmp_path / "est.csv", tmp_path / "est.log"
    code = main(
        [
            "replay",
            str(DATA / "replay_guard.blf"),
            "--method",
            "paper",
            # The log's commands are ICD v1 (unauthenticated), from before ICD v1.2.
            "--insecure-commands",
            "--out",
            str(out_csv),
            "--log-out",
            str(out_log),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert out_csv.read_bytes() == (DATA / "replay_guard.csv").read_bytes()
    assert _frames_digest(out_log) == FRAMES_SHA256
