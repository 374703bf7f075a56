"""One EstimatorCmd (RESET, HOLD or RESUME for a set of corners), encoded and sent.

An authenticated command (ICD v1.2, :mod:`can_mass.wire.secoc`) carries the next value
of the sender's freshness counter, kept in a small JSON file (:class:`FreshnessFile`)
that is advanced *before* the frame is sent, so a value is never used twice, even when
the send fails or the process is killed.

Since ICD v1.3 the daemon answers each command with an EstimatorCmdAck:
:func:`await_ack` waits for the one that answers a frame sent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import can

from can_mass.core.state import StateStore, count_of, expect_kind
from can_mass.errors import BusError, StateFileError
from can_mass.wire.bus import BUS_FAULTS, CanFilter, exact_filters
from can_mass.wire.codec import Encoder, FrameChecker
from can_mass.wire.dbc import ESTIMATOR_CMD_ACK_ID, ESTIMATOR_CMD_NAME, Command
from can_mass.wire.e2e import COUNTER_MODULUS
from can_mass.wire.secoc import CmdResult, freshness_trunc, mac

#: The state file of ``can-mass command``'s freshness counter, unless told another.
DEFAULT_FRESHNESS_FILE = Path("~/.can-mass/cmd-freshness.json")


def command_frame(
    command: Command,
    corner_mask: int,
    counter: int,
    *,
    key: bytes | None = None,
    freshness: int | None = None,
) -> can.Message:
    """The EstimatorCmd frame, with its E2E CRC and ``counter``.

    With ``key`` (16 bytes) and ``freshness`` (the full value, >= 1) the frame carries
    FreshnessTrunc and the truncated CMAC (ICD v1.2); without, both are 0 (a plain ICD v1
    command, which a daemon obeys only with ``--insecure-commands``).

    Raises
    ------
    WireError
        A counter outside 0..14 or a mask outside 1..15.
    """
    encoder = Encoder()
    encoder.set_counter(ESTIMATOR_CMD_NAME, counter)
    values = {"Command": int(command), "CornerMask": corner_mask}
    if key is not None:
        if freshness is None:
            raise ValueError("an authenticated command needs its freshness value")
        # Payload bytes 1-2 as the encoder lays them out: Counter | Command << 4, CornerMask.
        auth_payload = bytes([counter | int(command) << 4, corner_mask & 0x0F])
        values["FreshnessTrunc"] = freshness_trunc(freshness)
        values["Mac"] = mac(key, auth_payload, freshness)
    return encoder.encode(ESTIMATOR_CMD_NAME, values)


class FreshnessFile:
    """The sender's freshness counter in a JSON file (``{"kind": "CommandFreshness"}``).

    A missing file starts at 0 (the first command carries 1). A file that cannot be read
    is an error naming it: starting again at 0 would make every command stale to a
    daemon that has accepted higher values.
    """

    def __init__(self, path: str | Path) -> None:
        self.store = StateStore(Path(path).expanduser())

    @property
    def path(self) -> Path:
        return self.store.path

    def current(self) -> int:
        """The last value used (0 if none)."""
        state = self.store.load()
        if state is None:
            return 0
        state = expect_kind(
            state, "CommandFreshness", f"{self.path} is not a command freshness file"
        )
        return count_of(state.get("freshness"), "freshness")

    def advance(self) -> int:
        """The next value, saved before it is returned; StateFileError if it cannot be."""
        try:
            value = self.current() + 1
        except StateFileError as err:
            raise StateFileError(f"freshness file {self.path}: {err}") from err
        self.move_to(value)
        return value

    def move_to(self, value: int) -> None:
        """Save ``value`` as the last used (the next command carries ``value + 1``)."""
        self.store.save({"kind": "CommandFreshness", "version": 1, "freshness": value})


def counter_for(freshness: int) -> int:
    """The E2E counter of the command with this freshness value: a new one per command."""
    return freshness % COUNTER_MODULUS


def send_command(bus: can.BusABC, frame: can.Message) -> None:
    """Send the frame of :func:`command_frame`; BusError when the bus fails."""
    try:
        bus.send(frame)
    except BUS_FAULTS as err:
        raise BusError(f"bus fault while sending the command: {err}") from err


@dataclass(frozen=True)
class Ack:
    """What the daemon said of one command (EstimatorCmdAck, ICD v1.3)."""

    result: CmdResult
    last_freshness_low: int  # the low 32 bits of the daemon's last accepted freshness

    def daemon_freshness(self, near: int) -> int:
        """The daemon's full last accepted freshness: the value nearest ``near`` with
        those low 32 bits."""
        low = self.last_freshness_low
        value = near - (near - low) % (1 << 32)
        return value + (1 << 32) if near - value > 1 << 31 else value


def ack_filters() -> list[CanFilter]:
    """The frames a sender waiting for its acknowledgement reads."""
    return exact_filters([ESTIMATOR_CMD_ACK_ID])


def await_ack(bus: can.BusABC, frame: can.Message, timeout_s: float) -> Ack | None:
    """The acknowledgement of ``frame`` (same Counter, Command and FreshnessTrunc), or
    None when none came within ``timeout_s`` [s]; BusError when the bus fails."""
    checker = FrameChecker(ids=[ESTIMATOR_CMD_ACK_ID])
    want = (frame.data[1] & 0x0F, frame.data[1] >> 4, frame.data[3])
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        try:
            msg = bus.recv(timeout=left)
        except BUS_FAULTS as err:
            raise BusError(f"bus fault while waiting for the acknowledgement: {err}") from err
        if msg is None:
            return None
        values = checker.check(msg).values
        if values is None:
            continue
        got = (values["CmdCounter"], values["CmdCommand"], values["CmdFreshnessTrunc"])
        if got == want:
            return Ack(CmdResult(int(values["Result"])), int(values["LastFreshness"]))  # type: ignore[arg-type]
    return None
