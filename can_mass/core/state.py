"""What survives a restart of the daemon, and the file it is kept in.

**What is saved: what was learned, not every private field** (issue 12, the paramsd way).
The pipeline saves the estimator's own state (its learned values), how long each corner
has adapted since its last RESET, and its event counters; the node adds the frame
counters of EstimatorDiag and the E2E counters of the frames it sends. Not saved: the
corners' modes, the samples waiting for alignment, HOLD, and the SATURATED and silence
timers. After a restart the sensor stream always has to be found again (the SampleIndex
has moved on), so every corner's filter restarts and re-settles anyway, and a HOLD
must not outlive the daemon that was told it (issue 11). The price: a restart re-settles
every corner for ``resettle_s`` (2 s) before it adapts again; the estimates themselves
carry on from the learned values. Today's exact resume, which turned some 190 lines of
private fields into a file format, is gone.

**The file.** A save writes a temporary file in the same directory, fsyncs it and
renames it over the old one, so a crash (even ``kill -9``) leaves either the old or the
new state, never half of one; the temporary files a crash leaves behind are removed at
the next start (:meth:`StateStore.remove_stale_temporaries`). A state that cannot be used
is reported in one line and moved aside, and the daemon starts fresh: a file over
:data:`MAX_STATE_BYTES`, bytes that are not UTF-8, text that is not JSON (or nests
deeper than Python's parser goes, or holds NaN / Infinity), another configuration, and
any field of the wrong type or outside its range (issue 11: a binary file, a negative
count or a string where a number belongs each stopped the daemon at every start).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from can_mass.errors import ConfigError, StateFileError

T = TypeVar("T")

#: Largest state file read [bytes]: a four-corner state is some 1.5 kB; anything near this
#: is not one of ours, and reading it would only cost memory.
MAX_STATE_BYTES = 1 << 20
#: Largest count a saved counter may hold (2^53: exact in a JSON number, in any reader).
MAX_COUNT = 1 << 53


def _refuse_constant(name: str) -> None:
    raise ValueError(f"{name} is not a number a state holds")


def count_of(value: object, what: str) -> int:
    """``value`` as a count: an int (not a bool) in ``[0, MAX_COUNT]``; StateFileError if not."""
    if type(value) is not int or not 0 <= value <= MAX_COUNT:
        raise StateFileError(f"state field {what!r} value {value!r} is not a count in [0, 2^53]")
    return value


def expect_kind(state: object, kind: str, message: str) -> dict[str, Any]:
    """``state`` as a dict whose ``"kind"`` is ``kind``; ``StateFileError(message)`` if not."""
    if not isinstance(state, dict) or state.get("kind") != kind:
        raise StateFileError(message)
    return state


def values_of(state: dict[str, Any], key: str, kind: Callable[[Any], T], count: int) -> list[T]:
    """``state[key]`` as ``count`` values of ``kind``; StateFileError if there are not ``count``.

    ``kind`` int means counts: each value must be an int (a bool, a float or a string is
    refused, not converted) in ``[0, MAX_COUNT]`` (:func:`count_of`). Use inside
    :func:`~can_mass.errors.reading_state`, which reports a missing key or a value of the
    wrong type.
    """
    raw = state[key]
    if not isinstance(raw, list):
        raise StateFileError(f"state field {key!r} is a {type(raw).__name__}, not a list")
    if len(raw) != count:
        raise StateFileError(f"state field {key!r} has {len(raw)} values, expected {count}")
    if kind is int:
        return [count_of(v, key) for v in raw]  # type: ignore[misc]
    return [kind(v) for v in raw]


class StateStore:
    """One JSON state file at ``path``."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_file():
            raise ConfigError(f"state file {self.path} exists and is not a regular file")

    @property
    def target(self) -> Path:
        """The file the state is in: :attr:`path`, or where it links to when it is a
        symbolic link (issue 21: a save replaced the link by a regular file, so the
        link's target stopped being updated)."""
        return Path(os.path.realpath(self.path)) if self.path.is_symlink() else self.path

    def save(self, state: dict[str, Any]) -> None:
        """Write ``state`` atomically (temp file, fsync, rename), through a symbolic link
        to its :attr:`target`."""
        target = self.target
        directory = target.parent
        try:
            directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    json.dump(state, f, separators=(",", ":"))
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, target)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
            # The rename itself is durable only once the directory entry is.
            dir_fd = os.open(directory, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        except OSError as err:
            reason = err.strerror or err
            raise StateFileError(f"cannot save state to {self.path}: {reason}") from err

    def load(self) -> dict[str, Any] | None:
        """The saved state, or None when there is none.

        Raises
        ------
        StateFileError
            When the file exists but cannot be read, is larger than
            :data:`MAX_STATE_BYTES`, is not UTF-8, or is not a JSON object of finite numbers.
        """
        try:
            with open(self.path, "rb") as f:
                data = f.read(MAX_STATE_BYTES + 1)
        except FileNotFoundError:
            return None
        except OSError as err:
            reason = err.strerror or err
            raise StateFileError(f"cannot read state file {self.path}: {reason}") from err
        if len(data) > MAX_STATE_BYTES:
            raise StateFileError(
                f"state file {self.path} is larger than {MAX_STATE_BYTES} bytes: not a state"
            )
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise StateFileError(
                f"state file {self.path} is not UTF-8 text (byte {err.start}): not a state"
            ) from err
        try:
            state = json.loads(text, parse_constant=_refuse_constant)
        except (ValueError, RecursionError) as err:  # JSONDecodeError is a ValueError
            first = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise StateFileError(f"state file {self.path} is corrupt: {first}") from err
        if not isinstance(state, dict):
            raise StateFileError(f"state file {self.path} does not hold a JSON object")
        return state

    def remove_stale_temporaries(self) -> list[Path]:
        """Remove the temporary files of saves that never finished (a ``kill -9``).

        Called once at start, before this process saves: a temporary file of this state
        file then belongs to a save that died. Returns the files removed.
        """
        removed = []
        target = self.target
        try:
            candidates = list(target.parent.glob(f".{target.name}.*.tmp"))
        except OSError:
            return []
        for tmp in candidates:
            try:
                if tmp.is_file() and not tmp.is_symlink():
                    tmp.unlink()
                    removed.append(tmp)
            except OSError:
                continue  # someone else's file, or gone already: not ours to report
        return removed

    def set_aside(self) -> Path | None:
        """Move an unusable state file out of the way; returns where it went (through a
        symbolic link: its target, so the link stays and the next save goes through it)."""
        path = self.target
        if not path.is_file():
            return None  # never move a directory (or a device) out of the way
        # The wall clock only names the file set aside, for the person who finds it.
        stamp = time.strftime("%Y%m%dT%H%M%S")
        target = path.with_name(f"{path.name}.bad-{stamp}")
        n = 1
        while target.exists():
            target = path.with_name(f"{path.name}.bad-{stamp}-{n}")
            n += 1
        try:
            os.replace(path, target)
        except OSError as err:
            raise StateFileError(f"cannot move aside {self.path}: {err.strerror or err}") from err
        return target


class AcceptedFreshnessFile:
    """The last EstimatorCmd freshness value a daemon accepted, in a file of its own.

    Apart from the learnt state (issue 21): a state set aside, or a fresh one, must never
    take the freshness back to 0, or every command captured since the key was made would
    be obeyed again. :meth:`save` is atomic and fsync'd (:class:`StateStore`), and the
    node calls it *before* it obeys the command, so a ``kill -9`` at any instant leaves a
    value at or above that of every command obeyed.
    """

    KIND = "AcceptedCmdFreshness"

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.store = StateStore(path)

    @property
    def path(self) -> Path:
        return self.store.path

    def load(self) -> int | None:
        """The saved value; None when there is no file; StateFileError when it is unusable."""
        state = self.store.load()
        if state is None:
            return None
        state = expect_kind(
            state, self.KIND, f"{self.path} is not an accepted command freshness file"
        )
        return count_of(state.get("freshness"), "freshness")

    def save(self, freshness: int) -> None:
        """Write ``freshness`` atomically and durably; StateFileError if it cannot be."""
        self.store.save({"kind": self.KIND, "version": 1, "freshness": freshness})
