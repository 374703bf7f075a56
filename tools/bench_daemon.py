"""Benchmark of start-up and of the daemon on the virtual bus: ``python tools/bench_daemon.py``.

Prints these figures, each measured in this run (the machine is shared: compare the
figures of one run with each other, as ratios):

1. import cost: the wall time of ``can-mass --help`` against ``python -c "import can"``
   (each the best of ``--repeats`` runs, alternated), and their ratio (issue 10: at most 3);
2. the estimator daemon's CPU on python-can's ``virtual`` bus, in this process: its
   thread's user + system time (from /proc) over the wall time, at four corners x 200 Hz
   real time from a simulator thread, and the share of the sensor frames sent that it
   handled; then with 2000 frames/s of other IDs on the bus (a busy vehicle bus), as
   ``can-mass estimate`` opens it (no ``can_filters`` off SocketCAN: the frame checker
   drops them), and with the daemon's filters as python-can's software filters, which
   show why they are not given there: ``recv(timeout=0)`` returns None at the first
   frame they drop, so each wake-up stops early and the daemon falls behind. On
   SocketCAN the kernel drops the other frames and the daemon never sees them.

The daemon on the remote bus (separate processes) is ``python tools/bench_services.py``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from can_mass._blas import limit_blas_threads  # noqa: E402

limit_blas_threads()

import can  # noqa: E402

from can_mass.core.node import EstimatorNode  # noqa: E402
from can_mass.services.daemon import EstimatorDaemon  # noqa: E402
from can_mass.services.simulator import send_paced  # noqa: E402
from can_mass.sim import Scenario  # noqa: E402
from can_mass.wire.dbc import SUSP_ACCEL_IDS  # noqa: E402

TICKS = os.sysconf("SC_CLK_TCK")
OTHER_TRAFFIC_HZ = 2000
SENSOR_HZ = 4 * 200


def _wall_s(argv: list[str]) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def startup_ratio(repeats: int) -> None:
    help_s, can_s = [], []
    for _ in range(repeats):  # alternated, so that a busy moment hits both
        help_s.append(_wall_s([sys.executable, "-m", "can_mass", "--help"]))
        can_s.append(_wall_s([sys.executable, "-c", "import can"]))
    a, b = min(help_s), min(can_s)
    print(f"can-mass --help {a:.2f} s, python -c 'import can' {b:.2f} s "
          f"(best of {repeats}): ratio {a / b:.2f}")


def _thread_cpu_s(thread: threading.Thread) -> float:
    stat = Path(f"/proc/self/task/{thread.native_id}/stat").read_text()
    fields = stat.rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def _other_traffic(bus: can.BusABC, stop: threading.Event) -> None:
    """OTHER_TRAFFIC_HZ frames/s of IDs can-mass does not take, in bursts every 10 ms."""
    frames = [can.Message(arbitration_id=0x400 + i % 64, is_extended_id=False, data=bytes(8))
              for i in range(OTHER_TRAFFIC_HZ // 100)]
    due = time.monotonic()
    while not stop.is_set():
        for frame in frames:
            bus.send(frame)
        due += 0.01
        time.sleep(max(0.0, due - time.monotonic()))


def virtual_cpu(seconds: float, other_traffic: bool, filters: bool) -> None:
    channel = f"bench-{other_traffic}-{filters}"
    node = EstimatorNode(keep_published=False)
    daemon_bus = can.Bus(interface="virtual", channel=channel,
                         can_filters=node.can_filters() if filters else None)
    sensors = can.Bus(interface="virtual", channel=channel)
    traffic = can.Bus(interface="virtual", channel=channel)
    daemon = EstimatorDaemon(daemon_bus, node, store=None)
    stop, stop_traffic = threading.Event(), threading.Event()
    worker = threading.Thread(target=daemon.run, args=(stop,))
    sender = threading.Thread(target=send_paced, args=(sensors, Scenario(duration=seconds + 8)))
    noise = threading.Thread(target=_other_traffic, args=(traffic, stop_traffic))
    worker.start()
    sender.start()
    if other_traffic:
        noise.start()
    try:
        time.sleep(5.0)  # past start-up and the first estimates
        c0, t0, n0 = _thread_cpu_s(worker), time.monotonic(), _sensor_frames(node)
        time.sleep(seconds)
        c1, t1, n1 = _thread_cpu_s(worker), time.monotonic(), _sensor_frames(node)
    finally:
        stop_traffic.set()
        sender.join()
        if other_traffic:
            noise.join()
        stop.set()
        worker.join()
        for bus in (daemon_bus, sensors, traffic):
            bus.shutdown()
    what = "sensors only" if not other_traffic else (
        f"+ {OTHER_TRAFFIC_HZ} frames/s of other IDs, "
        + ("python-can software filters" if filters else "as can-mass estimate opens it"))
    handled = (n1 - n0) / (SENSOR_HZ * (t1 - t0))
    print(f"daemon on the virtual bus, 4 corners x 200 Hz real time ({seconds:g} s), {what}: "
          f"CPU {100 * (c1 - c0) / (t1 - t0):.1f} % of one core, "
          f"{100 * handled:.0f} % of the sensor frames handled")


def _sensor_frames(node: EstimatorNode) -> int:
    return sum(node.checker.stats(fid).received for fid in SUSP_ACCEL_IDS)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="start-up runs of each")
    parser.add_argument("--no-startup", action="store_true", help="only the daemon's CPU")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of a CPU run [s]")
    args = parser.parse_args()
    if not args.no_startup:
        startup_ratio(args.repeats)
    virtual_cpu(args.seconds, other_traffic=False, filters=False)
    virtual_cpu(args.seconds, other_traffic=True, filters=False)
    virtual_cpu(args.seconds, other_traffic=True, filters=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
