"""The ``can-mass`` command: one entry point, one module per subcommand.

Each subcommand module of :mod:`can_mass.commands` exposes ``add_subparser(subparsers)``
which registers its parser and sets ``func`` (the cantools pattern). ``main`` takes
``argv`` explicitly so tests call it in-process.
"""

from __future__ import annotations

from can_mass._blas import limit_blas_threads

limit_blas_threads()  # before anything imports numpy

import argparse  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
from collections.abc import Iterator, Sequence  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from types import FrameType  # noqa: E402

from can_mass import __version__  # noqa: E402
from can_mass.commands import SUBCOMMAND_MODULES  # noqa: E402
from can_mass.errors import CanMassError  # noqa: E402


class _Parser(argparse.ArgumentParser):
    """argparse that reports a wrong argument as one ``error: ...`` line, exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="can-mass",
        description="Real-time sprung-mass estimation on a CAN bus.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"can-mass {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show a traceback instead of a one-line error"
    )
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module_name in SUBCOMMAND_MODULES:
        importlib.import_module(module_name).add_subparser(subparsers)
    return parser


@contextmanager
def _warnings_on_stderr(command: str) -> Iterator[None]:
    """The services' warnings as ``can-mass <command>: warning: ...`` lines on stderr.

    Only until the command line configures logging itself (issue 10's ``--log-level``).
    """
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"can-mass {command}: %(message)s"))
    handler.setLevel(logging.WARNING)
    logger = logging.getLogger("can_mass")
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP, like SIGINT, as KeyboardInterrupt until a service takes the
    signals over.

    So that a stop while the process is still importing or opening its bus (a second or
    two on a busy machine) also ends with exit 0, not with death by SIGTERM.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(argv: Sequence[str] | None = None) -> int:
    with _sigterm_as_interrupt():
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            with _warnings_on_stderr(args.command):
                return _run(args)
        except KeyboardInterrupt:
            return 0


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args) or 0)
    except (CanMassError, OSError) as err:
        if args.debug:
            raise
        print(f"error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
