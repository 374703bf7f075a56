"""Drive reports without a browser: the recorder's memory is bounded and keeps every
status change, and the HTML holds one point per value recorded, with nothing external."""

from __future__ import annotations

import re

from can_mass.core.estimates import CornerEstimate, EstimateBatch, vehicle_estimate
from can_mass.services.report import (
    STATUS_COLOURS,
    TOTAL,
    DriveReport,
    Trace,
    TraceRecorder,
    render_report,
)
from can_mass.wire.dbc import EstStatus


def _batch(n: int, status: EstStatus, mass: float | None = 800.0) -> EstimateBatch:
    corners = tuple(
        CornerEstimate(c, status, None if mass is None else mass + c, 3500.0, 5.0) for c in range(4)
    )
    return EstimateBatch(n * 0.1, n * 20, corners, vehicle_estimate(corners))


def test_the_recorder_is_bounded_however_long_the_drive_and_keeps_each_status_change():
    recorder = TraceRecorder(max_points=100)
    for n in range(36_000):  # an hour of batches; a 0.1 s FAULT every 1000 s
        recorder(_batch(n, EstStatus.FAULT if n % 10_000 == 5_000 else EstStatus.CONVERGED))
    for name, trace in recorder.traces.items():
        fault = "DEGRADED" if name == TOTAL else "FAULT"  # a vehicle with a corner at fault
        assert 100 <= len(trace.times) < 200
        assert trace.times == sorted(trace.times) and trace.end_s == 3599.9
        assert [s for _, s in trace.changes] == ["CONVERGED", *[fault, "CONVERGED"] * 4]
        assert (500.0, fault) in [(round(t, 1), s) for t, s in trace.changes]
    assert recorder.traces[TOTAL].values[0] == 4 * 800.0 + 6


def test_a_report_draws_every_value_recorded_and_needs_no_other_file():
    recorder = TraceRecorder()
    for n in range(50):
        recorder(
            _batch(n, EstStatus.INIT if n < 10 else EstStatus.CONVERGING, None if n < 5 else 900.0)
        )
    later = TraceRecorder()
    for n in range(50, 80):
        later(_batch(n, EstStatus.CONVERGED, 880.0))
    recorder.extend(later)
    traces = list(recorder.traces.values())
    page = render_report(DriveReport("a drive", traces, {"crc_error": 3, "ok": 9}, [{"a": 1}]))
    polylines = re.findall(r'<polyline class="line" points="([^"]*)"', page)
    # 80 batches: 5 without a value, 5 more INIT (the prior's centre, no estimate) not drawn
    assert [len(p.split()) for p in polylines] == [70] * 5
    assert "<script" not in page and "src=" not in page and "<link" not in page
    assert page.count(f'fill="{STATUS_COLOURS["CONVERGED"]}"') >= 5
    assert '<td class="nz">3</td>' in page and '<td class="">9</td>' in page
    assert [s for _, s in traces[0].changes] == ["INIT", "CONVERGING", "CONVERGED"]


def test_a_trace_of_given_points_is_thinned_and_keeps_its_status_changes():
    times = [n * 0.1 for n in range(2000)]
    statuses = ["INIT"] * 80 + ["CONVERGED"] * 1919 + ["FAULT"]
    trace = Trace.from_points("FL", times, [800.0] * 2000, [5.0] * 2000, statuses, max_points=500)
    assert len(trace.times) == 500 and trace.end_s == times[-1]
    assert trace.changes == [(0.0, "INIT"), (times[80], "CONVERGED"), (times[-1], "FAULT")]
