"""Replay's two paths over one corpus of damaged files (issue 21: the fast path crashed on
``printf 'x\\n' > m.log``, on a 1-character line inside a good log and on random binaries
renamed .log, where the streaming path read on and named the lines)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import can_mass.services.replay as engine
from can_mass.cli import main
from can_mass.core.pipeline import PipelineConfig
from can_mass.estimation import PceConfig
from can_mass.services.replay import replay_drive
from can_mass.wire.logs import write_log

PAPER = PipelineConfig(estimator=PceConfig())  # the cheap estimator: this is about reading


def _good_lines(frames, tmp_path) -> list[bytes]:
    path = tmp_path / "good-source.log"
    write_log(path, frames[: 800 * 2])
    return path.read_bytes().splitlines(keepends=True)


def _corpus(frames, tmp_path) -> dict[str, bytes]:
    """Damaged candump files by name: what the streaming path reads past, with line numbers."""
    good = _good_lines(frames, tmp_path)
    rng = np.random.default_rng(21)
    first = good[0]
    files = {
        "x.log": b"x\n",
        "one-char-line.log": b"".join([*good[:100], b"x\n", *good[100:]]),
        "one-char-no-newline.log": b"".join(good[:50]) + b"x",
        "empty.log": b"",
        "only-newlines.log": b"\n\n\n",
        "truncated-lines.log": b"".join(
            [*good[:30], good[30][:17] + b"\n", *good[31:60], good[60][:-5] + b"\n", *good[61:]]
        ),
        "cut-at-the-end.log": b"".join(good[:-1]) + good[-1][:25],
        "two-chars.log": b"".join([*good[:10], b"()\n", b" T\n", b"#\n", *good[10:20]]),
        "odd-fields.log": b"".join(
            [
                *good[:10],
                b"(1.0) vcan0 #\n",
                b"(1.0) vcan0 110#\n",
                b"(1.0) vcan0 110#0\n",
                b"(.) vcan0 110#00\n",
                b"(1.) vcan0 110#0011\n",
                b"(1.5)vcan0 110#00\n",
                b"(1.5) vcan0 1G0#00\n",
                b"(1.5) vcan0 110#001122334455667788\n",
                b"(12345678901234567890.5) vcan0 110#00\n",
                first.replace(b" vcan", b"  vcan"),
                first.rstrip(b"\n") + b" X\n",
                first.rstrip(b"\n") + b" R\n",
                b"(" + b"9" * 300 + b") vcan0 110#00\n",
                b"\x00" * 40 + b"\n",
                b"\xff\xfe(1.0) vcan0 110#00\n",
                first.replace(b"(", b"(\xc3"),
                *good[10:40],
            ]
        ),
        "crlf.log": b"".join(line.rstrip(b"\n") + b"\r\n" for line in good[:200]),
    }
    for k in range(4):  # random binaries renamed .log
        size = int(rng.integers(200, 20_000))
        files[f"random-{k}.log"] = rng.integers(0, 256, size, dtype=np.uint8).tobytes()
    files["random-text.log"] = bytes(rng.choice(list(b"0123456789abcdef()#. \n"), 5000))
    return files


def _written(frames, tmp_path):
    out = []
    for name, data in _corpus(frames, tmp_path).items():
        path = tmp_path / name
        path.write_bytes(data)
        out.append(path)
    return out


def _same(fast, slow):
    assert (fast.frames, fast.bad_frames, fast.unknown) == (
        slow.frames,
        slow.bad_frames,
        slow.unknown,
    )
    assert fast.error == slow.error
    assert fast.counters == slow.counters
    for a, b in zip(fast.corners, slow.corners, strict=True):
        assert (a.status, a.sample_time_s) == (b.status, b.sample_time_s)
        for x, y in ((a.mass, b.mass), (a.mass_std, b.mass_std)):
            assert x == y if y is None else x == pytest.approx(y, rel=1e-9)


def test_both_paths_read_every_damaged_file_alike(frames, tmp_path):
    for path in _written(frames, tmp_path):
        (slow,) = replay_drive([path], PAPER, streaming=True)
        (fast,) = replay_drive([path], PAPER)
        assert slow.engine == "streaming"
        try:
            _same(fast, slow)
        except AssertionError as err:
            raise AssertionError(f"{path.name}: fast {fast}\nstreaming {slow}") from err


def test_a_damaged_file_in_a_folder_is_its_row_of_the_summary_and_the_others_go_on(
    frames, tmp_path, capsys
):
    folder = tmp_path / "fleet"
    folder.mkdir()
    write_log(folder / "a-good.log", frames[: 800 * 2])
    (folder / "m.log").write_bytes(b"x\n")
    (folder / "n.log").write_bytes(np.random.default_rng(3).bytes(4000))
    write_log(folder / "z-good.log", frames[: 800 * 2])
    summary = tmp_path / "s.csv"
    code = main(
        ["replay", str(folder), "--per-file", "--summary", str(summary), "--method", "paper"]
    )
    rows = list(csv.DictReader(summary.open()))
    by_file = {}
    for row in rows:
        by_file.setdefault(row["file"].rsplit("/", 1)[1], set()).add(row["error"])
    assert code == 1  # some files failed
    assert sorted(by_file) == ["a-good.log", "m.log", "n.log", "z-good.log"]
    assert by_file["a-good.log"] == by_file["z-good.log"] == {""}
    assert by_file["m.log"] == {"1 damaged line skipped (line 1)"}
    assert next(iter(by_file["n.log"])) != ""


def test_a_file_with_no_frame_is_named_in_the_error(tmp_path, capsys):
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    assert main(["replay", str(empty)]) == 1
    assert capsys.readouterr().err == f"error: {empty}: no frame in the file\n"


def test_a_defect_of_the_fast_path_falls_back_to_the_streaming_node(
    frames, tmp_path, monkeypatch, caplog
):
    path = tmp_path / "good.log"
    write_log(path, frames[: 800 * 2])
    (want,) = replay_drive([path], PAPER, streaming=True)

    def broken(self, chunk):
        raise IndexError("a defect")

    monkeypatch.setattr(engine._FastEngine, "_chunk", broken)
    (got,) = replay_drive([path], PAPER)
    assert got.engine == "streaming"
    _same(got, want)
    assert "the fast path failed on" in caplog.text and "IndexError: a defect" in caplog.text


def test_a_file_that_breaks_the_replay_is_its_own_error(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("a defect")

    monkeypatch.setattr(engine, "replay_drive", broken)
    result = engine.replay_one_file(str(tmp_path / "a.log"), PAPER)
    assert result.error == "replay failed: RuntimeError: a defect"
