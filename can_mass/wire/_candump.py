"""candump -L ``.log`` text parsed with numpy, for the fast replay.

Why not python-can's CanutilsLogReader here: it parses a line in Python (split, int,
a bytearray per byte, a Message) at 5-7 us a line on this machine, 1.3-1.6 s for the
240 000 lines of a 300 s four-corner drive, more than the whole budget of a 500x replay
(0.6 s). This parser reads the file in blocks, groups the lines of one layout (the same
length and the same places of ``)``, ``.``, the second space and ``#``: a log written by
one tool has a handful) and decodes each group as columns of one 2-D byte array:
0.2-0.4 us a line (``python tools/bench_replay.py``, "read" lines).

Only the plain layout ``(SECONDS.FRACTION) CHANNEL ID#HEXDATA[ T| R]`` with a classic
payload (0-8 bytes) is decoded here; any other line (remote, CAN FD, error frames, odd
spacing, damage) goes to python-can's own reader, one line at a time, so the frames are
the same as python-can's (tests/wire/test_candump.py checks that on mutated lines) and
a line python-can cannot parse is a damaged line, as in :func:`~can_mass.wire.logs.scan_log`.
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from pathlib import Path
from typing import IO, cast

import numpy as np
from can.io.canutils import CanutilsLogReader
from numpy.typing import NDArray

from can_mass.errors import LogFileError
from can_mass.wire.logs import FrameArrays, ReadReport, disk_position

#: Bytes read per block (about 100 000 lines of a four-corner log).
BLOCK_BYTES = 1 << 22

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    _HEX[_c] = 10 + _i
_DIGIT = np.full(256, -1, dtype=np.int16)
_DIGIT[48:58] = np.arange(10)
_CAN_ERR_FLAG = 0x20000000
_CAN_ERR_BUSERROR = 0x80
#: Length of the shortest plain line, ``(0.0) c 1#``: shorter ones are never plain.
_SHORTEST_PLAIN = 10
_EXACT = 2**53  # integers below this are exact doubles: int / 10**k is then float(text)


class _Parsed:
    """The frames of one block, filled row by row of its lines (``ok``: row is a frame)."""

    def __init__(self, n: int) -> None:
        self.ok = np.zeros(n, dtype=bool)
        self.timestamp = np.zeros(n)
        self.frame_id = np.zeros(n, dtype=np.uint32)
        self.special = np.zeros(n, dtype=bool)
        self.dlc = np.zeros(n, dtype=np.uint8)
        self.data = np.zeros((n, 8), dtype=np.uint8)


def read_candump_chunks(file: Path, report: ReadReport, chunk_frames: int) -> Iterator[FrameArrays]:
    """The frames of a candump ``.log`` (or ``.log.gz``) as :class:`FrameArrays`.

    Damaged lines, truncation and time going backwards go into ``report`` as
    :func:`~can_mass.wire.logs.scan_log` puts them.
    """
    report.where = "line"
    try:
        stream = _open_bytes(file)
    except OSError as err:
        raise LogFileError(f"log file {file} cannot be read: {err}") from err
    last_t = -np.inf
    with stream:
        for first_line, lines in _blocks(stream, file, report):
            arrays = parse_lines(lines, first_line, report)
            n = len(arrays)
            if n == 0:
                continue
            report.frames += n
            t = arrays.timestamp
            back = np.flatnonzero(np.diff(t, prepend=last_t) < 0)
            if back.size:
                report.went_backwards(int(back.size), int(arrays.line[back[0]]))
            last_t = float(t[-1])
            for start in range(0, n, chunk_frames):
                yield arrays.part(start, start + chunk_frames)
        report.bytes_read = disk_position(stream)


def _open_bytes(file: Path) -> IO[bytes]:
    """The file's bytes, ungzipped for ``.gz`` (closed by the caller's ``with``)."""
    if file.suffix.lower() == ".gz":
        return cast("IO[bytes]", gzip.open(file, "rb"))
    return open(file, "rb")


def _blocks(stream: IO[bytes], file: Path, report: ReadReport) -> Iterator[tuple[int, list[bytes]]]:
    """``(number of the first line, lines without their ends)`` block by block."""
    carry = b""
    line_no = 0
    while True:
        try:
            block = stream.read(BLOCK_BYTES)
        except EOFError:  # a gzip stream cut short
            block = b""
            report.truncated_at = line_no + 1
        except (OSError, ValueError) as err:
            raise LogFileError(f"log file {file} cannot be read: {err}") from err
        if not block:
            break
        report.bytes_read = disk_position(stream)
        block = carry + block
        cut = block.rfind(b"\n")
        if cut < 0:
            carry = block
            continue
        carry = block[cut + 1 :]
        lines = _universal(block[: cut + 1])[:-1].split(b"\n")
        yield line_no + 1, lines
        line_no += len(lines)
    if carry:
        carry = _universal(carry)
        if carry.endswith(b"\n"):  # a lone CR ends the last line
            carry = carry[:-1]
        elif report.truncated_at is None:
            report.truncated_at = line_no + carry.count(b"\n") + 1
        yield line_no + 1, carry.split(b"\n")


def _universal(text: bytes) -> bytes:
    """``text`` with CR LF and lone CR as LF: the lines Python's text files give (the
    streaming path reads through one), so that both paths number lines alike."""
    if b"\r" not in text:
        return text
    return text.replace(b"\r\n", b"\n").replace(b"\r", b"\n")


def parse_lines(lines: list[bytes], first_line: int, report: ReadReport) -> FrameArrays:
    """The frames of candump ``lines`` (ends stripped), numbered from ``first_line``."""
    n = len(lines)
    out = _Parsed(n)
    lengths = np.fromiter(map(len, lines), dtype=np.int64, count=n)
    rest: list[NDArray[np.intp]] = []
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        if length == 0:
            continue  # an empty line: python-can skips it too
        if not _SHORTEST_PLAIN <= length <= 255:
            # Too short for the plain layout (a damaged line: issue 21's 1-character
            # line), or beyond the byte-wide positions of a layout key.
            rest.append(rows)
            continue
        buf = np.frombuffer(b"".join([lines[i] for i in rows]), dtype=np.uint8)
        rest.append(_parse_group(buf.reshape(rows.size, int(length)), rows, out))
    for i in np.sort(np.concatenate(rest)) if rest else ():
        _parse_by_python_can(lines[i], int(i), first_line, out, report)
    keep = np.flatnonzero(out.ok)
    return FrameArrays(
        timestamp=out.timestamp[keep],
        frame_id=out.frame_id[keep],
        special=out.special[keep],
        dlc=out.dlc[keep],
        data=out.data[keep],
        line=keep.astype(np.int64) + first_line,
    )


def _parse_group(buf: NDArray[np.uint8], rows: NDArray[np.intp], out: _Parsed) -> NDArray[np.intp]:
    """Decode the lines of one length (``buf``, (rows, length)); returns the rows left over."""
    length = buf.shape[1]
    cols = np.arange(length)
    close = np.argmax(buf == ord(")"), axis=1)
    dot = np.argmax(buf == ord("."), axis=1)
    hash_ = np.argmax(buf == ord("#"), axis=1)
    second_space = np.argmax((buf == ord(" ")) & (cols > (close + 1)[:, None]), axis=1)
    has_dir = (buf[:, -2] == ord(" ")) & np.isin(buf[:, -1], np.frombuffer(b"TRtr", np.uint8))
    key = (((close * 256 + dot) * 256 + second_space) * 256 + hash_) * 2 + has_dir
    left = []
    layouts, which = np.unique(key, return_inverse=True)
    for j, layout in enumerate(layouts):
        sel = np.flatnonzero(which == j)
        lay = int(layout)
        positions = (lay >> 25, lay >> 17 & 255, lay >> 9 & 255, lay >> 1 & 255, lay & 1)
        done = _decode_layout(buf[sel], positions, rows[sel], out)
        left.append(rows[sel][~done])
    return np.concatenate(left) if left else np.empty(0, dtype=np.intp)


def _decode_layout(
    buf: NDArray[np.uint8], positions: tuple[int, ...], rows: NDArray[np.intp], out: _Parsed
) -> NDArray[np.bool_]:
    """Decode lines of one layout; returns which were plain and are now in ``out``."""
    close, dot, space, hash_, has_dir = positions
    length = buf.shape[1]
    end = length - 2 if has_dir else length
    n_data = end - hash_ - 1
    n_id = hash_ - space - 1
    if not (1 <= dot < close - 1 and space > close + 2 and 1 <= n_id <= 8):
        return np.zeros(len(rows), dtype=bool)
    if n_data < 0 or n_data % 2 or n_data > 16:
        return np.zeros(len(rows), dtype=bool)
    digits = _DIGIT[np.concatenate([buf[:, 1:dot], buf[:, dot + 1 : close]], axis=1)]
    id_hex = _HEX[buf[:, space + 1 : hash_]]
    data_hex = _HEX[buf[:, hash_ + 1 : end]]
    good = (
        (buf[:, 0] == ord("("))
        & (buf[:, close + 1] == ord(" "))
        & (digits >= 0).all(axis=1)
        & (id_hex >= 0).all(axis=1)
        & (data_hex >= 0).all(axis=1)
    )
    weights = 10 ** np.arange(digits.shape[1] - 1, -1, -1, dtype=np.int64)
    if digits.shape[1] > 18:  # more digits than an int64 holds: python-can's float()
        return np.zeros(len(rows), dtype=bool)
    count = digits.astype(np.int64) @ weights
    good &= count < _EXACT
    can_id = id_hex.astype(np.int64) @ (16 ** np.arange(n_id - 1, -1, -1, dtype=np.int64))
    error = (can_id & _CAN_ERR_FLAG != 0) & (can_id & _CAN_ERR_BUSERROR != 0)
    target = rows[good]
    out.ok[target] = True
    out.timestamp[target] = count[good] / 10.0 ** (close - dot - 1)
    out.frame_id[target] = np.where(error, 0, can_id & 0x1FFFFFFF)[good]
    out.special[target] = (n_id > 3) | error[good]
    n_bytes = n_data // 2
    out.dlc[target] = np.where(error[good], 0, n_bytes)
    if n_bytes:
        pairs = data_hex[good].reshape(-1, n_bytes, 2)
        payload = (pairs[:, :, 0] * 16 + pairs[:, :, 1]).astype(np.uint8)
        payload[error[good]] = 0
        out.data[target, :n_bytes] = payload
    done: NDArray[np.bool_] = good
    return done


class _OneLine:
    """One line as the file of a python-can reader (which closes it when done)."""

    def __init__(self, line: str) -> None:
        self._lines = iter([line])

    def __iter__(self) -> Iterator[str]:
        return self._lines

    def close(self) -> None:
        pass


def _parse_by_python_can(
    raw: bytes, row: int, first_line: int, out: _Parsed, report: ReadReport
) -> None:
    """A line of another layout, or damaged: python-can's reader decides."""
    text = raw.decode("utf-8", errors="replace")
    try:
        messages = list(CanutilsLogReader(_OneLine(text)))  # type: ignore[arg-type]
    except (ValueError, IndexError, KeyError, TypeError):
        report.damaged_line(first_line + row)
        return
    if not messages:
        return
    msg = messages[0]
    payload = bytes(msg.data[:8]) if msg.data is not None else b""
    out.ok[row] = True
    out.timestamp[row] = msg.timestamp
    out.frame_id[row] = msg.arbitration_id
    out.special[row] = msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd
    out.dlc[row] = len(msg.data) if msg.data is not None else 0
    out.data[row, : len(payload)] = np.frombuffer(payload, dtype=np.uint8)
