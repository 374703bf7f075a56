"""Authenticated EstimatorCmd (ICD v1.2), AUTOSAR SecOC style: freshness + truncated CMAC.

An EstimatorCmd frame carries, after its E2E CRC and counter and its command::

    bits 20-23  Reserved        must be 0 (anything else is out_of_range)
    bits 24-31  FreshnessTrunc  the low 8 bits of the 64-bit freshness value
    bits 32-63  Mac             the first 32 bits of AES-128-CMAC over
                                data ID (0x00F0, 2 bytes big-endian)
                                || payload bytes 1-2 (Counter, Command, CornerMask, Reserved)
                                || the full freshness value (8 bytes big-endian)

The sender counts its freshness up by one per command and keeps it in a file
(``can-mass command``); the receiver keeps the last freshness it accepted (in the
daemon's state file) and accepts a frame only when its MAC is right for a freshness
value *above* that one. The full value is rebuilt from the 8 bits on the wire as the
smallest value above the last accepted one with those low bits, or one of the next
:data:`ACCEPT_WINDOW` - 1 candidates 256 apart, so a sender up to 4096 commands ahead
(one whose commands a daemon missed, or a daemon that lost its state) is still
accepted. The same frame sent again is rejected: its freshness is no longer above
the last accepted one.

The CMAC is the ``cryptography`` package's (the ``secure`` extra), never hand-rolled.
The key is 16 bytes, written as 32 hexadecimal digits in a file of mode 0600 or in
the environment variable :data:`KEY_ENV`.
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
from pathlib import Path
from typing import Any

from can_mass.errors import ConfigError
from can_mass.wire.dbc import ESTIMATOR_CMD_ID

#: The environment variable that may hold the command key (32 hexadecimal digits).
KEY_ENV = "CAN_MASS_CMD_KEY"
#: Key length [bytes] (AES-128).
KEY_BYTES = 16
#: MAC bits on the wire (truncated CMAC).
MAC_BITS = 32
#: Freshness bits on the wire (the low bits of the 64-bit freshness value).
FRESHNESS_BITS = 8
#: Candidate full freshness values tried for one frame (256 apart).
ACCEPT_WINDOW = 16
_FRESH_MOD = 1 << FRESHNESS_BITS
_FRESH_MAX = (1 << 64) - 1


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
    cmac_cls, aes = _cmac_class()
    c = cmac_cls(aes(key))
    data_id = ESTIMATOR_CMD_ID.to_bytes(2, "big")
    c.update(data_id + bytes(auth_payload) + freshness.to_bytes(8, "big"))
    return int.from_bytes(c.finalize()[: MAC_BITS // 8], "little")


def freshness_trunc(freshness: int) -> int:
    """The freshness bits sent on the wire."""
    return freshness % _FRESH_MOD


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
        if len(key) != KEY_BYTES:
            raise ConfigError(f"command key is {len(key)} bytes, expected {KEY_BYTES}")
        _cmac_class()  # refuse at start, not at the first command, without cryptography
        self._key = bytes(key)
        self.last_freshness = last_freshness

    def verify(self, data: bytes | bytearray) -> int | None:
        """The freshness value of an authentic, fresh frame (then remembered), else None.

        ``data`` is the 8-byte payload; its E2E CRC and signal ranges are already checked.
        """
        trunc = data[3]
        tag = bytes(data[4:8])
        last = self.last_freshness
        candidate = (last - last % _FRESH_MOD) + trunc
        if candidate <= last:
            candidate += _FRESH_MOD
        for _ in range(ACCEPT_WINDOW):
            if candidate > _FRESH_MAX:
                return None
            if hmac.compare_digest(mac(self._key, data[1:3], candidate).to_bytes(4, "little"), tag):
                self.last_freshness = candidate
                return candidate
            candidate += _FRESH_MOD
        return None


def parse_key(text: str, source: str) -> bytes:
    """A key from 32 hexadecimal digits; ConfigError naming ``source`` otherwise."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(
            f"command key in {source} must be {2 * KEY_BYTES} hexadecimal digits "
            f"({KEY_BYTES} bytes, AES-128), got {len(digits)} characters"
        )
    return key


def read_key_file(path: str | Path) -> bytes:
    """The key in ``path``; ConfigError if it is missing, malformed or not mode 0600.

    A key others can read is no secret: group or other permission bits refuse it.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError as err:
        raise ConfigError(f"cannot read command key file {p}: {err.strerror}") from err
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            f"command key file {p} has mode {stat.S_IMODE(mode):04o}; "
            f"it must be 0600 (chmod 600 {p})"
        )
    try:
        text = p.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read command key file {p}: {err}") from err
    return parse_key(text, str(p))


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
    "ACCEPT_WINDOW",
    "KEY_ENV",
    "CommandAuthenticator",
    "freshness_trunc",
    "load_key",
    "mac",
    "parse_key",
    "read_key_file",
    "write_new_key",
]
