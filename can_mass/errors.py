"""The one exception hierarchy of can-mass.

Every error the package raises on purpose derives from :class:`CanMassError`, and
also from the builtin it resembles, so callers can catch either (the pattern of
python-can's ``CanTimeoutError(CanError, TimeoutError)``).

Bad frames from the bus are *not* exceptions: the receive path classifies, counts
and drops them. Exceptions are for a person's mistakes (configuration, arguments,
files) and for a bus that cannot be reached.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class CanMassError(Exception):
    """Base of every error raised by can-mass."""


class ConfigError(CanMassError, ValueError):
    """A configuration value is outside its valid range or of the wrong kind."""


class InputError(CanMassError, ValueError):
    """Data handed to a numerical routine is unusable (NaN/inf, wrong shape)."""


class WireError(CanMassError, ValueError):
    """A message cannot be encoded or decoded per the DBC (ICD v1)."""


class BusError(CanMassError, OSError):
    """A CAN bus cannot be opened or has gone away."""


class LogFileError(CanMassError, OSError):
    """A CAN log file cannot be read or written."""


class StateFileError(CanMassError, OSError):
    """A saved estimator state is corrupt or does not match the configuration."""


@contextlib.contextmanager
def reading_state(what: str) -> Iterator[None]:
    """Inside the block, a missing key or a value of the wrong type is a StateFileError.

    The one place that turns what reading a malformed saved state raises (KeyError,
    TypeError, ValueError, AttributeError) into ``StateFileError("<what> is malformed")``;
    here, beside the hierarchy, so that every package that saves a state can use it.
    """
    try:
        yield
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise StateFileError(f"{what} is malformed: {err}") from err


class CommandRefused(CanMassError):
    """The estimator refused a command, or never said what it made of it (ICD v1.3 ack)."""
