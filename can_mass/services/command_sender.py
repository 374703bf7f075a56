"""One EstimatorCmd (RESET, HOLD or RESUME for a set of corners), encoded and sent.

An authenticated command (ICD v1.2, :mod:`can_mass.wire.secoc`) carries the next value
of the sender's freshness counter, kept in a small JSON file (:class:`FreshnessFile`)
that is advanced *before* the frame is sent, so a value is never used twice, even when
the send fails or the process is killed.
"""

from __future__ import annotations

from pathlib import Path

import can

from can_mass.core.state import StateStore, count_of, expect_kind
from can_mass.errors import BusError, StateFileError
from can_mass.wire.bus import BUS_FAULTS
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import ESTIMATOR_CMD_NAME, Command
from can_mass.wire.e2e import COUNTER_MODULUS
from can_mass.wire.secoc import freshness_trunc, mac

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
        self.store.save({"kind": "CommandFreshness", "version": 1, "freshness": value})
        return value


def counter_for(freshness: int) -> int:
    """The E2E counter of the command with this freshness value: a new one per command."""
    return freshness % COUNTER_MODULUS


def send_command(bus: can.BusABC, frame: can.Message) -> None:
    """Send the frame of :func:`command_frame`; BusError when the bus fails."""
    try:
        bus.send(frame)
    except BUS_FAULTS as err:
        raise BusError(f"bus fault while sending the command: {err}") from err
