"""CAN log files: candump -L ``.log``, Vector ``.asc`` and ``.blf``, via python-can.

Reading goes through :class:`can.LogReader`, writing through :class:`can.Logger`;
this module only checks the path and suffix first and turns failures into
:class:`~can_mass.errors.LogFileError` naming the file.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from struct import error as StructError
from zlib import error as ZlibError

import can
from can.io.blf import BLFParseError

from can_mass.errors import LogFileError

#: The log formats can-mass reads and writes (python-can picks the format by suffix).
LOG_SUFFIXES: tuple[str, ...] = (".log", ".asc", ".blf")


def _checked_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise LogFileError(
            f"log file {path}: unknown suffix {path.suffix or '(none)'!r}, "
            f"expected one of {', '.join(LOG_SUFFIXES)}"
        )
    return suffix


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Iterate over the frames of a log file in file order.

    Parameters
    ----------
    path
        A ``.log`` (candump -L), ``.asc`` or ``.blf`` file.

    Raises
    ------
    LogFileError
        At the call: the file does not exist or has an unknown suffix. While
        iterating: the file cannot be opened or parsed.
    """
    file = Path(path)
    _checked_suffix(file)
    if not file.is_file():
        raise LogFileError(f"log file {file} not found")
    return _frames(file)


# What python-can's readers raise on a damaged or foreign file.
_READ_FAULTS = (OSError, ValueError, EOFError, BLFParseError, StructError, ZlibError)


def _frames(file: Path) -> Iterator[can.Message]:
    try:
        reader = can.LogReader(file)
    except _READ_FAULTS as err:
        raise LogFileError(f"log file {file} cannot be read: {err}") from err
    try:
        with reader:
            yield from reader
    except _READ_FAULTS as err:
        raise LogFileError(f"log file {file} cannot be read: {err}") from err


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
    _checked_suffix(file)
    if not file.parent.is_dir():
        raise LogFileError(f"log file {file}: directory {file.parent} does not exist")
    try:
        writer: can.Listener = can.Logger(file)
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
