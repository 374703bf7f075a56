"""``can-mass estimate``: the estimator daemon.

It receives the SuspAccel frames of the four corners, checks each one (E2E CRC and
counter, length, range, sensor status), aligns them by SampleIndex, runs one batched
PCE step per sample, and broadcasts MassEst_FL/FR/RL/RR and VehicleMass every 100 ms of
sample time and EstimatorDiag every second. It obeys EstimatorCmd (RESET / HOLD /
RESUME for a mask of corners).

What it has learned (the estimates and their confidence, the counters) is saved
atomically every few seconds and on SIGINT/SIGTERM, and restored at start when it
matches the configuration, so a restart, even after ``kill -9``, keeps a converged
mass; every corner then re-settles for 2 s before it adapts again. A state file that
cannot be used (not UTF-8, not JSON, too large, another configuration, a field of the
wrong type or out of range) is reported in one line and moved aside. SIGHUP, like
SIGINT and SIGTERM, saves and exits 0; a final save that failed is an error (exit 1).

With a command key it obeys only authenticated commands (ICD v1.3), and keeps the last
freshness value it accepted in a file of its own (``--cmd-freshness-file``, beside the
state), saved before a command is obeyed. Without that file it refuses to start: a
daemon that forgot it would obey every command ever captured. Create it once, or after
a loss, with ``--reset-freshness N`` (N: the highest freshness value any sender has used,
``can-mass command --show-freshness``; 0 for a key no sender has used yet).
With ``--sign-key-file`` every estimate cycle is followed by an EstimateAuth frame, a
truncated CMAC a gateway checks (``can-mass gateway --verify-key-file``).

While it runs it logs one INFO line a minute (frame rates, faults, the estimates), can
serve Prometheus metrics and a health check (``--metrics-port``, the ``metrics``
extra), and speaks systemd's notify protocol when started by a ``Type=notify`` unit
(tools/systemd/can-mass-estimate.service): READY once the bus is open and the state is
loaded, WATCHDOG from its receive loop.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
from collections.abc import Iterable
from pathlib import Path

from can_mass.commands._node import add_node_options, node_from_args
from can_mass.commands._options import (
    INPUTS_HELP,
    add_bus_options,
    add_command_parser,
    add_estimator_options,
    add_j1939_options,
    add_vehicle_option,
    bus_opener_from_args,
    j1939_from_args,
    open_bus_from_args,
    pipeline_config_from_args,
)
from can_mass.commands._output import say
from can_mass.core.node import EstimatorNode
from can_mass.core.state import AcceptedFreshnessFile, StateStore
from can_mass.errors import ConfigError, StateFileError
from can_mass.estimation import describe
from can_mass.services.daemon import EstimatorDaemon
from can_mass.services.signals import graceful_stop
from can_mass.services.systemd import SystemdNotifier
from can_mass.wire.bus import LOOPBACK_HOST, close_bus
from can_mass.wire.secoc import EstimateSigner, read_key_file

EXAMPLES = """\
examples:
  can-mass estimate --interface remote --channel ws://127.0.0.1:54701/
  can-mass estimate -i socketcan -c vcan0 --state /var/lib/can-mass/state.json
  can-mass estimate -i socketcan -c vcan0 --mass-range 500 2500 --method paper --order 5
  can-mass estimate --cmd-key-file /etc/can-mass/cmd.key --reset-freshness 0  # once, new key
  can-mass estimate -i socketcan -c vcan0 --cmd-key-file /etc/can-mass/cmd.key  # obeys commands
  can-mass estimate -i socketcan -c vcan0 --sign-key-file /etc/can-mass/sign.key  # EstimateAuth
  CAN_INTERFACE=remote CAN_CHANNEL=ws://127.0.0.1:54701/ can-mass estimate --no-state
  can-mass estimate -i socketcan -c can0 --metrics-port 9640   # curl 127.0.0.1:9640/health
  can-mass estimate -i socketcan -c can0 --j1939 --j1939-unsprung-mass 98
"""


#: What the exit line calls the frames the send pacing replaced by newer ones of their
#: message before their ICD cycle let them out: never sent, so receivers see a counter
#: jump (the demo's gateway counts them as lost; can_mass/services/pacing.py).
HELD_BACK = "held back (replaced by newer before their cycle)"


def default_state_path() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(
        os.path.expanduser("~"), ".local", "state"
    )
    return Path(base) / "can-mass" / "estimator-state.json"


def default_freshness_path(state: Path) -> Path:
    """The accepted command freshness file beside the state file ``state``."""
    return state.with_name(f"{state.stem}.cmd-freshness.json")


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """The daemon's options (over 50 lines: it declares about fifteen of them)."""
    p = add_command_parser(
        subparsers,
        "estimate",
        __doc__,
        EXAMPLES,
    )
    add_estimator_options(p)
    add_j1939_options(p)
    g = p.add_argument_group("state")
    g.add_argument(
        "--state", metavar="FILE", default=None, help=f"state file (default {default_state_path()})"
    )
    g.add_argument("--no-state", action="store_true", help="neither load nor save a state")
    g.add_argument(
        "--cmd-freshness-file",
        metavar="FILE",
        default=None,
        help="the last command freshness accepted, saved before a command is obeyed "
        "(default: beside the state file, <state>.cmd-freshness.json); with a command key "
        "the daemon refuses to start without it",
    )
    g.add_argument(
        "--reset-freshness",
        type=int,
        default=None,
        metavar="N",
        help="write N to the freshness file and exit: once for a new key (0), or after the "
        "file was lost (the highest freshness any sender used: can-mass command "
        "--show-freshness)",
    )
    g.add_argument(
        "--save-every",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds between state saves (default 5)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds of wall time (default: run until signalled)",
    )
    p.add_argument(
        "--poll-ms",
        type=float,
        default=20.0,
        metavar="MS",
        help="gather frames for MS between wake-ups: less CPU, at most MS more latency "
        "(default 20; estimate frames go out every 100 ms)",
    )
    g = p.add_argument_group("monitoring (the metrics extra: pip install 'can-mass[metrics]')")
    g.add_argument(
        "--metrics-port",
        type=int,
        default=None,
        metavar="PORT",
        help="serve Prometheus metrics on /metrics and a health check on /health "
        "(200 while frames are fresh, else 503); 0 picks a free port",
    )
    g.add_argument(
        "--metrics-host",
        default=LOOPBACK_HOST,
        metavar="ADDR",
        help=f"address the metrics server listens on (default {LOOPBACK_HOST})",
    )
    g.add_argument(
        "--stats-every",
        type=float,
        default=None,
        metavar="S",
        help="every S seconds, one line on stderr: frames, estimate latency since the "
        "last line (median, p99, max), the EstimatorDiag counters (default: only at exit)",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        metavar="K",
        help="the sensors run K times faster than real time (a simulator's --speedup): "
        "each message may go out K times per ICD cycle (default 1: never more often "
        "than the ICD's 100 ms / 1 s, whatever arrives)",
    )
    p.add_argument(
        "--sign-key-file",
        metavar="FILE",
        default=None,
        help="sign every estimate cycle with an EstimateAuth frame (ICD v1.3): a key of "
        "32 hex digits, mode 0600 (can-mass command --new-key FILE writes one)",
    )
    add_vehicle_option(p, INPUTS_HELP)
    add_node_options(p)
    add_bus_options(p)
    p.set_defaults(func=_do_estimate)


def _check_numbers(args: argparse.Namespace) -> None:
    """ConfigError naming the first option whose value is out of its range."""
    if not args.save_every > 0:
        raise ConfigError(f"save interval {args.save_every} s must be > 0")
    if not 0 <= args.poll_ms <= 50:
        raise ConfigError(f"poll interval {args.poll_ms} ms must be in [0, 50]")
    if args.metrics_port is not None and not 0 <= args.metrics_port <= 65535:
        raise ConfigError(f"metrics port {args.metrics_port} is not in [0, 65535]")
    if not 0 < args.speedup <= 100:  # also refuses NaN
        raise ConfigError(f"speedup {args.speedup} must be in (0, 100]")
    if args.stats_every is not None and not args.stats_every > 0:
        raise ConfigError(f"stats interval {args.stats_every} s must be > 0")


def _do_estimate(args: argparse.Namespace) -> int:
    _check_numbers(args)
    state_path = Path(args.state) if args.state else default_state_path()
    freshness = AcceptedFreshnessFile(args.cmd_freshness_file or default_freshness_path(state_path))
    if args.reset_freshness is not None:
        return _reset_freshness(freshness, args.reset_freshness)
    config = pipeline_config_from_args(args)
    node = node_from_args(
        args, config, "estimate", keep_published=False, j1939=j1939_from_args(args)
    )
    if args.sign_key_file is not None:
        node.signer = EstimateSigner(read_key_file(args.sign_key_file, "signing key"))
    if node.authenticator is not None:
        _keep_freshness(node, freshness)
    store = None if args.no_state else StateStore(state_path)
    bus = open_bus_from_args(args, consumes=node.can_filters())
    reopen = bus_opener_from_args(args, consumes=node.can_filters())
    # The stop flag from here on: a SIGTERM while the state loads or the servers start
    # ends the run cleanly too, instead of a KeyboardInterrupt at any point of that.
    with contextlib.ExitStack() as cleanup:
        cleanup.callback(close_bus, bus)
        stop = cleanup.enter_context(graceful_stop())
        daemon = EstimatorDaemon(
            bus,
            node,
            store,
            args.save_every,
            args.poll_ms / 1000.0,
            send_speedup=args.speedup,
            reopen=reopen,  # a bus server that restarts or drops it: back with back-off
        )
        systemd = cleanup.enter_context(SystemdNotifier())
        cleanup.callback(systemd.stopping)
        resumed = daemon.resume()
        say("estimate", resumed)
        # The demo's banner repeats this line: it names the estimator that really runs.
        say("estimate", f"estimator: {describe(config.estimator)}")
        _monitor(daemon, args, systemd, cleanup)
        systemd.ready(resumed)
        report = daemon.run(stop, args.duration)
    if daemon.reconnects:
        say("estimate", f"the bus was lost and opened again {daemon.reconnects} times")
    if report.send_errors:
        say("estimate", f"{report.send_errors} frames could not be sent")
    counts = ", ".join(f"{k} {v}" for k, v in node.diag_counters().items())
    held = 0 if daemon.pacer is None else daemon.pacer.skipped
    say(
        "estimate",
        f"{report.frames} frames received, {report.sent} sent, {held} {HELD_BACK}; {counts}",
    )
    say("estimate", _latency_line(report.latencies_s))
    return _say_what_was_saved(daemon, store)


def _reset_freshness(freshness: AcceptedFreshnessFile, value: int) -> int:
    if not 0 <= value < 1 << 53:
        raise ConfigError(f"freshness {value} must be in [0, 2^53)")
    freshness.save(value)
    say("estimate", f"wrote freshness {value} to {freshness.path}")
    return 0


def _keep_freshness(node: EstimatorNode, freshness: AcceptedFreshnessFile) -> None:
    """Start from the saved accepted freshness, and save each new one before obeying."""
    try:
        value = freshness.load()
    except StateFileError as err:
        raise ConfigError(
            f"{err}; commands stay refused until it is reset: can-mass estimate "
            f"--cmd-freshness-file {freshness.path} --reset-freshness N"
        ) from err
    if value is None:
        raise ConfigError(
            f"no command freshness file {freshness.path}: a daemon that forgot the last "
            "command it accepted would obey any command captured before. Create it with "
            f"can-mass estimate --cmd-freshness-file {freshness.path} --reset-freshness N "
            "(N: 0 for a new key, else the highest freshness any sender used: "
            "can-mass command --show-freshness)"
        )
    assert node.authenticator is not None
    node.authenticator.accept(value)
    node.save_freshness = freshness.save


def _say_what_was_saved(daemon: EstimatorDaemon, store: StateStore | None) -> int:
    """The last line: where the state went, or why not (exit 1 when the last save failed)."""
    if store is None:
        return 0
    if daemon.store is None:
        say("estimate", f"state not saved: {store.path} could not be moved aside and was kept")
        return 0
    if daemon.save_error is not None:
        raise StateFileError(f"the state was not saved: {daemon.save_error}")
    say("estimate", f"state saved to {store.path}")
    return 0


def _monitor(
    daemon: EstimatorDaemon,
    args: argparse.Namespace,
    systemd: SystemdNotifier,
    serving: contextlib.ExitStack,
) -> None:
    """The minute's status line, the stats line, the metrics server and the systemd
    watchdog, as asked."""
    daemon.watch(also=systemd.status if systemd.enabled else None)
    if systemd.watchdog_s is not None:
        daemon.loop.every(systemd.watchdog_s / 2, systemd.watchdog)
    if args.stats_every is not None:
        daemon.loop.every(args.stats_every, lambda now: say("estimate", _stats_line(daemon)))
    if args.metrics_port is not None:
        from can_mass.services.metrics import MetricsExporter  # noqa: PLC0415  (optional extra)

        exporter = MetricsExporter(daemon, args.metrics_host, args.metrics_port)
        exporter.attach()
        serving.enter_context(exporter)  # logs where it listens


def _stats_line(daemon: EstimatorDaemon) -> str:
    figures = daemon.stats()
    return "stats: " + ", ".join(
        f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items()
    )


def _latency_line(latencies: Iterable[float]) -> str:
    ms = sorted(x * 1e3 for x in latencies)
    if not ms:
        return "no estimate frames sent"
    p99 = ms[min(len(ms) - 1, int(0.99 * len(ms)))]
    return (
        f"latency from last sensor frame to estimate frames: median "
        f"{statistics.median(ms):.2f} ms, p99 {p99:.2f} ms, max {ms[-1]:.2f} ms"
    )
