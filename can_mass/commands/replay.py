"""``can-mass replay FILE_OR_DIR...``: the daemon's pipeline, offline, over recorded logs.

Every format python-can reads: candump -L ``.log``, Vector ``.asc`` and ``.blf``, PCAN
``.trc``, python-can ``.csv``, the ``.gz`` of each text format, and ASAM MDF4 ``.mf4``
(with the ``mf4`` extra). A directory stands for the log files in it.

The files are one drive, replayed in the order given (the estimates carry from one file to
the next), or with --per-file one drive each, which --jobs spreads over processes and --dask
over a Dask cluster; the results are the same either way. The estimates are the live
daemon's on the same frames: the frames go through the same pipeline, in file order, with
sample time taken from SampleIndex (the log's timestamps only decide what is published while
the sensors are silent). Without --out or --log-out the files are decoded as arrays (the fast
path, same numbers); --streaming takes the frames one by one, as the daemon does.

A damaged file is reported with its name and the line of each damaged line, which is skipped;
a truncated file, time going backwards, or a file with no usable frame (unknown or extended
IDs only) are reported too, and the other files go on.

exit status: 0 when every file was read whole and had usable frames; 1 when any file failed
(its rows in --summary say why in the "error" column), or when the run cannot start (no log
file, --jobs without --per-file); 2 on a wrong argument.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import IO, Any

from can_mass.commands._node import add_node_options, node_options_from_args
from can_mass.commands._options import (
    INPUTS_HELP,
    add_command_parser,
    add_estimator_options,
    add_j1939_options,
    add_vehicle_option,
)

EXAMPLES = """\
examples:
  can-mass replay drive.log
  can-mass replay day1.blf day2.blf --out est.csv --log-out est.log
  can-mass replay fleet/ --per-file --jobs 2 --summary masses.csv
  can-mass replay fleet/ --per-file --dask local --summary masses.jsonl
  can-mass replay drive.log --report report.html     # figures inline SVG, one file
  can-mass replay fleet/ --per-file --report reports/  # one per file + reports/index.html
  can-mass replay drive.asc --method paper --order 5 --gains 0.05 0.05
  can-mass replay drive.log --j1939 --log-out est.log   # + VW and CVW, every 1 s
  can-mass replay truck.blf --vehicle examples/truck.toml --channel 1   # its own signals
"""

SUMMARY_HELP = (
    "write one row per file and corner, CSV (or JSON lines for .jsonl): file, corner, "
    "mass_kg, mass_std_kg, damping_Nspm, status, sample_time_s, frames, bad_frames, error. "
    "The mass is the corner's last CONVERGED estimate (else its last one) with its status "
    "and sample time; error is empty for a good file"
)


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = add_command_parser(
        subparsers,
        "replay",
        __doc__,
        EXAMPLES,
    )
    p.add_argument(
        "logs", nargs="+", metavar="FILE_OR_DIR", help="log files or directories, in this order"
    )
    p.add_argument(
        "--per-file", action="store_true", help="each file is its own drive, with its own state"
    )
    p.add_argument("--summary", metavar="PATH", default=None, help=SUMMARY_HELP)
    p.add_argument(
        "--report",
        metavar="PATH",
        default=None,
        help="write a self-contained HTML report of the drive (convergence with 2-sigma "
        "bands, statuses over time, fault counters, summary; figures inline SVG); with "
        "--per-file PATH is a directory: one report per file and an index.html",
    )
    p.add_argument(
        "--jobs", type=int, default=1, metavar="N", help="with --per-file: N worker processes"
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="with --per-file: run on dask.distributed, 'local' for a LocalCluster of --jobs "
        "workers on 127.0.0.1, or a scheduler's address (needs the dask extra)",
    )
    p.add_argument(
        "--out",
        metavar="CSV",
        default=None,
        help="write every estimate frame as CSV (time_s,corner,mass_kg,damping_Nspm,"
        "mass_std_kg,status)",
    )
    p.add_argument(
        "--log-out",
        metavar="LOG",
        default=None,
        help="write every frame the daemon would have sent to a log",
    )
    p.add_argument(
        "--streaming",
        action="store_true",
        help="take the frames one by one through the daemon's node (as --out/--log-out do)",
    )
    add_vehicle_option(p, INPUTS_HELP)
    p.add_argument(
        "--channel",
        dest="log_channel",
        metavar="CHANNEL",
        default=None,
        help="take only the frames of this channel of a multi-channel log, as python-can "
        "reads it (candump: the interface, e.g. can1; .asc/.blf: python-can's channel "
        "number, 0 for the file's channel 1); the others are counted (other_channel)",
    )
    add_estimator_options(p)
    add_j1939_options(p)
    add_node_options(p)
    p.set_defaults(func=_do_replay)


def _do_replay(args: argparse.Namespace) -> int:
    # Imported here: `can-mass --help` needs none of it (issue 13, start-up time).
    from can_mass.commands._options import pipeline_config_from_args  # noqa: PLC0415
    from can_mass.commands._output import open_output, say  # noqa: PLC0415
    from can_mass.errors import ConfigError  # noqa: PLC0415
    from can_mass.services.replay import expand_paths, write_summary  # noqa: PLC0415

    parallel = args.jobs != 1 or args.dask is not None
    if parallel and not args.per_file:
        raise ConfigError("--jobs and --dask need --per-file (one drive is one task)")
    if parallel and (args.out or args.log_out):
        raise ConfigError("--out and --log-out write one stream: not with --jobs or --dask")
    if args.j1939 and not args.log_out:
        raise ConfigError("--j1939 adds frames to what is sent: it needs --log-out")
    config = pipeline_config_from_args(args)
    options = node_options_from_args(args, "replay")
    files, skipped = expand_paths(args.logs)
    if not files:
        raise ConfigError(f"no log file in {' '.join(args.logs)}")
    if skipped:
        say("replay", f"skipped {len(skipped)} files that are not logs (first: {skipped[0]})")
    progress = _progress(files)
    started = time.perf_counter()
    try:
        results = _run(args, config, options, files, progress)
    finally:
        progress.close()
    wall_s = time.perf_counter() - started
    if len(results) == 1 and results[0].frames == 0 and results[0].error:
        # Nothing was read: one error line, naming the file (issue 21).
        raise ConfigError(f"{results[0].file}: {results[0].error}")
    if args.summary:
        with open_output(args.summary) as out:
            rows = write_summary(out, results, jsonl=args.summary.lower().endswith(".jsonl"))
        say("replay", f"wrote {rows} summary rows to {args.summary}")
    if args.report:
        _write_reports(results, args.report, args.per_file)
    print(_report(results, args.per_file, wall_s))
    return 1 if any(r.failed for r in results) else 0


def _write_reports(results: list[Any], path: str, per_file: bool) -> None:
    from can_mass.commands._output import say  # noqa: PLC0415
    from can_mass.errors import ConfigError  # noqa: PLC0415
    from can_mass.services.replay import write_reports  # noqa: PLC0415

    try:
        written = write_reports(results, path, per_file)
    except OSError as err:
        raise ConfigError(f"cannot write the report {path}: {err.strerror}") from err
    where = written[0] if len(written) == 1 else f"{len(written) - 1} reports and {written[-1]}"
    say("replay", f"wrote {where}")


def _run(
    args: argparse.Namespace, config: Any, options: Any, files: list[str], progress: Any
) -> list[Any]:
    from can_mass.commands._options import j1939_from_args  # noqa: PLC0415
    from can_mass.commands._output import open_output, say  # noqa: PLC0415
    from can_mass.services.fleet import run_files  # noqa: PLC0415
    from can_mass.services.replay import CsvSink, Outputs, replay_drive  # noqa: PLC0415
    from can_mass.wire.logs import open_log_writer  # noqa: PLC0415

    if args.per_file and not (args.out or args.log_out):
        return run_files(
            files, config, args.jobs, args.dask, args.streaming, progress.done, options
        )
    log_out = open_log_writer(args.log_out) if args.log_out else None
    out_csv: IO[str] | None = None
    try:
        out_csv = open_output(args.out) if args.out else None
        sink = CsvSink(out_csv) if out_csv is not None else None
        outputs = Outputs(on_published=sink, log_out=log_out, j1939=j1939_from_args(args))
        drives = [[f] for f in files] if args.per_file else [files]
        results = []
        for drive in drives:
            results += replay_drive(
                drive, config, outputs, args.streaming, progress.done, progress.bytes, options
            )
    finally:
        if out_csv is not None:
            out_csv.close()
        if log_out is not None:
            log_out.stop()
    if sink is not None:
        say("replay", f"wrote {sink.rows} estimate rows to {args.out}")
    return results


class _Plain:
    """No progress bar (not a terminal, or no tqdm)."""

    def done(self, result: Any) -> None:
        pass

    def bytes(self, file: str, read: int) -> None:
        pass

    def close(self) -> None:
        pass


class _Bar:
    """A tqdm bar of the bytes read, with a percentage (the progress extra).

    Within a text log as its reader goes (ReadReport.bytes_read), a binary log or a file
    done by a worker (--jobs, --dask) when it is done; never backwards.
    """

    def __init__(self, files: list[str], tqdm: Any) -> None:
        self._sizes = {f: _size(f) for f in files}
        self._read = dict.fromkeys(files, 0)
        self._bar = tqdm(
            total=sum(self._sizes.values()),
            unit="B",
            unit_scale=True,
            desc="replay",
            file=sys.stderr,
            leave=False,
        )

    def done(self, result: Any) -> None:
        self.bytes(result.file, self._sizes.get(result.file, 0))

    def bytes(self, file: str, read: int) -> None:
        before = self._read.get(file, 0)
        if read > before:
            self._read[file] = read
            self._bar.update(read - before)

    def close(self) -> None:
        self._bar.close()


def _size(path: str) -> int:
    try:
        return Path(path).stat().st_size
    except OSError:
        return 0


def _progress(files: list[str]) -> _Plain | _Bar:
    if not sys.stderr.isatty():
        return _Plain()
    try:
        from tqdm import tqdm  # noqa: PLC0415
    except ImportError:
        return _Plain()
    return _Bar(files, tqdm)


def _report(results: list[Any], per_file: bool, wall_s: float) -> str:
    """What people read: each file's corners (or the drive's), counts, problems, speed.

    ``wall_s`` [s]: how long the replay took, start to end. Not the sum of the files'
    own times: with --jobs or --dask they overlap (a 64.9 s run once said "109.6 s").
    """
    from can_mass.services.gateway import format_value as num  # noqa: PLC0415

    lines = []
    shown = results if per_file else results[-1:]
    for result in shown:
        head = result.file if per_file else "drive of " + ", ".join(r.file for r in results)
        lines.append(head)
        lines.append(
            f"  {'corner':<7}{'mass kg':>10}{'+/- kg':>9}{'damping':>9}  "
            f"{'status':<11}{'at s':>9}  first CONVERGED"
        )
        for name, c in zip(("FL", "FR", "RL", "RR"), result.corners, strict=True):
            status = "-" if c.status is None else c.status.name
            first = "never" if c.first_converged_s is None else f"{c.first_converged_s:.1f} s"
            at = "-" if c.sample_time_s is None else f"{c.sample_time_s:.1f}"
            lines.append(
                f"  {name:<7}{num(c.mass, '.1f'):>10}{num(c.mass_std, '.1f'):>9}"
                f"{num(c.damping, '.0f'):>9}  {status:<11}{at:>9}  {first}"
            )
    for result in results:
        counts = ", ".join(f"{k} {v}" for k, v in result.counters.items() if v)
        lines.append(f"{result.file}: {result.frames} frames ({result.engine} path): {counts}")
        if result.error:
            lines.append(f"{result.file}: error: {result.error}")
    sample_s = sum(r.sample_time_s for r in results) if per_file else results[-1].sample_time_s
    work = sum(r.wall_s for r in results)
    speed = f" ({sample_s / wall_s:.0f}x real time)" if wall_s > 0 else ""
    # Worth saying only where the files ran side by side.
    overlap = f", {work:.1f} s of work over the files" if work > 1.05 * wall_s else ""
    failed = sum(r.failed for r in results)
    lines.append(
        f"replayed {sum(r.frames for r in results)} frames of {len(results)} files, "
        f"{sample_s:.1f} s of sample time in {wall_s:.1f} s{speed}{overlap}; {failed} failed"
    )
    return "\n".join(lines)
