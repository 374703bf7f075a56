"""Fuzz the estimator node and the gateway with random frames on every ID they read.

    python tools/fuzz_node.py                   # 10^6 fuzz frames, seed 0
    python tools/fuzz_node.py --frames 10000 --seed 3
    python tools/fuzz_node.py --live-flood      # forged commands on live processes (below)
    python tools/fuzz_node.py --reject-cost     # CPU per forged command, in-process

The fuzz frames are interleaved with a genuine four-corner drive (so that there are
estimates to corrupt), in bursts: for 1 s of every 5 s of the drive one fuzz frame after
each genuine frame, for the other 4 s one after every 16th (a corner that the burst put
to FAULT as taken over by a second sender is estimated again, under fuzz). Of the fuzz
frames, on an ID
drawn from every ID the node reads (SuspAccel_*, EstimatorCmd) and the gateway reads
(MassEst_*, DamperEst, VehicleMass, EstimatorDiag):

* a half carry random bytes (any length 0..8 one time in ten),
* a half carry random bytes with a valid E2E CRC, a quarter of those with a counter
  that follows the ID's previous one (so that the counter check lets them in);
* and every burst (issue 21) is followed by a flood of forged commands: EstimatorCmd
  frames whose E2E, Command, CornerMask and Reserved are right and whose freshness and
  MAC are random, :data:`FLOOD` of them at 10^4 per second of node time. They must all
  be refused (none obeyed), and past the node's check budget dropped unchecked.

Every frame goes to an :class:`EstimatorNode` (with a command key, as in production)
and to a :class:`GatewayView`. The run fails, exit 1, on any exception, on any
published mass outside the estimator's prior (PCE-ML reports a mass beyond it at the
prior's edge) or not finite, and on any value the gateway accepts outside the DBC's
physical limits. It prints the frames per second and what the node counted.

``--live-flood`` measures the same flood on live processes (issue 21's acceptance): a
bus server (``can-mass bus``), a daemon with a command key and a simulator on the
loopback bus, measured for ``--seconds`` without a flood and then for ``--seconds`` while
``--senders`` processes send ``--rate`` forged commands per second in all (``--kind
foreign`` sends frames of an ID no one reads instead, to tell the cost of carrying 10^4
frames/s from that of judging them). It prints the load average, the rate the senders
reached and how many frames the daemon took, each process's own CPU time per second of
each phase [% of a core] (from /proc, not the wall clock), what the flood cost the
daemon in % of a core and in us of CPU per frame (which the machine's load changes
least), and the daemon's worst latency p99 of each phase (``--stats-every`` windows:
the age of the frame that completed an estimate when its frames went out). It exits 1
when the daemon used more than 5 % of a core more with the flood, its p99 went over
100 ms, or the senders reached less than 95 % of the rate.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass.core.node import EstimatorNode
from can_mass.services.gateway import GatewayView
from can_mass.services.simulator import log_frames
from can_mass.sim import Scenario
from can_mass.wire.bus import BUS_FAULTS, NO_FRAMES, close_bus, open_bus
from can_mass.wire.dbc import (
    DAMPER_EST_ID,
    ESTIMATOR_CMD_ID,
    ESTIMATOR_DIAG_ID,
    MASS_EST_IDS,
    SUSP_ACCEL_IDS,
    VEHICLE_MASS_ID,
    signal_range,
)
from can_mass.wire.e2e import COUNTER_MODULUS, e2e_crc
from can_mass.wire.remote import client_frame, send_raw

#: Every ID the node or the gateway reads.
FUZZ_IDS = (
    *SUSP_ACCEL_IDS,
    ESTIMATOR_CMD_ID,
    *MASS_EST_IDS,
    DAMPER_EST_ID,
    VEHICLE_MASS_ID,
    ESTIMATOR_DIAG_ID,
)
#: The drive the fuzz frames are mixed into [s] (repeated, SampleIndex running on).
DRIVE_S = 60.0
#: Genuine frames per fuzz cycle (5 s), of which the first BURST each carry a fuzz frame
#: and the others one in SPARSE_EVERY.
CYCLE, BURST, SPARSE_EVERY = 4000, 800, 16
#: Forged commands after each burst, 10^4 per second of node time (issue 21).
FLOOD, FLOOD_RATE_HZ = 2000, 10_000.0


@dataclass
class FuzzReport:
    """What a run found: ``failures`` is empty when it found nothing."""

    frames: int = 0
    fuzz_frames: int = 0
    seconds: float = 0.0
    estimates: int = 0  # published corner masses checked against the prior
    forged_cmds: int = 0  # forged commands of the floods
    failures: list[str] = field(default_factory=list)
    diag: dict[str, int] = field(default_factory=dict)


def _fuzz_frame(rng: np.random.Generator, counters: dict[int, int], t: float) -> can.Message:
    fid = int(FUZZ_IDS[rng.integers(len(FUZZ_IDS))])
    length = int(rng.integers(0, 9)) if rng.random() < 0.1 else 8
    data = bytearray(rng.integers(0, 256, length, dtype=np.uint8).tobytes())
    if length == 8 and rng.random() < 0.5:
        if rng.random() < 0.25:
            counter = (counters.get(fid, 0) + 1) % COUNTER_MODULUS
            counters[fid] = counter
            data[1] = (data[1] & 0xF0) | counter
        data[0] = e2e_crc(fid, data)
    return can.Message(timestamp=t, arbitration_id=fid, is_extended_id=False, data=bytes(data))


def forged_command(rng: np.random.Generator, counter: int, t: float) -> can.Message:
    """An EstimatorCmd whose E2E and ranges pass and whose freshness and MAC are random."""
    data = bytearray(rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
    data[1] = (counter % COUNTER_MODULUS) | int(rng.integers(1, 4)) << 4
    data[2] = int(rng.integers(1, 16))  # CornerMask 1..15, Reserved 0
    data[0] = e2e_crc(ESTIMATOR_CMD_ID, data)
    return can.Message(
        timestamp=t, arbitration_id=ESTIMATOR_CMD_ID, is_extended_id=False, data=bytes(data)
    )


def _check_published(node: EstimatorNode, lo: float, hi: float, report: FuzzReport) -> None:
    for pub in node.take_published():
        for ce in pub.batch.corners:
            m = ce.mass
            if m is not None and not (math.isfinite(m) and lo - 1e-6 <= m <= hi + 1e-6):
                report.failures.append(f"corner {ce.corner} mass {m} outside [{lo}, {hi}]")
            elif m is not None:
                report.estimates += 1


def _check_gateway(view: GatewayView, got: object, limit: float, report: FuzzReport) -> None:
    if got is None:
        return
    _, values, _ = got  # type: ignore[misc]
    mass = values.get("SprungMass")
    if mass is not None and not 0.0 <= mass <= limit:
        report.failures.append(f"gateway accepted SprungMass {mass}")


def fuzz(n_frames: int, seed: int = 0, key: bytes = bytes(range(16))) -> FuzzReport:
    """Run ``n_frames`` fuzz frames among genuine ones; see the module docstring."""
    rng = np.random.default_rng(seed)
    genuine = list(log_frames(Scenario(duration=DRIVE_S, seed=seed)))
    period = genuine[-1].timestamp + 0.005
    node = EstimatorNode(command_key=key)
    estimator = node.pipeline.config.estimator
    # A corner's prior; the vehicle estimator's corner loads: what its prior's loads put there.
    prior = getattr(estimator, "mass_range", None)
    lo, hi = prior if prior is not None else estimator.profile.corner_load_range()
    view = GatewayView()
    limit = signal_range("MassEst_FL", "SprungMass")[1]
    report = FuzzReport()
    counters: dict[int, int] = {}
    start = time.perf_counter()
    i = 0
    while report.fuzz_frames < n_frames:
        lap, j = divmod(i, len(genuine))
        real = genuine[j]
        t = real.timestamp + lap * period
        phase = i % CYCLE
        i += 1
        msgs = [
            can.Message(
                timestamp=t,
                arbitration_id=real.arbitration_id,
                is_extended_id=False,
                data=_next_lap(real.arbitration_id, real.data, lap),
            )
        ]
        if phase < BURST or phase % SPARSE_EVERY == 0:
            msgs.append(_fuzz_frame(rng, counters, t))
            report.fuzz_frames += 1
        if phase == BURST:  # a flood of forged commands, one every 100 us of node time
            commands = node.pipeline.counters.commands
            for k in range(FLOOD):
                at = t + k / FLOOD_RATE_HZ
                node.receive(forged_command(rng, k, at), at)
            report.forged_cmds += FLOOD
            if node.pipeline.counters.commands != commands:
                report.failures.append("a forged command was obeyed")
        for msg in msgs:
            try:
                node.receive(msg, t)
                node.tick(t)
                _check_published(node, lo, hi, report)
                _check_gateway(view, view.receive(msg), limit, report)
            except Exception:  # noqa: BLE001  (the point: any exception is a finding)
                report.failures.append(f"frame {msg}: {traceback.format_exc(limit=3)}")
            report.frames += 1
        if len(report.failures) > 20:
            break
    report.seconds = time.perf_counter() - start
    report.diag = node.diag_counters()
    return report


def _next_lap(fid: int, data: bytearray, lap: int) -> bytes:
    """A genuine frame of a later lap of the drive: SampleIndex moved on, CRC anew."""
    if not lap:
        return bytes(data)
    out = bytearray(data)
    index = int.from_bytes(out[2:4], "little")
    shift = round(DRIVE_S / 0.005) * lap
    out[2:4] = ((index + shift) % 65536).to_bytes(2, "little")
    out[0] = e2e_crc(fid, out)
    return bytes(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="fuzz frames")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--live-flood", action="store_true", help="measure on live processes")
    parser.add_argument("--rate", type=float, default=10_000.0, help="flood frames/s")
    parser.add_argument("--seconds", type=float, default=30.0, help="flood duration [s]")
    parser.add_argument("--kind", choices=("forged", "foreign"), default="forged")
    parser.add_argument("--senders", type=int, default=1, help="flooder processes")
    parser.add_argument(
        "--reject-cost", action="store_true", help="CPU per forged command, in this process"
    )
    parser.add_argument("--send-forged", metavar="URL", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.send_forged:
        return send_flood(args.send_forged, args.rate, args.seconds, args.kind)
    if args.reject_cost:
        for name, us in reject_cost().items():
            print(
                f"reject cost: {name}: {us:.2f} us of CPU per forged command "
                f"({us:.1f} % of a core at 10^4/s)"
            )
        print(f"reject cost: load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return 0
    if args.live_flood:
        return live_flood(args.rate, args.seconds, args.kind, args.senders)
    report = fuzz(args.frames, args.seed)
    rate = report.frames / report.seconds if report.seconds else float("nan")
    print(
        f"fuzz_node: {report.fuzz_frames} fuzz frames and {report.forged_cmds} forged "
        f"commands among {report.frames} frames, seed "
        f"{args.seed}, in {report.seconds:.1f} s ({rate:,.0f} frames/s); "
        f"{report.estimates} published corner masses checked against the prior"
    )
    print("fuzz_node: node counted " + ", ".join(f"{k} {v}" for k, v in report.diag.items()))
    for failure in report.failures[:20]:
        print(f"fuzz_node: FAILURE {failure}")
    print(f"fuzz_node: {len(report.failures)} failures")
    return 1 if report.failures else 0


#: An ID no one on the bus reads, for ``--kind foreign``.
FOREIGN_ID = 0x7F0
#: Batches a flood sender cycles through (each of rate/100 distinct frames).
_POOL_BATCHES = 64


def send_flood(url: str, rate: float, seconds: float, kind: str) -> int:
    """The flooder process: ``rate`` frames/s for ``seconds`` on the loopback bus at ``url``,
    in batches every 10 ms on absolute deadlines; says when it starts, and the rate it
    reached. The frames are made before, as the websocket frames a client sends
    (:func:`~can_mass.wire.remote.client_frame`, each masked), and a batch goes in one
    ``sendall``: still one websocket frame, one CAN frame, each, which the bus server
    reads and hands on to the daemon one by one. It asks the bus server for no frame."""
    rng = np.random.default_rng(21)
    per_batch = max(1, round(rate / 100.0))
    if kind == "forged":
        make = lambda k: forged_command(rng, k, time.time())  # noqa: E731
    else:
        make = lambda k: can.Message(  # noqa: E731
            timestamp=time.time(), arbitration_id=FOREIGN_ID, is_extended_id=False, data=bytes(8)
        )
    batches = [
        b"".join(client_frame(make(j * per_batch + k)) for k in range(per_batch))
        for j in range(_POOL_BATCHES)
    ]
    bus = open_bus("remote", url, consumes=NO_FRAMES)
    sent = 0
    print("flood: start", flush=True)
    start = due = time.monotonic()
    dropped = ""
    try:
        while (now := time.monotonic()) - start < seconds:
            send_raw(bus, batches[(sent // per_batch) % _POOL_BATCHES])
            sent += per_batch
            due += 0.01
            if due > now:
                time.sleep(due - now)
    except (*BUS_FAULTS, OSError) as err:  # the bus server dropped this sender (issue 21 #3)
        dropped = f", then dropped by the bus server ({type(err).__name__})"
    finally:
        # The line ends the measured phase: said before the close, which waits for the
        # server's answer.
        elapsed = time.monotonic() - start
        print(
            f"flood: {sent} {kind} frames in {elapsed:.1f} s ({sent / elapsed:,.0f}/s), "
            f"{100 * time.process_time() / elapsed:.1f} % of a core{dropped}",
            flush=True,
        )
        close_bus(bus)
    return 0


@dataclass
class _Phase:
    """One phase of a live flood: CPU seconds [s] of each process, the daemon's stats."""

    seconds: float = 0.0
    cpu: dict[str, float] = field(default_factory=dict)
    stats: list[str] = field(default_factory=list)  # the daemon's stats lines

    def load(self, name: str) -> float:
        """``name``'s CPU over the phase [% of a core]."""
        return 100.0 * self.cpu.get(name, 0.0) / self.seconds if self.seconds else math.nan


class _Stack:
    """A bus server, a keyed daemon and a simulator on the loopback bus (one tmp dir)."""

    def __init__(self, tmp: str, total_s: float, stats_s: float) -> None:
        from tests.support import can_mass  # noqa: PLC0415
        from tools.soak import Lines  # noqa: PLC0415

        env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
        cli = [sys.executable, "-m", "can_mass"]
        key = Path(tmp) / "cmd.key"
        subprocess.run([*cli, "command", "--new-key", str(key)], check=True, env=env)
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self.procs["bus server"] = bus = can_mass("bus", "--port", "0")
        self.url = bus.stdout.readline().split(" at ", 1)[1].split()[0]  # type: ignore[union-attr]
        remote = ["--interface", "remote", "--channel", self.url]
        keyed = ["--cmd-key-file", str(key), "--cmd-freshness-file", f"{tmp}/freshness.json"]
        subprocess.run([*cli, "estimate", *keyed, "--reset-freshness", "0"], check=True, env=env)
        self.procs["daemon"] = est = can_mass(
            "estimate", *remote, *keyed, "--no-state", "--stats-every", f"{stats_s:g}"
        )
        self.lines = Lines(est.stderr)
        time.sleep(3.0)
        self.procs["simulator"] = sim = can_mass(
            "simulate", *remote, "--duration", f"{total_s:g}", "--seed", "11"
        )
        Lines(sim.stderr)

    def cpu(self) -> dict[str, float]:
        from tools.soak import cpu_s  # noqa: PLC0415

        return {name: cpu_s(proc.pid) for name, proc in self.procs.items()}

    def measure(self, seconds: float, wait: object = None) -> _Phase:
        """The CPU of each process over ``seconds`` (or until ``wait()`` returns)."""
        t0, cpu0, lines0 = time.monotonic(), self.cpu(), len(self.lines.lines)
        if callable(wait):
            wait()
        else:
            time.sleep(seconds)
        cpu1 = self.cpu()
        phase = _Phase(time.monotonic() - t0, {k: cpu1[k] - cpu0[k] for k in cpu1})
        phase.stats = self.lines.lines[lines0:]
        return phase

    def stop(self) -> None:
        for proc in reversed(self.procs.values()):
            if proc.poll() is None:
                proc.send_signal(2)
        for proc in self.procs.values():
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()


def live_flood(rate: float, seconds: float, kind: str, senders: int) -> int:
    """A live stack, measured without and then with a flood; see the module docstring."""
    warmup_s, stats_s = 15.0, 5.0
    with tempfile.TemporaryDirectory(prefix="can-mass-flood-") as tmp:
        stack = _Stack(tmp, warmup_s + 2 * seconds + 60.0, stats_s)
        flooders: list[subprocess.Popen[str]] = []
        try:
            time.sleep(warmup_s)
            quiet = stack.measure(seconds)
            said: list[str] = []
            before = len(stack.lines.lines)
            flooders = _start_flooders(stack.url, rate, seconds, kind, senders)
            flood = stack.measure(
                seconds,
                lambda: said.extend(f.stdout.readline().strip() for f in flooders),  # type: ignore[union-attr]
            )
            for flooder in flooders:
                flooder.wait(60)
            time.sleep(stats_s + 1.0)  # the stats line that covers the flood's end
            # From the last line before the flood (the counts it started from) on.
            flood.stats = stack.lines.lines[max(0, before - 1) :]
            last = stack.lines.last("stats:") or ""
        finally:
            for flooder in flooders:
                if flooder.poll() is None:
                    flooder.kill()
            stack.stop()
    return _flood_report(quiet, flood, said, last, rate, kind, stats_s)


def _start_flooders(
    url: str, rate: float, seconds: float, kind: str, senders: int
) -> list[subprocess.Popen[str]]:
    """The sender processes, once every one of them is sending."""
    flooders = [
        subprocess.Popen(
            [
                sys.executable,
                __file__,
                *("--send-forged", url, "--rate", f"{rate / senders:g}"),
                *("--seconds", f"{seconds:g}", "--kind", kind),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(senders)
    ]
    for flooder in flooders:  # the window opens when every sender is sending
        flooder.stdout.readline()  # type: ignore[union-attr]
    return flooders


def _flood_report(
    quiet: _Phase,
    flood: _Phase,
    said: list[str],
    last: str,
    rate: float,
    kind: str,
    stats_s: float,
) -> int:
    """Print the figures of a live flood; 0 when it met issue 21's acceptance."""
    sent = sum(int(line.split()[1]) for line in said if line.startswith("flood:"))
    reached = sent / flood.seconds
    took = _count_delta(flood.stats, "RejectedCmds")
    print(f"live flood: load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"live flood: {len(said)} sender(s): {'; '.join(said)}; {reached:,.0f} frames/s over "
        f"{flood.seconds:.1f} s; the daemon took {took} of them ({took / flood.seconds:,.0f}/s; "
        + (
            f"the bus server dropped {max(0, sent - took)} as the daemon's oldest)"
            if kind == "forged"
            else "the bus server passes it none: not an ID it takes)"
        )
    )
    for name in flood.cpu:
        print(
            f"live flood: {name} {quiet.load(name):.1f} % of a core without the flood, "
            f"{flood.load(name):.1f} % with it"
        )
    extra = flood.load("daemon") - quiet.load("daemon")
    per_frame_us = 1e6 * (flood.cpu["daemon"] - quiet.cpu["daemon"] * flood.seconds / quiet.seconds)
    per_frame_us /= took if took else math.nan
    p99 = {"quiet": _worst_p99(quiet.stats), "flood": _worst_p99(flood.stats[1:])}
    print(
        f"live flood: the flood cost the daemon {extra:+.1f} % of a core (its own CPU time, "
        f"per second of the flood minus per second without); {per_frame_us:.1f} us per "
        f"flood frame it took: {per_frame_us * rate * 1e-4:.1f} % of a core at {rate:,.0f}/s"
    )
    print(
        f"live flood: the daemon's worst latency p99 ({stats_s:g} s windows) "
        f"{p99['quiet']:.1f} ms without the flood, {p99['flood']:.1f} ms with it"
    )
    print(f"live flood: the daemon's last stats: {last.split('stats: ', 1)[-1]}")
    met = extra <= 5.0 and p99["flood"] < 100.0 and reached >= 0.95 * rate
    print(
        "live flood: issue 21's acceptance (<= +5 % of a core, p99 < 100 ms) "
        + ("met" if met else "NOT met")
    )
    return 0 if met else 1


def reject_cost(frames: int = 100_000, repeat: int = 3) -> dict[str, float]:
    """CPU [us] a forged command costs a daemon's receive side, best of ``repeat`` runs of
    ``frames`` each, in this process: the server's websocket frames come through a local
    socket pair into python-can-remote's own client, into the buffered one
    (:mod:`can_mass.wire.remote`), and into the buffered one and then the daemon's
    handler (:meth:`EstimatorDaemon.on_message_received`, the node with a key). CPU
    time, side by side: the ratios hold on a loaded machine better than the figures."""
    import socket  # noqa: PLC0415
    import threading  # noqa: PLC0415

    from can_remote.protocol import RemoteProtocolBase  # noqa: PLC0415
    from can_remote.websocket import WebSocket  # noqa: PLC0415

    from can_mass.services.daemon import EstimatorDaemon  # noqa: PLC0415
    from can_mass.wire.remote import buffered_websocket_class, server_frames, take_message  # noqa: PLC0415

    rng = np.random.default_rng(0)
    pool = [forged_command(rng, k, time.time()) for k in range(4096)]
    wire = server_frames([pool[i % len(pool)] for i in range(frames)])

    def run(buffered: bool, daemon: EstimatorDaemon | None) -> float:
        ours, theirs = socket.socketpair()
        with ours, theirs:
            feeder = threading.Thread(target=ours.sendall, args=(wire,), daemon=True)
            feeder.start()
            kind = buffered_websocket_class() if buffered else WebSocket
            websocket = kind("local", "can.binary+json.v1", sock=theirs)
            protocol = RemoteProtocolBase(websocket)
            recv = protocol.recv
            if buffered:
                frames_in = websocket._buffer
                library = recv
                recv = lambda t: m if (m := take_message(frames_in)) is not None else library(t)  # noqa: E731
            handle = daemon.on_message_received if daemon is not None else lambda m: None
            recv(5.0)  # the first frame there
            t0 = time.process_time()
            for _ in range(frames - 1):
                handle(recv(5.0))
            spent = time.process_time() - t0
            feeder.join()
        return 1e6 * spent / (frames - 1)

    def daemon() -> EstimatorDaemon:
        bus = can.Bus(interface="virtual", channel="fuzz-node-reject-cost")
        return EstimatorDaemon(bus, EstimatorNode(command_key=bytes(range(16))))

    out = {}
    for name, buffered, make in (
        ("python-can-remote's client", False, None),
        ("buffered client", True, None),
        ("buffered client + daemon", True, daemon),
    ):
        best = math.inf
        for _ in range(repeat):
            d = make() if make is not None else None
            best = min(best, run(buffered, d))
            if d is not None:
                close_bus(d.bus)
        out[name] = best
    return out


def _count_delta(lines: list[str], counter: str) -> int:
    """How far ``counter`` of the daemon's stats lines went up over ``lines``."""
    values = [int(m.group(1)) for line in lines if (m := re.search(rf"{counter} (\d+)", line))]
    return values[-1] - values[0] if len(values) > 1 else 0


def _worst_p99(lines: list[str]) -> float:
    """The largest latency_p99_ms of the daemon's stats lines (nan without one)."""
    values = [
        float(m.group(1)) for line in lines if (m := re.search(r"latency_p99_ms ([\d.]+)", line))
    ]
    return max(values, default=float("nan"))


if __name__ == "__main__":
    sys.exit(main())
