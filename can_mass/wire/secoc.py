"""Authenticated EstimatorCmd (ICD v1.3), AUTOSAR SecOC style: freshness + truncated CMAC.

An EstimatorCmd frame carries, after its E2E CRC and counter and its command::

    bits 8-11   Counter         the freshness value modulo 15 (ICD v1.3: normative)
    bits 20-23  Reserved        must be 0 (anything else is out_of_range)
    bits 24-31  FreshnessTrunc  the low 8 bits of the 64-bit freshness value
    bits 32-63  Mac             the first 32 bits of AES-128-CMAC over
                                data ID (0x00F0, 2 bytes big-endian)
                                || payload bytes 1-2 (Counter, Command, CornerMask, Reserved)
                                || the full freshness value (8 bytes big-endian)

The sender counts its freshness up by one per command and keeps it in a file
(``can-mass command``); the receiver keeps the last freshness it accepted (in a file of
its own beside the daemon's state, saved before the command is obeyed) and accepts a
frame only when its MAC is right for a freshness value *above* that one.

**One MAC per frame** (issue 21). The 8 low bits (FreshnessTrunc) and the value modulo
15 (the E2E Counter) give the value modulo 3840 (256 and 15 are coprime); the full value
is rebuilt, as SecOC does, as the smallest value above the last accepted one with that
residue: :data:`FRESHNESS_WINDOW` = 3840 commands of a sender ahead of the daemon (one
whose commands the daemon missed) are heard with a single CMAC. Only when that one fails
is the value one window below tried, to tell a stale (replayed, or a sender behind)
frame from a forged one for the acknowledgement (:class:`CmdResult`); a flood of forged
frames costs at most two CMACs each, and the node rate-limits them besides.

The CMAC is the ``cryptography`` package's (the ``secure`` extra), never hand-rolled,
keyed once per key (:class:`KeyedCmac`): a raw CMAC from the kept context costs about
0.8 us here, against 15 us for building it per call as before (tools/bench_secoc.py).
The key is 16 bytes, written as 32 hexadecimal digits in a file of mode 0600 or in the
environment variable :data:`KEY_ENV`.
"""

from __future__ import annotations

import enum
import functools
import hmac
import os
import secrets
import stat
from pathlib import Path
from typing import Any, NamedTuple

from can_mass.errors import ConfigError
from can_mass.wire.dbc import ESTIMATE_AUTH_ID, ESTIMATOR_CMD_ID
from can_mass.wire.e2e import COUNTER_MODULUS

#: The environment variable that may hold the command key (32 hexadecimal digits).
KEY_ENV = "CAN_MASS_CMD_KEY"
#: Key length [bytes] (AES-128).
KEY_BYTES = 16
#: MAC bits on the wire (truncated CMAC).
MAC_BITS = 32
#: Freshness bits on the wire (the low bits of the 64-bit freshness value).
FRESHNESS_BITS = 8
_FRESH_MOD = 1 << FRESHNESS_BITS
#: Freshness values a sender may be ahead of the receiver and still be heard: FreshnessTrunc
#: (mod 256) and the E2E Counter (mod 15) fix the value modulo 256 x 15.
FRESHNESS_WINDOW = _FRESH_MOD * COUNTER_MODULUS
_FRESH_MAX = (1 << 64) - 1


class CmdResult(enum.IntEnum):
    """What the receiver made of one EstimatorCmd (EstimatorCmdAck.Result, ICD v1.3)."""

    ACCEPTED = 0
    BAD_MAC = 1  # another key, a forged frame, or a sender too far ahead
    STALE = 2  # the MAC is right for a value at or below the last accepted: a replay
    RATE_LIMITED = 3  # too many refused commands lately: dropped unchecked
    NO_KEY = 4  # the receiver has no key and obeys no command
    NOT_SAVED = 5  # authentic, but the accepted freshness could not be saved: not obeyed


def _cmac_class() -> tuple[Any, Any]:
    try:
        from cryptography.hazmat.primitives.ciphers.algorithms import (  # noqa: PLC0415
            AES,  # optional extra: can-mass[secure]
        )
        from cryptography.hazmat.primitives.cmac import CMAC  # noqa: PLC0415
    except ImportError as err:
        raise ConfigError(
            "authenticated commands need the 'cryptography' package: pip install 'can-mass[secure]'"
        ) from err
    return CMAC, AES


class KeyedCmac:
    """AES-128-CMAC with the key scheduled once; :meth:`tag` copies the keyed context.

    Raises
    ------
    ConfigError
        A key of another length, or no ``cryptography`` package.
    """

    def __init__(self, key: bytes) -> None:
        if len(key) != KEY_BYTES:
            raise ConfigError(f"command key is {len(key)} bytes, expected {KEY_BYTES}")
        cmac_cls, aes = _cmac_class()
        self._base = cmac_cls(aes(bytes(key)))

    def tag(self, data: bytes) -> bytes:
        """The full 16-byte CMAC of ``data``."""
        c = self._base.copy()
        c.update(data)
        digest: bytes = c.finalize()
        return digest


@functools.lru_cache(maxsize=8)
def _keyed(key: bytes) -> KeyedCmac:
    return KeyedCmac(key)


_CMD_DATA_ID = ESTIMATOR_CMD_ID.to_bytes(2, "big")


def _cmd_mac(cmac: KeyedCmac, auth_payload: bytes | bytearray, freshness: int) -> bytes:
    """The 4 MAC bytes as they stand in payload bytes 4-7."""
    return cmac.tag(_CMD_DATA_ID + bytes(auth_payload) + freshness.to_bytes(8, "big"))[
        : MAC_BITS // 8
    ]


def mac(key: bytes, auth_payload: bytes | bytearray, freshness: int) -> int:
    """The truncated AES-128-CMAC of one EstimatorCmd.

    Parameters
    ----------
    key : bytes
        16 bytes.
    auth_payload : bytes
        Payload bytes 1-2 of the frame (Counter, Command, CornerMask, Reserved).
    freshness : int
        The full freshness value, 0 .. 2^64 - 1.

    Returns
    -------
    int
        The first 32 bits of the CMAC, as the Mac signal (little-endian on the wire).
    """
    return int.from_bytes(_cmd_mac(_keyed(bytes(key)), auth_payload, freshness), "little")


def freshness_trunc(freshness: int) -> int:
    """The freshness bits sent on the wire."""
    return freshness % _FRESH_MOD


def freshness_residue(trunc: int, counter: int) -> int:
    """The freshness value modulo :data:`FRESHNESS_WINDOW` from its low 8 bits and the
    E2E counter (the value modulo 15): 256 = 1 (mod 15), so ``trunc + 256 k`` is
    ``trunc + k`` modulo 15."""
    return trunc + _FRESH_MOD * ((counter - trunc) % COUNTER_MODULUS)


def rebuilt_freshness(last: int, trunc: int, counter: int) -> int:
    """The smallest value above ``last`` with these low bits and this counter (SecOC's
    freshness reconstruction)."""
    residue = freshness_residue(trunc, counter)
    candidate = last - last % FRESHNESS_WINDOW + residue
    return candidate if candidate > last else candidate + FRESHNESS_WINDOW


class Verdict(NamedTuple):
    """The result of :meth:`CommandAuthenticator.check` and the freshness value rebuilt."""

    result: CmdResult
    freshness: int


class CommandAuthenticator:
    """The receive side: verifies MAC and freshness, remembers the last accepted value.

    Parameters
    ----------
    key : bytes
        16 bytes.
    last_freshness : int
        The last freshness value accepted (0: none yet; the sender's first is 1).
    """

    def __init__(self, key: bytes, last_freshness: int = 0) -> None:
        # Refuses at start, not at the first command, a bad key or no cryptography.
        self._cmac = KeyedCmac(key)
        self.last_freshness = last_freshness

    def check(self, data: bytes | bytearray) -> Verdict:
        """Judge one frame, without remembering it (the caller :meth:`accept` s it).

        ``data`` is the 8-byte payload; its E2E CRC and signal ranges are already checked.
        One CMAC for an authentic frame, two for any other (the second tells STALE).
        """
        tag = bytes(data[4:8])
        payload = bytes(data[1:3])
        last = self.last_freshness
        candidate = rebuilt_freshness(last, data[3], data[1] & 0x0F)
        if candidate <= _FRESH_MAX and hmac.compare_digest(
            _cmd_mac(self._cmac, payload, candidate), tag
        ):
            return Verdict(CmdResult.ACCEPTED, candidate)
        older = candidate - FRESHNESS_WINDOW
        if older >= 1 and hmac.compare_digest(_cmd_mac(self._cmac, payload, older), tag):
            return Verdict(CmdResult.STALE, older)
        return Verdict(CmdResult.BAD_MAC, candidate)

    def accept(self, freshness: int) -> None:
        """Remember ``freshness`` as the last accepted (after it was saved)."""
        self.last_freshness = max(self.last_freshness, freshness)

    def verify(self, data: bytes | bytearray) -> int | None:
        """The freshness value of an authentic, fresh frame (then remembered), else None."""
        verdict = self.check(data)
        if verdict.result is not CmdResult.ACCEPTED:
            return None
        self.accept(verdict.freshness)
        return verdict.freshness


class TokenBucket:
    """At most ``rate`` events per second on average, ``burst`` back to back.

    Times [s] are the caller's (the node's ``now``): the same frames give the same
    decisions live and in replay.
    """

    def __init__(self, rate: float, burst: float) -> None:
        self.rate = rate
        self.burst = burst
        self._tokens = burst
        self._stamp: float | None = None

    def take(self, now: float) -> bool:
        """True (and one token spent) when an event may happen at ``now``."""
        stamp = self._stamp
        if stamp is None or now > stamp:
            # Inline, no min(): at 10^4 forged frames/s every call counts (issue 21).
            if stamp is not None:
                tokens = self._tokens + (now - stamp) * self.rate
                self._tokens = tokens if tokens < self.burst else self.burst  # noqa: FURB136
            self._stamp = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False

    def give_back(self) -> None:
        """Return the token of an event that turned out not to count (an accepted command)."""
        self._tokens = min(self.burst, self._tokens + 1.0)


#: Estimate freshness: one tick [s] of the sender's clock (Unix time x 100).
TICK_S = 0.01
#: Estimate freshness bits on the wire (EstimateAuth.FreshnessTrunc).
AUTH_FRESHNESS_BITS = 16
_AUTH_MOD = 1 << AUTH_FRESHNESS_BITS
#: How far [ticks] an estimate's freshness may lie from the receiver's clock (5 s): the
#: clocks of sender and receiver must agree within it (vehicle time, gPTP, NTP).
AUTH_TOLERANCE_TICKS = 500
_AUTH_DATA_ID = ESTIMATE_AUTH_ID.to_bytes(2, "big")


def wall_ticks() -> int:
    """This machine's wall clock in estimate-freshness ticks (services pass it in)."""
    import time  # noqa: PLC0415  (only the services call it; the core never reads a clock)

    return int(time.time() / TICK_S)


def _cycle_bytes(frames: list[tuple[int, bytes]]) -> bytes:
    return b"".join(fid.to_bytes(2, "big") + bytes(data) for fid, data in frames)


def estimate_mac(cmac: KeyedCmac, frames: list[tuple[int, bytes]], freshness: int) -> int:
    """The 32-bit truncated CMAC of one estimate cycle (EstimateAuth.Mac, ICD v1.3)."""
    tag = cmac.tag(_AUTH_DATA_ID + _cycle_bytes(frames) + freshness.to_bytes(8, "big"))
    return int.from_bytes(tag[: MAC_BITS // 8], "little")


class EstimateSigner:
    """The sending side of EstimateAuth: a freshness value that only grows, and the MAC.

    Parameters
    ----------
    key : bytes
        16 bytes (``--sign-key-file``; its own key, not the command key).
    ticks : callable
        The sender's clock in :data:`TICK_S` ticks (:func:`wall_ticks`); the freshness is
        ``max(last + 1, ticks())``, so it grows by one at least per cycle and a restart
        goes on from the clock, with nothing to save.
    """

    def __init__(self, key: bytes, ticks: Any = wall_ticks) -> None:
        self._cmac = KeyedCmac(key)
        self._ticks = ticks
        self.freshness = 0

    def sign(self, frames: list[tuple[int, bytes]]) -> tuple[int, int]:
        """(FreshnessTrunc, Mac) of the cycle's frames, in the order they are sent."""
        self.freshness = max(self.freshness + 1, int(self._ticks()))
        return self.freshness % _AUTH_MOD, estimate_mac(self._cmac, frames, self.freshness)


class EstimateVerifier:
    """The receiving side of EstimateAuth (the gateway's ``--verify-key-file``).

    The full freshness is rebuilt from its 16 low bits as the value nearest the
    receiver's own clock; a cycle is authentic when the MAC matches, the value lies
    within :data:`AUTH_TOLERANCE_TICKS` of that clock, and above the last one accepted.
    """

    def __init__(
        self, key: bytes, ticks: Any = wall_ticks, tolerance: int = AUTH_TOLERANCE_TICKS
    ) -> None:
        self._cmac = KeyedCmac(key)
        self._ticks = ticks
        self.tolerance = tolerance
        self.last_freshness = 0

    def verify(self, frames: list[tuple[int, bytes]], trunc: int, tag: int) -> str | None:
        """None when the cycle is authentic (then remembered), else why not: "forged" (no
        MAC matches) or "stale" (a replay, or a clock too far off)."""
        now = int(self._ticks())
        candidate = now - (now - trunc) % _AUTH_MOD
        if now - candidate > _AUTH_MOD // 2:
            candidate += _AUTH_MOD
        if not hmac.compare_digest(
            estimate_mac(self._cmac, frames, candidate).to_bytes(4, "little"),
            tag.to_bytes(4, "little"),
        ):
            return "forged"
        if candidate <= self.last_freshness or abs(candidate - now) > self.tolerance:
            return "stale"
        self.last_freshness = candidate
        return None


def parse_key(text: str, source: str, what: str = "command key") -> bytes:
    """A key from 32 hexadecimal digits; ConfigError naming ``source`` otherwise."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(
            f"{what} in {source} must be {2 * KEY_BYTES} hexadecimal digits "
            f"({KEY_BYTES} bytes, AES-128), got {len(digits)} characters"
        )
    return key


def read_key_file(path: str | Path, what: str = "command key") -> bytes:
    """The key in ``path``; ConfigError if it is missing, malformed or not mode 0600.

    A key others can read is no secret: group or other permission bits refuse it.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError as err:
        raise ConfigError(f"cannot read {what} file {p}: {err.strerror}") from err
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            f"{what} file {p} has mode {stat.S_IMODE(mode):04o}; it must be 0600 (chmod 600 {p})"
        )
    try:
        text = p.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read {what} file {p}: {err}") from err
    return parse_key(text, str(p), what)


def load_key(path: str | Path | None, environ: dict[str, str] | None = None) -> bytes | None:
    """The command key: from ``path`` if given, else from :data:`KEY_ENV`, else None."""
    if path is not None:
        return read_key_file(path)
    env = os.environ if environ is None else environ
    text = env.get(KEY_ENV)
    return None if not text else parse_key(text, f"${KEY_ENV}")


def write_new_key(path: str | Path) -> Path:
    """Write a fresh random key to ``path`` with mode 0600; ConfigError if it exists."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError as err:
        raise ConfigError(f"command key file {p} exists; not overwriting a key") from err
    except OSError as err:
        raise ConfigError(f"cannot create command key file {p}: {err.strerror}") from err
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(secrets.token_hex(KEY_BYTES) + "\n")
    return p


__all__ = [
    "FRESHNESS_WINDOW",
    "KEY_ENV",
    "CmdResult",
    "CommandAuthenticator",
    "EstimateSigner",
    "EstimateVerifier",
    "KeyedCmac",
    "TokenBucket",
    "Verdict",
    "freshness_residue",
    "freshness_trunc",
    "load_key",
    "mac",
    "parse_key",
    "read_key_file",
    "rebuilt_freshness",
    "wall_ticks",
    "write_new_key",
]
