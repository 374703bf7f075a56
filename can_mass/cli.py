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
import re  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
from collections.abc import Iterator, Mapping, Sequence  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from types import FrameType  # noqa: E402

from can_mass import __version__  # noqa: E402
from can_mass.commands import SUBCOMMANDS  # noqa: E402
from can_mass.errors import CanMassError, ConfigError  # noqa: E402


class _Parser(argparse.ArgumentParser):
    """argparse that reports a wrong argument as one ``error: ...`` line, exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole parser; with ``command``, only that subcommand's is built in full.

    The others are then listed by name and summary alone: building a subcommand's parser
    imports its module (the estimator, the simulator: seconds of start-up), which
    ``can-mass --help`` and ``can-mass replay`` do not need (issue 13). ``""`` builds none.
    """
    parser = _Parser(
        prog="can-mass",
        description="Real-time sprung-mass estimation on a CAN bus.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        # Else argparse takes a subcommand's --log (simulate) for an abbreviation of
        # --log-level/--log-file here and stops: "ambiguous option".
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"can-mass {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show a traceback instead of a one-line error"
    )
    _add_logging_options(parser, LOG_DEFAULTS)
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (module_name, summary) in SUBCOMMANDS.items():
        if command is None or name == command:
            importlib.import_module(module_name).add_subparser(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    for subparser in subparsers.choices.values():
        # Also after the subcommand; unset there, so the value given before it stands.
        _add_logging_options(subparser, dict.fromkeys(LOG_DEFAULTS, argparse.SUPPRESS))
        _as_plain_text(subparser)
    return parser


#: reST markup of the docstrings that are also the subcommands' help: a cross-reference
#: role (``:mod:`can_mass.sim```, ``:class:`~a.B```) and a literal (double backquotes).
_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")
_LITERAL = re.compile(r"``(.+?)``", flags=re.DOTALL)


def plain_text(text: str) -> str:
    """``text`` without its reST markup, for a terminal: a role becomes its target (the
    last name of a ``~`` one), a literal its content."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    return _LITERAL.sub(r"\1", text)


def _as_plain_text(parser: argparse.ArgumentParser) -> None:
    """The help of ``parser`` (its description, epilog and options) in plain text."""
    if parser.description:
        parser.description = plain_text(parser.description)
    if parser.epilog:
        parser.epilog = plain_text(parser.epilog)
    for action in parser._actions:
        if isinstance(action.help, str):
            action.help = plain_text(action.help)
    for group in parser._action_groups:
        if group.description:
            group.description = plain_text(group.description)


def _command_of(argv: Sequence[str]) -> str:
    """The subcommand ``argv`` names, or "" (none: ``--help``, a typo).

    The first word that is a subcommand's name: an option before it may take a value
    (``--log-level DEBUG estimate``).
    """
    return next((arg for arg in argv if arg in SUBCOMMANDS), "")


#: Defaults of the logging options.
LOG_DEFAULTS = {"log_level": "INFO", "log_file": None}
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def _add_logging_options(parser: argparse.ArgumentParser, defaults: Mapping[str, object]) -> None:
    g = parser.add_argument_group("logging")
    g.add_argument(
        "--log-level",
        type=str.upper,
        choices=LOG_LEVELS,
        default=defaults["log_level"],
        help="least severe log messages shown (default INFO: a status line a minute from "
        "the daemon, warnings, start and stop)",
    )
    g.add_argument(
        "--log-file",
        metavar="FILE",
        default=defaults["log_file"],
        help="append the log to FILE, with timestamps, instead of showing it on stderr",
    )


@contextmanager
def _logging_configured(args: argparse.Namespace) -> Iterator[None]:
    """The ``can_mass`` loggers to stderr (``can-mass <command>: ...``) or to a file.

    Configured here once for every command, and undone at the end, so that tests can
    call :func:`main` in-process again and again.
    """
    handler: logging.Handler
    if args.log_file is None:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"can-mass {args.command}: %(message)s"))
    else:
        try:
            handler = logging.FileHandler(args.log_file, encoding="utf-8")
        except OSError as err:
            raise ConfigError(f"cannot write log file {args.log_file}: {err.strerror}") from err
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logger = logging.getLogger("can_mass")
    previous = logger.level
    logger.setLevel(args.log_level)
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous)
        handler.close()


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


#: Subcommands that read and write no log file: python-can's MF4 reader is of no use to them.
NO_LOG_FILES = frozenset({"command", "bus", "dbc"})


def _without_log_backends(command: str) -> None:
    """Keep ``import can`` from importing asammdf (and with it pandas and numpy: 0.6 s of
    a 0.8 s import here, seconds under load) in a process that handles no log file.

    python-can imports every log format's optional backend when it is imported
    (``can.io.mf4`` tries asammdf); a None in :data:`sys.modules` makes that import fail
    as if asammdf were not installed, which python-can handles. Only in a process that
    has not imported python-can yet (a fresh ``can-mass command``), where the one
    command is all it will run.
    """
    if command in NO_LOG_FILES and "can" not in sys.modules:
        sys.modules.setdefault("asammdf", None)  # type: ignore[arg-type]


def main(argv: Sequence[str] | None = None) -> int:
    with _sigterm_as_interrupt():
        try:
            words = sys.argv[1:] if argv is None else argv
            _without_log_backends(_command_of(words))
            parser = build_parser(_command_of(words))
            args = parser.parse_args(words)
            try:
                with _logging_configured(args):
                    return _run(args)
            except ConfigError as err:  # the log file itself
                print(f"error: {err}", file=sys.stderr)
                return 1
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
