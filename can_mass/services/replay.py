"""The replay engine: the daemon's pipeline, offline, over recorded logs.

One drive over several files (the estimator's state carries from one to the next), or one
drive per file (``per_file``), each giving a :class:`FileResult` per file: the last
CONVERGED estimate of each corner, the frame counts, and what was wrong with the file.

Two paths give the same estimates, statuses and counters:

* the **fast path** reads a file as arrays (:func:`~can_mass.wire.logs.read_chunks`),
  checks them as arrays (:class:`~can_mass.wire.arrays.ArrayChecker`) and feeds the samples
  to :class:`~can_mass.core.bulk.BulkPipeline`; no frame is encoded;
* the **streaming path** hands every frame to the :class:`~can_mass.core.node.EstimatorNode`
  as the daemon does (``receive``, then ``tick`` with the log's own timestamps standing in
  for the daemon's clock), and yields the frames the daemon would have sent: what ``--out``
  and ``--log-out`` need.

The fast path is taken unless frames are to be written; a drive it cannot take (a sensor
status, a command, a frame out of order of SampleIndex, a resync: see
:mod:`~can_mass.core.bulk`) is replayed again, whole, through the streaming path.

The results are judged on the batches published per sample (the re-publications of the
last values while the sensors are silent say nothing new about the mass).
"""

from __future__ import annotations

import csv
import json
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

import can
import numpy as np
from numpy.typing import NDArray

from can_mass.core.bulk import BulkPipeline, StreamingNeeded
from can_mass.core.corners import STUCK_SAMPLES
from can_mass.core.estimates import EstimateBatch
from can_mass.core.j1939 import J1939Publisher
from can_mass.core.node import EstimatorNode, NodeOptions, Published
from can_mass.core.pipeline import PipelineConfig
from can_mass.core.plausibility import PlausibilityLimits
from can_mass.errors import ConfigError, LogFileError
from can_mass.services.gateway import CSV_HEADER, csv_row
from can_mass.services.report import DriveReport, TraceRecorder, index_html, render_report
from can_mass.wire.arrays import ArrayChecker
from can_mass.wire.codec import FrameClass, decode_reference
from can_mass.wire.dbc import (
    CORNERS,
    ESTIMATOR_CMD_ID,
    MASS_EST_IDS,
    SAMPLE_INDEX_MODULUS,
    SUSP_ACCEL_IDS,
    EstStatus,
)
from can_mass.wire.logs import CHUNK_FRAMES, ReadReport, log_format, read_chunks, scan_log

log = logging.getLogger(__name__)

#: The columns of ``--summary`` (one row per file and corner; with the vehicle estimator also
#: the rows ``total``, whose CG columns it fills, ``front`` and ``rear``: the axle loads).
SUMMARY_COLUMNS = (
    "file",
    "corner",
    "mass_kg",
    "mass_std_kg",
    "damping_Nspm",
    "status",
    "cg_from_front_m",
    "cg_lateral_m",
    "sample_time_s",
    "frames",
    "bad_frames",
    "error",
)
#: Checker classes that make a frame of an accepted ID a bad frame.
_BAD = (
    FrameClass.WRONG_DLC,
    FrameClass.CRC_ERROR,
    FrameClass.REPEATED,
    FrameClass.OUT_OF_RANGE,
    FrameClass.STATUS_NOT_OK,
)


#: The vehicle estimator's rows after the corners': the total, then the axle loads.
BODY_ROWS = ("total", "front", "rear")


@dataclass
class CornerResult:
    """One corner's result for a file: its last CONVERGED estimate, else its last one. The
    same for the vehicle estimator's total (with its CG) and each axle's load."""

    status: EstStatus | None = None
    mass: float | None = None
    mass_std: float | None = None
    damping: float | None = None
    sample_time_s: float | None = None
    first_converged_s: float | None = None
    cg_from_front: float | None = None
    cg_lateral: float | None = None


@dataclass
class FileResult:
    """What replaying one file gave (see the module docstring)."""

    file: str
    corners: list[CornerResult] = field(default_factory=lambda: [CornerResult() for _ in CORNERS])
    #: The vehicle estimator's total, front and rear axle (:data:`BODY_ROWS`); empty else.
    body: dict[str, CornerResult] = field(default_factory=dict)
    frames: int = 0
    bad_frames: int = 0
    unknown: int = 0
    error: str = ""
    counters: dict[str, int] = field(default_factory=dict)
    engine: str = "fast"
    sample_time_s: float = 0.0
    wall_s: float = 0.0
    #: What a drive report draws of the file (bounded; services/report.py).
    trace: TraceRecorder = field(default_factory=TraceRecorder, compare=False, repr=False)

    @property
    def failed(self) -> bool:
        return bool(self.error)

    def rows(self) -> list[dict[str, Any]]:
        """The file's rows of :data:`SUMMARY_COLUMNS`, one per corner, then the vehicle
        estimator's total, front and rear (None: no value)."""
        named = [*zip(CORNERS, self.corners, strict=True)]
        named += [(key, self.body[key]) for key in BODY_ROWS if key in self.body]
        return [
            {
                "file": self.file,
                "corner": name,
                "mass_kg": _rounded(res.mass, 1),
                "mass_std_kg": _rounded(res.mass_std, 1),
                "damping_Nspm": _rounded(res.damping, 0),
                "status": "" if res.status is None else res.status.name,
                "cg_from_front_m": _rounded(res.cg_from_front, 3),
                "cg_lateral_m": _rounded(res.cg_lateral, 3),
                "sample_time_s": _rounded(res.sample_time_s, 3),
                "frames": self.frames,
                "bad_frames": self.bad_frames,
                "error": self.error,
            }
            for name, res in named
        ]


def _rounded(value: float | None, digits: int) -> float | None:
    return None if value is None else round(float(value), digits)


class _Judge:
    """Keeps, per corner, the last CONVERGED estimate and the last estimate of a file."""

    def __init__(self, result: FileResult) -> None:
        self.result = result
        self.last: dict[int | str, CornerResult] = {}

    def __call__(self, batch: EstimateBatch) -> None:
        t = batch.time_s
        for ce in batch.corners:
            self._take(ce.corner, CornerResult(ce.status, ce.mass, ce.mass_std, ce.damping, t))
        body = batch.body
        if body is not None:
            v = batch.vehicle
            total = CornerResult(v.status, v.total_mass, v.total_std, None, t)
            total.cg_from_front, total.cg_lateral = body.cg_from_front, body.cg_lateral
            self._take("total", total)
            for key, load, std in zip(
                ("front", "rear"), body.axle_load, body.axle_load_std, strict=True
            ):
                self._take(key, CornerResult(body.status, load, std, None, t))
        self.result.sample_time_s = t
        self.result.trace(batch)

    def _take(self, key: int | str, seen: CornerResult) -> None:
        """The row's estimate now: kept as its result if CONVERGED, as its last anyway."""
        self.last[key] = seen
        if seen.status != EstStatus.CONVERGED:
            return
        res = self._result(key)
        first = None if res is None else res.first_converged_s
        seen.first_converged_s = seen.sample_time_s if first is None else first
        if isinstance(key, int):
            self.result.corners[key] = seen
        else:
            self.result.body[key] = seen

    def _result(self, key: int | str) -> CornerResult | None:
        return self.result.corners[key] if isinstance(key, int) else self.result.body.get(key)

    def close(self) -> None:
        """A corner (or a body's row) that never converged reports its last estimate."""
        for key, last in self.last.items():
            res = self._result(key)
            if res is None or res.status is None:
                if isinstance(key, int):
                    self.result.corners[key] = last
                else:
                    self.result.body[key] = last


# ---------------------------------------------------------------------- one drive
@dataclass
class Outputs:
    """What the streaming path writes as it goes (None: not asked for)."""

    on_published: Callable[[Published], None] | None = None
    log_out: can.Listener | None = None
    #: The J1939 weight messages to send beside the ICD's (``--j1939``; into ``log_out``).
    j1939: J1939Publisher | None = None

    @property
    def any(self) -> bool:
        return self.on_published is not None or self.log_out is not None


#: Told ``(file, bytes of it read so far)`` as a file is read (see ReadReport.bytes_read).
OnBytes = Callable[[str, int], None]


def replay_drive(
    paths: Sequence[str | Path],
    config: PipelineConfig | None = None,
    outputs: Outputs | None = None,
    streaming: bool = False,
    on_file_done: Callable[[FileResult], None] | None = None,
    on_bytes: OnBytes | None = None,
    options: NodeOptions | None = None,
) -> list[FileResult]:
    """Replay ``paths`` in order as one drive; one :class:`FileResult` per file.

    ``options`` are the node's (the command key, the plausibility limits: ``--cmd-key-file``,
    ``--max-accel``, ...; default :class:`~can_mass.core.node.NodeOptions`).

    ``streaming`` forces the streaming path (it is taken anyway when ``outputs`` asks for
    frames). A file that cannot be read is a result with an error; the others go on.
    ``on_file_done`` sees each result as it is made and ``on_bytes`` the reading of each
    file as it goes (for progress: a drive the fast path hands over to the streaming path
    shows its first files again).
    """
    cfg = config if config is not None else PipelineConfig()
    outs = outputs if outputs is not None else Outputs()
    opts = options if options is not None else NodeOptions()
    # The fast path reads SuspAccel arrays by SampleIndex: a vehicle's own signals
    # (resampled by timestamp) and a channel filter are the streaming node's.
    if not (streaming or outs.any or opts.inputs is not None or opts.channel is not None):
        try:
            return _drive(paths, _FastEngine(cfg, opts), on_file_done, on_bytes)
        except StreamingNeeded:
            pass  # replayed whole through the streaming node
        except Exception as err:  # noqa: BLE001  (a defect of the fast path: not the end)
            log.warning(
                "warning: the fast path failed on %s (%s: %s); replaying it through the "
                "streaming node",
                ", ".join(str(p) for p in paths),
                type(err).__name__,
                err,
            )
    return _drive(paths, _StreamingEngine(cfg, outs, opts), on_file_done, on_bytes)


def _drive(
    paths: Sequence[str | Path],
    engine: _FastEngine | _StreamingEngine,
    on_file_done: Callable[[FileResult], None] | None,
    on_bytes: OnBytes | None,
) -> list[FileResult]:
    results = []
    for path in paths:
        result = FileResult(file=str(path), engine=engine.name)
        t0 = time.perf_counter()
        before = engine.counters()
        try:
            engine.replay(Path(path), result, on_bytes)
        except (LogFileError, OSError) as err:
            result.error = str(err)
        _count(result, before, engine.counters())
        result.wall_s = time.perf_counter() - t0
        if not result.error and result.counters.get("usable", 0) == 0:
            result.error = _no_usable_frame(result)
        result.counters.pop("usable", None)
        results.append(result)
        if on_file_done is not None:
            on_file_done(result)
    return results


def _count(result: FileResult, before: dict[str, int], after: dict[str, int]) -> None:
    """This file's share of the drive's cumulative counters."""
    result.counters = {k: after[k] - before.get(k, 0) for k in after}
    result.unknown = result.counters.get("unknown_id", 0)
    result.bad_frames += sum(result.counters.get(FrameClass(c).label, 0) for c in _BAD)


def _no_usable_frame(result: FileResult) -> str:
    if result.frames == 0:
        return "no frame in the file"
    return (
        f"no usable frame: {result.frames} frames, {result.unknown} of unknown or extended "
        f"IDs, {result.bad_frames} bad (none is a good SuspAccel frame of ICD v1)"
    )


def _counters_of(node: EstimatorNode) -> dict[str, int]:
    """The drive's cumulative counts: frames by class (and lost), then the pipeline's, then
    the node's own (commands refused, implausible samples, a second sender's frames)."""
    checker = node.checker
    out = node.frame_stats().as_dict()
    out.update(asdict(node.pipeline.counters))
    diag = node.diag_counters()
    out.update(
        rejected_cmds=diag["RejectedCmds"],
        implausible=diag["Implausible"],
        second_sender=diag["SecondSender"],
    )
    out["usable"] = sum(checker.stats(fid).accepted for fid in (*SUSP_ACCEL_IDS, ESTIMATOR_CMD_ID))
    if node.inputs is not None:
        out.update(node.inputs.counts())
        out["usable"] += node.inputs.stats.accepted
    if node.channel is not None:
        out["other_channel"] = node.other_channel_frames
    return out


def _note_read(result: FileResult, report: ReadReport, on_bytes: OnBytes | None) -> None:
    if on_bytes is not None:
        on_bytes(result.file, report.bytes_read)
    result.frames += report.frames
    result.bad_frames += report.damaged
    problems = report.problems()
    if problems:
        result.error = "; ".join(problems)


#: Frames between two calls of ``on_bytes`` on the streaming path.
_BYTES_EVERY = 1 << 14


class _StreamingEngine:
    """Every frame through the node, as the daemon would take it."""

    name = "streaming"

    def __init__(self, config: PipelineConfig, outputs: Outputs, options: NodeOptions) -> None:
        self.node = options.node(config, j1939=outputs.j1939)
        self.outputs = outputs

    def counters(self) -> dict[str, int]:
        return _counters_of(self.node)

    def replay(self, path: Path, result: FileResult, on_bytes: OnBytes | None) -> None:
        judge = _Judge(result)
        report = ReadReport(path)
        node, outs = self.node, self.outputs
        node.keep_published = True
        receive, tick = node.receive, node.tick
        try:
            for msg in scan_log(path, report):
                if on_bytes is not None and report.frames % _BYTES_EVERY == 0:
                    on_bytes(result.file, report.bytes_read)
                now = msg.timestamp
                sent = receive(msg, now)
                for pub in node.take_published() if node.published else ():
                    judge(pub.batch)
                    if outs.on_published is not None:
                        outs.on_published(pub)
                sent += tick(now)
                for pub in node.take_published() if node.published else ():
                    if outs.on_published is not None:
                        outs.on_published(pub)
                if outs.log_out is not None:
                    for frame in sent:
                        outs.log_out.on_message_received(frame)
        finally:
            judge.close()
            _note_read(result, report, on_bytes)


class _FastEngine:
    """Arrays through the array checker and the bulk pipeline (see the module docstring)."""

    name = "fast"
    chunk_frames = CHUNK_FRAMES

    def __init__(self, config: PipelineConfig, options: NodeOptions) -> None:
        self.node = options.node(config)
        # The node's checker and counters, with the pipeline that takes arrays.
        self.node.pipeline = self.pipeline = BulkPipeline(config)
        self.checker = ArrayChecker(self.node.checker, reset_after(self.node))
        self.guard = _StreamGuard(options.limits, len(SUSP_ACCEL_IDS))
        self._last_good: dict[int, NDArray[np.uint8]] = {}  # the last CRC-good frame per ID

    def counters(self) -> dict[str, int]:
        return _counters_of(self.node)

    def replay(self, path: Path, result: FileResult, on_bytes: OnBytes | None) -> None:
        judge = _Judge(result)
        report = ReadReport(path)
        try:
            for chunk in read_chunks(path, report, self.chunk_frames):
                for batch in self._chunk(chunk):
                    judge(batch)
                if on_bytes is not None:
                    on_bytes(result.file, report.bytes_read)
            for batch in self.pipeline.finish():
                judge(batch)
        finally:
            judge.close()
            _note_read(result, report, on_bytes)

    def _check_repeats(self, chunk: Any) -> None:
        """A counter repeated with another payload is a second sender's evidence, which only
        the node's SenderWatch weighs: such a file goes to the streaming node. (A plain
        duplicate, the same bytes again, is only counted, here as there.)"""
        for fid in SUSP_ACCEL_IDS:
            rows = np.flatnonzero(~chunk.special & (chunk.frame_id == fid) & (chunk.dlc == 8))
            if not rows.size:
                continue
            data = chunk.data[rows]
            data = data[self.checker.crc_ok(fid, data)]
            last = self._last_good.get(fid)
            if last is not None:
                data = np.concatenate((last[None, :], data))
            if len(data):
                self._last_good[fid] = data[-1].copy()
            same_counter = (data[1:, 1] & 0x0F) == (data[:-1, 1] & 0x0F)
            if (same_counter & (data[1:] != data[:-1]).any(axis=1)).any():
                raise StreamingNeeded("a counter repeated with another payload (a second sender?)")

    def _chunk(self, chunk: Any) -> list[EstimateBatch]:
        self._check_repeats(chunk)
        accepted = self.checker.check(
            chunk.frame_id, chunk.special, chunk.dlc, chunk.data, chunk.timestamp
        )
        rows, corners, index, zu, zs = [], [], [], [], []
        for acc in accepted:
            if acc.frame_id == ESTIMATOR_CMD_ID and acc.row.size:
                raise StreamingNeeded("the log holds commands")
            if acc.status_row.size:
                raise StreamingNeeded("a sensor reports a status")
            if acc.frame_id == ESTIMATOR_CMD_ID:
                continue
            rows.append(acc.row)
            corners.append(np.full(acc.row.size, SUSP_ACCEL_IDS.index(acc.frame_id)))
            index.append(acc.values["SampleIndex"])
            zu.append(acc.values["UnsprungAccel"])
            zs.append(acc.values["SprungAccel"])
        if not rows:
            return []
        order = np.argsort(np.concatenate(rows), kind="stable")
        corner = np.concatenate(corners)[order]
        sample = np.concatenate(index)[order].astype(np.int64)
        u = np.concatenate(zu)[order].astype(np.float64)
        z = np.concatenate(zs)[order].astype(np.float64)
        self.guard.check(corner, sample, u, z)
        return self.pipeline.push_frames(corner, sample, u, z)


class _StreamGuard:
    """What only the streaming node judges, found on arrays: a sample the node's
    :class:`~can_mass.core.plausibility.PlausibilityFilter` might refuse, or a corner's
    SampleIndex that does not step forward (:class:`~can_mass.core.plausibility.SenderWatch`'s
    evidence). Conservative: it hands over whenever the node *might* decide otherwise."""

    def __init__(self, limits: PlausibilityLimits, n_corners: int) -> None:
        self.limits = limits
        self._last: list[tuple[int, float, float] | None] = [None] * n_corners
        #: Per corner and signal (zu, zs): samples in a row equal to the one before.
        self._same = np.zeros((n_corners, 2), dtype=np.int64)

    def check(
        self,
        corner: NDArray[np.int64],
        sample: NDArray[np.int64],
        u: NDArray[np.float64],
        z: NDArray[np.float64],
    ) -> None:
        bound = self.limits.max_accel
        if (np.abs(u) > bound).any() or (np.abs(z) > bound).any():
            raise StreamingNeeded("an implausible acceleration")
        half = SAMPLE_INDEX_MODULUS // 2
        for c in range(len(self._last)):
            sel = corner == c
            if not sel.any():
                continue
            last = self._last[c]
            k, cu, cz = sample[sel], u[sel], z[sel]
            if last is not None:
                k = np.concatenate(([last[0]], k))
                cu, cz = np.concatenate(([last[1]], cu)), np.concatenate(([last[2]], cz))
            step = (np.diff(k) + half) % SAMPLE_INDEX_MODULUS - half
            if (step <= 0).any():
                raise StreamingNeeded("a corner's SampleIndex did not step forward")
            jump = self.limits.max_step
            if (np.abs(np.diff(cu)) > jump).any() or (np.abs(np.diff(cz)) > jump).any():
                raise StreamingNeeded("an implausible step of an acceleration")
            for j, signal in enumerate((cu, cz)):
                self._same[c, j] = _same_in_a_row(signal, int(self._same[c, j]), last is None)
            self._last[c] = (int(k[-1]), float(cu[-1]), float(cz[-1]))


def _same_in_a_row(signal: NDArray[np.float64], carried: int, first: bool) -> int:
    """Of ``signal`` (the last value of the chunk before first, unless ``first``), the
    samples in a row equal to the one before them at its end, with ``carried`` before.
    Raises StreamingNeeded as soon as any such run inside is long enough to be stuck."""
    equal = signal[1:] == signal[:-1]
    if first:
        carried = 0
    n = equal.size
    if not n:
        return carried
    steps = np.arange(n)
    last_change = np.maximum.accumulate(np.where(equal, -1, steps))
    run = np.where(last_change < 0, steps + 1 + carried, steps - last_change)
    if run.max() >= STUCK_SAMPLES - 1:
        raise StreamingNeeded("a signal that may be stuck (CornerState.stuck)")
    return int(run[-1])


def reset_after(node: EstimatorNode) -> dict[int, float]:
    """The node's silence [s] per SuspAccel ID after which a counter sequence restarts."""
    return dict(node._reset_after)


# ---------------------------------------------------------------------- many drives
def replay_one_file(
    path: str,
    config: PipelineConfig,
    streaming: bool = False,
    options: NodeOptions | None = None,
) -> FileResult:
    """One file as its own drive (the unit of work of ``--jobs`` and ``--dask``)."""
    try:
        (result,) = replay_drive([path], _shared(config), streaming=streaming, options=options)
    except (LogFileError, OSError) as err:
        return FileResult(file=str(path), error=str(err))
    except Exception as err:  # a defect, not the file's: still that file's row only
        log.exception("replay of %s failed", path)
        return FileResult(file=str(path), error=f"replay failed: {type(err).__name__}: {err}")
    return result


# A worker replays many files with one configuration: the estimator's derived matrices
# are cached on the configuration object (seconds to build for PCE-ML), so each worker
# keeps the first object it received per configuration, not a new copy per file.
_CONFIGS: dict[str, PipelineConfig] = {}


def _shared(config: PipelineConfig) -> PipelineConfig:
    return _CONFIGS.setdefault(config.fingerprint(), config)


def expand_paths(args: Iterable[str]) -> tuple[list[str], list[str]]:
    """Files and directories as the files to replay, and the files of directories skipped.

    A directory stands for its log files (by suffix, recursively, in sorted order); a file
    named on the command line is replayed whatever its suffix (a wrong one is its error).

    Raises
    ------
    ConfigError
        A path that does not exist (a typo is no drive to replay, and ``nodir/`` has no
        suffix to complain of).
    """
    files: list[str] = []
    skipped: list[str] = []
    for arg in args:
        path = Path(arg)
        if not path.exists():
            raise ConfigError(f"{arg}: no such file or directory")
        if not path.is_dir():
            files.append(arg)
            continue
        for child in sorted(p for p in path.rglob("*") if p.is_file()):
            try:
                log_format(child)
            except LogFileError:
                skipped.append(str(child))
                continue
            files.append(str(child))
    return files, skipped


# ---------------------------------------------------------------------- output
def write_summary(out: IO[str], results: Iterable[FileResult], jsonl: bool) -> int:
    """The rows of every result as CSV (:data:`SUMMARY_COLUMNS`) or JSON lines; row count."""
    rows = [row for result in results for row in result.rows()]
    if jsonl:
        for row in rows:
            out.write(json.dumps(row) + "\n")
    else:
        writer = csv.writer(out)
        writer.writerow(SUMMARY_COLUMNS)
        for row in rows:
            writer.writerow(["" if row[k] is None else row[k] for k in SUMMARY_COLUMNS])
    return len(rows)


def drive_report(results: Sequence[FileResult], title: str) -> DriveReport:
    """The report of one drive over ``results`` (its files, in order)."""
    trace = TraceRecorder()
    counters: dict[str, int] = {}
    for result in results:
        trace.extend(result.trace)
        for key, value in result.counters.items():
            counters[key] = counters.get(key, 0) + value
    last = results[-1]
    summary = []
    # The corners, then the vehicle estimator's total and axle loads (the --summary's rows).
    named = [*zip(CORNERS, last.corners, strict=True)]
    named += [(key, last.body[key]) for key in BODY_ROWS if key in last.body]
    for name, c in named:
        summary.append(
            {
                "corner": name,
                "mass kg": c.mass,
                "+/- kg (1 sigma)": c.mass_std,
                "damping N*s/m": None if c.damping is None else round(c.damping),
                "status": "-" if c.status is None else c.status.name,
                "at s": c.sample_time_s,
                "first CONVERGED s": c.first_converged_s,
            }
        )
    frames = sum(r.frames for r in results)
    about = (
        f"{len(results)} file{'s' if len(results) > 1 else ''}, {frames} frames, "
        f"{last.sample_time_s:.1f} s of sample time ({last.engine} path); the mass is each "
        "corner's (the total's, an axle's) last CONVERGED estimate (else its last one)"
    )
    notes = [about]
    notes += [f"{r.file}: error: {r.error}" for r in results if r.error]
    if trace.changes_dropped:
        notes.append(f"{trace.changes_dropped} status changes beyond the report's bound not drawn")
    return DriveReport(title, list(trace.traces.values()), counters, summary, notes=notes)


def write_reports(results: Sequence[FileResult], path: str | Path, per_file: bool) -> list[Path]:
    """``--report``: one HTML report of the drive at ``path``, or with ``per_file`` one per
    file in the directory ``path`` with an ``index.html``; the files written."""
    out = Path(path)
    if not per_file:
        title = "can-mass drive report: " + ", ".join(Path(r.file).name for r in results)
        out.write_text(render_report(drive_report(results, title)), encoding="utf-8")
        return [out]
    out.mkdir(parents=True, exist_ok=True)
    written, entries = [], []
    for i, result in enumerate(results):
        page = out / f"{i + 1:04d}-{Path(result.file).name}.html"
        report = drive_report([result], f"can-mass drive report: {result.file}")
        page.write_text(render_report(report), encoding="utf-8")
        written.append(page)
        masses = ", ".join(f"{r['corner']} {_text(r['mass kg'])}" for r in report.summary)
        about = f"error: {result.error}" if result.error else f"{masses} kg"
        entries.append((page.name, result.file, about))
    index = out / "index.html"
    index.write_text(index_html("can-mass drive reports", entries), encoding="utf-8")
    return [*written, index]


def _text(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


class CsvSink:
    """Writes every MassEst frame of each published batch as a row of :data:`CSV_HEADER`.

    The values are decoded from the frame itself, so the file holds exactly what was
    (or would have been) on the wire.
    """

    def __init__(self, out: IO[str]) -> None:
        self._writer = csv.writer(out)
        self._writer.writerow(CSV_HEADER)
        self.rows = 0

    def __call__(self, pub: Published) -> None:
        for frame in pub.frames:
            if frame.arbitration_id in MASS_EST_IDS:
                values = decode_reference(frame.arbitration_id, frame.data)
                corner = MASS_EST_IDS.index(frame.arbitration_id)
                self._writer.writerow(csv_row(pub.batch.time_s, corner, values))
                self.rows += 1


__all__ = [
    "SUMMARY_COLUMNS",
    "CornerResult",
    "CsvSink",
    "FileResult",
    "Outputs",
    "drive_report",
    "expand_paths",
    "replay_drive",
    "replay_one_file",
    "write_reports",
    "write_summary",
]
