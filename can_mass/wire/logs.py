"""CAN log files through python-can: read, written, and read as arrays for the fast replay.

Formats are python-can 4.6's, chosen by suffix: candump -L ``.log``, Vector ``.asc`` and
``.blf``, PCAN ``.trc``, python-can's ``.csv``, the gzip of each text format
(``.log.gz``, ``.asc.gz``, ``.trc.gz``, ``.csv.gz``), and ASAM MDF4 ``.mf4`` (python-can's
MF4Reader/MF4Writer, which need asammdf: the ``mf4`` extra). python-can writes no
``.blf.gz`` or ``.mf4.gz``, so neither is taken.

A damaged file is read as far as it goes, never given up at the first bad line:

* a text line the reader cannot parse is counted and skipped, with its line number
  (:class:`ReadReport`); the lines after it are read on;
* a file cut short (a text file whose last line has no end, a gzip stream without its
  end, a ``.blf`` shorter than its header says) is *truncated*: the frames before the
  cut are used;
* a binary file damaged in the middle is read up to the damage, which is reported;
* timestamps that go backwards are counted, with the line (or frame) of the first.

:func:`read_log` is the strict reader (the first fault is a :class:`LogFileError`);
:func:`scan_log` the tolerant one, and :func:`read_chunks` the same frames as arrays in
bounded chunks (:class:`FrameArrays`), which is what the fast replay reads.
"""

from __future__ import annotations

import gzip
import itertools
import logging
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from struct import error as StructError
from typing import IO, Any, NamedTuple, Self

import can
import numpy as np
from can.io.blf import BLFParseError
from can.io.generic import MessageReader
from can.io.player import MESSAGE_READERS
from numpy.typing import NDArray

from can_mass.errors import LogFileError

#: Text formats; each is also read and written gzip-compressed (``.log.gz``, ...).
TEXT_SUFFIXES: tuple[str, ...] = (".log", ".asc", ".trc", ".csv")
#: Binary formats (``.mf4`` needs asammdf, the ``mf4`` extra).
BINARY_SUFFIXES: tuple[str, ...] = (".blf", ".mf4")
#: Every log format can-mass reads and writes.
LOG_SUFFIXES: tuple[str, ...] = (
    *TEXT_SUFFIXES,
    *BINARY_SUFFIXES,
    *(s + ".gz" for s in TEXT_SUFFIXES),
)
#: More damaged lines than this in one file: it is not a log of its format at all.
MAX_DAMAGED_LINES = 1000
#: Line numbers of damaged lines kept for the report (the count is always complete).
DAMAGED_LINES_KEPT = 10

# What python-can's readers raise on a damaged line, object or file.
_READ_FAULTS = (
    OSError,
    ValueError,
    IndexError,
    KeyError,
    TypeError,
    EOFError,
    BLFParseError,
    StructError,
    zlib.error,
)


def log_format(path: str | Path) -> str:
    """The format of ``path`` by its suffix (``".log"``, ``".log.gz"``, ...).

    Raises
    ------
    LogFileError
        The suffix is not one of :data:`LOG_SUFFIXES`.
    """
    file = Path(path)
    suffixes = [s.lower() for s in file.suffixes[-2:]]
    name = "".join(suffixes) if suffixes[-1:] == [".gz"] else "".join(suffixes[-1:])
    if name not in LOG_SUFFIXES:
        raise LogFileError(
            f"log file {file}: unknown suffix {name or '(none)'!r}, "
            f"expected one of {', '.join(LOG_SUFFIXES)}"
        )
    return name


@dataclass
class ReadReport:
    """What reading one log file met besides frames (see the module docstring).

    ``where`` is ``"line"`` for text formats and ``"frame"`` for binary ones: the unit of
    the positions below.
    """

    path: Path
    where: str = "line"
    frames: int = 0
    damaged: int = 0
    damaged_at: list[int] = field(default_factory=list)
    truncated_at: int | None = None
    backwards: int = 0
    first_backwards_at: int | None = None
    failed_at: str | None = None  # binary damage: where reading had to stop
    #: Bytes of the file on disk read so far (of the compressed file for .gz): for a
    #: progress bar; text formats only (a binary reader reads its file itself), 0 otherwise.
    bytes_read: int = 0

    def damaged_line(self, number: int) -> None:
        self.damaged += 1
        if len(self.damaged_at) < DAMAGED_LINES_KEPT:
            self.damaged_at.append(number)
        if self.damaged > MAX_DAMAGED_LINES:
            raise LogFileError(
                f"log file {self.path}: more than {MAX_DAMAGED_LINES} damaged lines "
                f"(first at line {self.damaged_at[0]}): not a {log_format(self.path)} log"
            )

    def went_backwards(self, count: int, first_at: int) -> None:
        if count and self.first_backwards_at is None:
            self.first_backwards_at = first_at
        self.backwards += count

    def problems(self) -> list[str]:
        """One phrase per kind of damage, for the report and the summary's error column."""
        out = []
        if self.damaged:
            lines = ", ".join(str(n) for n in self.damaged_at)
            more = ", ..." if self.damaged > len(self.damaged_at) else ""
            noun = self.where if self.damaged == 1 else self.where + "s"
            out.append(f"{self.damaged} damaged {noun} skipped ({self.where} {lines}{more})")
        if self.failed_at is not None:
            out.append(self.failed_at)
        if self.truncated_at is not None:
            out.append(f"truncated at {self.where} {self.truncated_at}")
        if self.backwards:
            out.append(
                f"time goes backwards {self.backwards} times "
                f"(first at {self.where} {self.first_backwards_at})"
            )
        return out


# ---------------------------------------------------------------------- frames
def read_log(path: str | Path) -> Iterator[can.Message]:
    """Iterate over the frames of a log file in file order; the first fault is an error.

    Raises
    ------
    LogFileError
        At the call: the file does not exist or has an unknown suffix. While iterating:
        the file cannot be opened, or a line or object cannot be parsed (named).
    """
    file = _checked(path)

    def strict() -> Iterator[can.Message]:
        report = ReadReport(file)
        yield from scan_log(file, report)
        problems = report.problems()
        if problems:
            raise LogFileError(f"log file {file} cannot be read: {problems[0]}")

    return strict()


def scan_log(path: str | Path, report: ReadReport) -> Iterator[can.Message]:
    """Iterate over the frames of a log file, reading past damage into ``report``.

    Raises
    ------
    LogFileError
        The file does not exist, has an unknown suffix, cannot be opened, its header
        cannot be parsed, or it holds more than :data:`MAX_DAMAGED_LINES` damaged lines.
    """
    return (msg for _, msg in scan_numbered(path, report))


def scan_numbered(path: str | Path, report: ReadReport) -> Iterator[tuple[int, can.Message]]:
    """As :func:`scan_log`, each frame with its line (text) or frame (binary) number."""
    file = _checked(path)
    fmt = log_format(file)
    binary = fmt in BINARY_SUFFIXES
    report.where = "frame" if binary else "line"
    frames = _scan_binary(file, report) if binary else _scan_text(file, report)
    last_t = -np.inf
    for position, msg in frames:
        report.frames += 1
        if msg.timestamp < last_t:
            report.went_backwards(1, position)
        last_t = msg.timestamp
        yield position, msg


def _checked(path: str | Path) -> Path:
    file = Path(path)
    log_format(file)
    if not file.is_file():
        raise LogFileError(f"log file {file} not found")
    return file


def _reader(fmt: str, source: Any) -> MessageReader:
    """python-can's reader of format ``fmt`` (no .gz) over a path or an open file."""
    try:
        return MESSAGE_READERS[fmt](source)
    except NotImplementedError as err:  # MF4Reader without asammdf
        raise LogFileError("reading .mf4 needs asammdf: pip install 'can-mass[mf4]'") from err


def disk_position(stream: Any) -> int:
    """Bytes of the file on disk read so far under ``stream`` (text, gzip, binary), or 0."""
    raw = getattr(stream, "buffer", stream)  # a text stream's bytes
    raw = getattr(raw, "fileobj", raw)  # a gzip stream's compressed file
    try:
        return int(raw.tell())
    except (OSError, ValueError, AttributeError):
        return 0


#: Lines between two updates of ReadReport.bytes_read in the text readers.
_POSITION_EVERY = 4096


def _open_text(file: Path) -> IO[str]:
    # Undecodable bytes become U+FFFD: the line is then damaged, not the whole file.
    if file.suffix.lower() == ".gz":
        return gzip.open(file, "rt", encoding="utf-8", errors="replace")
    return open(file, encoding="utf-8", errors="replace")


class _Lines:
    """The lines of a text log, numbered, handed to python-can's readers one at a time.

    A reader closes its file when it ends: here that closes nothing (the caller's
    ``with`` does). :meth:`restart` puts lines to hand out first, unnumbered.
    """

    def __init__(self, stream: IO[str]) -> None:
        self._stream = stream
        self._replay: list[str] = []
        self.number = 0
        self.unterminated = False

    def restart(self, replay: list[str]) -> _Lines:
        self._replay = list(reversed(replay))
        return self

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        if self._replay:
            return self._replay.pop()
        line = next(self._stream)
        self.number += 1
        if not line.endswith("\n"):
            self.unterminated = True
        return line

    def close(self) -> None:
        pass


def _scan_text(  # noqa: C901  (one loop that restarts the reader where the last one failed)
    file: Path, report: ReadReport
) -> Iterator[tuple[int, can.Message]]:
    """The frames of a text log with their line numbers, reading past damaged lines.

    python-can's text readers stop at the first line they cannot parse. This one then
    starts a fresh reader on the rest of the file, behind a replay of the file's header
    (the lines read before the first frame: ASC's base and trigger block, TRC's columns,
    CSV's column line), so each reader sees a well-formed file.
    """
    fmt = log_format(file).removesuffix(".gz")
    try:
        stream = _open_text(file)
    except OSError as err:
        raise LogFileError(f"log file {file} cannot be read: {err}") from err
    with stream, _ReaderWarnings(report) as warnings:
        lines = warnings.lines = _Lines(stream)
        header: list[str] | None = None
        replay: list[str] = []
        while True:
            seen = lines.number
            try:
                for msg in _reader(fmt, lines.restart(replay)):
                    if header is None:
                        header = _header_lines(file, seen, lines.number)
                    yield lines.number, msg
                    if lines.number % _POSITION_EVERY == 0:
                        report.bytes_read = disk_position(stream)
                break
            except EOFError:  # a gzip stream cut short
                report.truncated_at = lines.number
                break
            except LogFileError:
                raise
            except _READ_FAULTS as err:
                if lines.number <= seen:  # failed in the replayed header itself
                    raise LogFileError(f"log file {file} cannot be read: {err}") from err
                if header is None:
                    header = _header_lines(file, seen, lines.number)
                report.damaged_line(lines.number)
                replay = header
        if lines.unterminated and report.truncated_at is None:
            report.truncated_at = lines.number
        report.bytes_read = disk_position(stream)


class _ReaderWarnings(logging.Handler):
    """Counts the lines python-can's TRC reader skips with a warning as damaged lines.

    TRCReader logs "Failed to parse message" and goes on instead of raising; this handler
    on its logger turns each such record into a damaged line (and keeps it off stderr).
    """

    def __init__(self, report: ReadReport) -> None:
        super().__init__(logging.WARNING)
        self.report = report
        self.lines: _Lines | None = None
        self._logger = logging.getLogger("can.io.trc")

    def __enter__(self) -> Self:
        self._logger.addHandler(self)
        return self

    def __exit__(self, *exc: object) -> None:
        self._logger.removeHandler(self)

    def emit(self, record: logging.LogRecord) -> None:
        if self.lines is not None and record.getMessage().startswith("TRCReader: Failed"):
            self.report.damaged_line(self.lines.number)


def _header_lines(file: Path, start: int, end: int) -> list[str]:
    """Lines ``start + 1 .. end - 1`` of the file (what came before its first frame)."""
    if end - start <= 1:
        return []
    with _open_text(file) as stream:
        return list(itertools.islice(stream, start, end - 1))


def _scan_binary(file: Path, report: ReadReport) -> Iterator[tuple[int, can.Message]]:
    """The frames of a ``.blf`` or ``.mf4``, up to the first damage (no resync inside)."""
    fmt = log_format(file)
    try:
        reader = _reader(fmt, file)
    except _READ_FAULTS as err:
        raise LogFileError(f"log file {file} cannot be read: {err}") from err
    count = 0
    try:
        with reader:
            for msg in reader:
                count += 1
                yield count, msg
            declared = getattr(reader, "file_size", None)  # BLF: the size its header says
    except _READ_FAULTS as err:
        report.failed_at = f"damaged after frame {count} ({type(err).__name__}: {err})"
        return
    if isinstance(declared, int) and declared > file.stat().st_size:
        report.truncated_at = count


# ---------------------------------------------------------------------- arrays
class FrameArrays(NamedTuple):
    """A chunk of frames as arrays, in file order (``n`` frames).

    Attributes
    ----------
    timestamp : ndarray of float64, (n,)
        [s], as python-can reads it.
    frame_id : ndarray of uint32, (n,)
    special : ndarray of bool, (n,)
        Extended ID, remote, error or CAN FD frame (never an ICD v1 frame).
    dlc : ndarray of uint8, (n,)
        Payload length [bytes].
    data : ndarray of uint8, (n, 8)
        Payload, zero-padded.
    line : ndarray of int64, (n,)
        Line (text) or frame (binary) number in the file, from 1.
    """

    timestamp: NDArray[np.float64]
    frame_id: NDArray[np.uint32]
    special: NDArray[np.bool_]
    dlc: NDArray[np.uint8]
    data: NDArray[np.uint8]
    line: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.timestamp.shape[0])

    def part(self, start: int, stop: int) -> FrameArrays:
        """Frames ``start .. stop - 1`` (views)."""
        return FrameArrays(*(a[start:stop] for a in self))  # type: ignore[arg-type]


#: Frames per chunk of :func:`read_chunks` (about 6 MB of arrays).
CHUNK_FRAMES = 1 << 16


def read_chunks(
    path: str | Path, report: ReadReport, chunk_frames: int = CHUNK_FRAMES
) -> Iterator[FrameArrays]:
    """The frames of :func:`scan_log`, as :class:`FrameArrays` of at most ``chunk_frames``.

    candump ``.log`` (and ``.log.gz``) is parsed here with numpy (:mod:`._candump`);
    every other format goes through python-can's reader.

    Raises
    ------
    LogFileError
        As :func:`scan_log`.
    """
    file = _checked(path)
    if log_format(file).removesuffix(".gz") == ".log":
        from can_mass.wire._candump import read_candump_chunks  # noqa: PLC0415

        yield from read_candump_chunks(file, report, chunk_frames)
        return
    yield from frames_to_chunks(scan_numbered(file, report), chunk_frames)


def frames_to_chunks(
    frames: Iterable[tuple[int, can.Message]], chunk_frames: int = CHUNK_FRAMES
) -> Iterator[FrameArrays]:
    """Numbered python-can messages (:func:`scan_numbered`) as :class:`FrameArrays`."""
    it = iter(frames)
    while True:
        batch = list(itertools.islice(it, chunk_frames))
        if not batch:
            return
        n = len(batch)
        data = np.zeros((n, 8), dtype=np.uint8)
        dlc = np.empty(n, dtype=np.uint8)
        for i, (_, msg) in enumerate(batch):
            payload = bytes(msg.data[:8])
            data[i, : len(payload)] = np.frombuffer(payload, dtype=np.uint8)
            dlc[i] = len(msg.data)
        messages = [m for _, m in batch]
        yield FrameArrays(
            timestamp=np.array([m.timestamp for m in messages], dtype=np.float64),
            frame_id=np.array([m.arbitration_id for m in messages], dtype=np.uint32),
            special=np.array(
                [
                    m.is_extended_id or m.is_remote_frame or m.is_error_frame or m.is_fd
                    for m in messages
                ],
                dtype=bool,
            ),
            dlc=dlc,
            data=data,
            line=np.array([position for position, _ in batch], dtype=np.int64),
        )


# ---------------------------------------------------------------------- writing
def open_log_writer(path: str | Path) -> can.Listener:
    """A :class:`can.Listener` writing frames to ``path`` (format by suffix).

    Call ``on_message_received(msg)`` per frame and ``stop()`` at the end (it is
    also a context manager).

    Raises
    ------
    LogFileError
        Unknown suffix, missing directory, or the file cannot be created.
    """
    file = Path(path)
    log_format(file)
    if not file.parent.is_dir():
        raise LogFileError(f"log file {file}: directory {file.parent} does not exist")
    try:
        writer: can.Listener = can.Logger(file)
    except NotImplementedError as err:  # MF4Writer without asammdf
        raise LogFileError("writing .mf4 needs asammdf: pip install 'can-mass[mf4]'") from err
    except (OSError, ValueError) as err:
        raise LogFileError(f"log file {file} cannot be written: {err}") from err
    return writer


def write_log(path: str | Path, messages: Iterable[can.Message]) -> int:
    """Write ``messages`` to a log file; returns how many were written.

    Raises
    ------
    LogFileError
        As :func:`open_log_writer`, or when writing fails part way.
    """
    file = Path(path)
    writer = open_log_writer(file)
    count = 0
    try:
        for msg in messages:
            writer.on_message_received(msg)
            count += 1
    except OSError as err:
        raise LogFileError(f"log file {file}: write failed after {count} frames: {err}") from err
    finally:
        writer.stop()
    return count
