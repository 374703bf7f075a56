"""Drive reports: one self-contained HTML file per drive, its figures inline SVG.

A report shows the convergence of every output (each corner's mass and the vehicle's
total, each with its 2-sigma band), the statuses over time, the fault counters and the
summary table. The SVG is written here, with no JavaScript and no external file, so the
report reads the same offline, archived, or attached to a mail.

:class:`TraceRecorder` keeps what a report draws from a stream of
:class:`~can_mass.core.estimates.EstimateBatch` (``can-mass replay`` records one per file
as it judges it) in bounded memory: at most ``2 x max_points`` points per output however
long the drive (every other point is dropped and the stride doubled when full), and every
status change up to ``max_changes`` (a short FAULT is never thinned away).
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from can_mass.core.estimates import EstimateBatch
from can_mass.wire.dbc import CORNERS

#: The colour of each status, the same in a report and on the live page (services/web.py).
STATUS_COLOURS: dict[str, str] = {
    "INIT": "#9aa5b1",
    "CONVERGING": "#e0a526",
    "CONVERGED": "#2e9e5b",
    "HOLD": "#3b7dd8",
    "DEGRADED": "#e06a1b",
    "FAULT": "#c0392b",
}
#: The statuses whose values are estimates, drawn as the line and band (here and on the
#: live page): not INIT (the prior's centre, nothing learnt), DEGRADED (stale, or at the
#: prior's edge) or FAULT; the status strip under each figure shows every status.
DRAWN_STATUSES = frozenset({"CONVERGING", "CONVERGED", "HOLD"})
#: The name of the vehicle's total in a report.
TOTAL = "total"


@dataclass
class Trace:
    """One output over a drive: sample times [s], values and 1-sigmas (None: not
    available), and its status changes as (time [s], status name)."""

    name: str
    unit: str = "kg"
    times: list[float] = field(default_factory=list)
    values: list[float | None] = field(default_factory=list)
    stds: list[float | None] = field(default_factory=list)
    changes: list[tuple[float, str]] = field(default_factory=list)
    end_s: float = 0.0

    @classmethod
    def from_points(
        cls,
        name: str,
        times: Sequence[float],
        values: Sequence[float | None],
        stds: Sequence[float | None],
        statuses: Sequence[str],
        max_points: int = 800,
    ) -> Trace:
        """A trace of every point given (thinned to at most ``max_points``), its status
        changes all kept."""
        stride = max(1, math.ceil(len(times) / max_points))
        changes = [
            (t, st) for i, (t, st) in enumerate(zip(times, statuses, strict=True))
            if i == 0 or st != statuses[i - 1]
        ]  # fmt: skip
        return cls(
            name,
            times=list(times[::stride]),
            values=list(values[::stride]),
            stds=list(stds[::stride]),
            changes=changes,
            end_s=times[-1] if times else 0.0,
        )


class TraceRecorder:
    """The traces of a drive's outputs from its batches, in bounded memory (module docstring)."""

    def __init__(self, max_points: int = 400, max_changes: int = 2000) -> None:
        self.max_points = max_points
        self.max_changes = max_changes
        self.traces = {name: Trace(name) for name in (*CORNERS, TOTAL)}
        self._stride = 1
        self._seen = 0
        self.changes_dropped = 0

    def __call__(self, batch: EstimateBatch) -> None:
        keep = self._seen % self._stride == 0
        self._seen += 1
        outputs = [
            (CORNERS[ce.corner], ce.mass, ce.mass_std, ce.status.name) for ce in batch.corners
        ]
        v = batch.vehicle
        outputs.append((TOTAL, v.total_mass, v.total_std, v.status.name))
        for name, value, std, status in outputs:
            trace = self.traces[name]
            trace.end_s = batch.time_s
            if not trace.changes or trace.changes[-1][1] != status:
                if len(trace.changes) < self.max_changes:
                    trace.changes.append((batch.time_s, status))
                else:
                    self.changes_dropped += 1
            if keep:
                trace.times.append(batch.time_s)
                trace.values.append(value)
                trace.stds.append(std)
        if keep and len(self.traces[TOTAL].times) >= 2 * self.max_points:
            for trace in self.traces.values():
                del trace.times[1::2], trace.values[1::2], trace.stds[1::2]
            self._stride *= 2

    def extend(self, other: TraceRecorder) -> None:
        """Append the traces of the drive's next file (its sample time goes on)."""
        for name, trace in other.traces.items():
            mine = self.traces[name]
            mine.times += trace.times
            mine.values += trace.values
            mine.stds += trace.stds
            mine.changes += [
                c for c in trace.changes if not mine.changes or c[1] != mine.changes[-1][1]
            ]
            mine.end_s = max(mine.end_s, trace.end_s)
        self.changes_dropped += other.changes_dropped


@dataclass
class DriveReport:
    """What one report shows. ``summary``: rows of equal keys (the summary table);
    ``truths``: the true value of an output where it is known (the demo's simulator)."""

    title: str
    traces: Sequence[Trace]
    counters: dict[str, int]
    summary: list[dict[str, Any]]
    truths: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------- SVG
# Sizes in px, near those the figures are shown at (a convergence figure takes half the
# page's width, the statuses all of it), so that their text reads at its own size.
_W, _H, _L, _R, _T, _B = 560, 210, 52, 12, 10, 34
_W_WIDE = 1120


def _nice_step(span: float, ticks: int = 5) -> float:
    raw = span / ticks
    mag = 10.0 ** math.floor(math.log10(raw))
    f = raw / mag
    return (1 if f < 1.5 else 2 if f < 3 else 5 if f < 7 else 10) * mag


def _ticks(lo: float, hi: float, ticks: int = 5) -> list[float]:
    step = _nice_step(hi - lo, ticks)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step) + 1)]


def _fmt_tick(v: float, step: float) -> str:
    return f"{v:.{max(0, -math.floor(math.log10(step)))}f}" if step < 1 else f"{v:.0f}"


def convergence_svg(trace: Trace, truth: float | None = None) -> str:
    """One output against sample time: the value, its 2-sigma band, the truth if known,
    and a strip of its statuses under the axis."""
    statuses = _statuses_at(trace)
    pts = [
        (t, v, s or 0.0)
        for t, v, s, st in zip(trace.times, trace.values, trace.stds, statuses, strict=True)
        if v is not None and st in DRAWN_STATUSES
    ]
    title = html.escape(f"{trace.name} [{trace.unit}]")
    if not pts:
        return f'<p class="none">{title}: no estimate published</p>'
    t0, t1 = trace.times[0], max(trace.end_s, trace.times[-1], trace.times[0] + 1.0)
    # The axis spans the values (and the truth), not the band: the band of the first
    # estimates spans the whole prior and would flatten the convergence; it is clipped.
    lo = min(v for _, v, _ in pts)
    hi = max(v for _, v, _ in pts)
    if truth is not None:
        lo, hi = min(lo, truth), max(hi, truth)
    span = max(hi - lo, 1.0, abs(hi) * 0.01)
    mid = (hi + lo) / 2
    lo, hi = mid - span * 0.6, mid + span * 0.6

    def x(t: float) -> float:
        return _L + (t - t0) / (t1 - t0) * (_W - _L - _R)

    def y(v: float) -> float:
        return _T + (hi - v) / (hi - lo) * (_H - _T - _B)

    out = [_svg_open(_H, title)]
    ys = _ticks(lo, hi)
    ystep = ys[1] - ys[0] if len(ys) > 1 else 1.0
    for v in ys:
        out.append(f'<line class="grid" x1="{_L}" x2="{_W - _R}" y1="{y(v):.1f}" y2="{y(v):.1f}"/>')
        out.append(
            f'<text class="ax" x="{_L - 6}" y="{y(v) + 3:.1f}" text-anchor="end">'
            f"{_fmt_tick(v, ystep)}</text>"
        )
    out.append(_time_axis(t0, t1, x, _H - 4))
    clip = "clip-" + "".join(ch if ch.isalnum() else "-" for ch in trace.name)
    out.append(
        f'<clipPath id="{clip}"><rect x="{_L}" y="{_T}" width="{_W - _L - _R}" '
        f'height="{_H - _T - _B}"/></clipPath><g clip-path="url(#{clip})">{_band(pts, x, y)}</g>'
    )
    if truth is not None:
        out.append(
            f'<line class="truth" x1="{_L}" x2="{_W - _R}" y1="{y(truth):.1f}" '
            f'y2="{y(truth):.1f}"><title>true {truth:g} {html.escape(trace.unit)}</title></line>'
        )
    line = " ".join(f"{x(t):.1f},{y(v):.1f}" for t, v, _ in pts)
    out.append(f'<polyline class="line" points="{line}"/>')
    out.append(_strip(trace, x, _H - _B + 6, 7, t1))
    out.append("</svg>")
    return "".join(out)


def _statuses_at(trace: Trace) -> list[str | None]:
    """The status at each of ``trace.times``, from its changes."""
    out: list[str | None] = []
    changes, j, status = trace.changes, 0, None
    for t in trace.times:
        while j < len(changes) and changes[j][0] <= t:
            status = changes[j][1]
            j += 1
        out.append(status)
    return out


def _svg_open(height: float, label: str, width: float = _W) -> str:
    return (
        f'<svg class="fig" viewBox="0 0 {width} {height}" role="img" aria-label="{label}" '
        'xmlns="http://www.w3.org/2000/svg">'
    )


def _time_axis(t0: float, t1: float, x: Any, y: float) -> str:
    return "".join(
        f'<text class="ax" x="{x(t):.1f}" y="{y}" text-anchor="middle">{t:.0f} s</text>'
        for t in _ticks(t0, t1, 6)
    )


def _band(pts: list[tuple[float, float, float]], x: Any, y: Any) -> str:
    upper = [f"{x(t):.1f},{y(v + 2 * s):.1f}" for t, v, s in pts]
    lower = [f"{x(t):.1f},{y(v - 2 * s):.1f}" for t, v, s in reversed(pts)]
    return f'<polygon class="band" points="{" ".join(upper + lower)}"/>'


def _strip(trace: Trace, x: Any, top: float, height: float, t1: float) -> str:
    """The statuses of ``trace`` as coloured rectangles from each change to the next."""
    out = []
    ends = [t for t, _ in trace.changes[1:]] + [t1]
    for (start, status), end in zip(trace.changes, ends, strict=True):
        colour = STATUS_COLOURS.get(status, "#ccc")
        out.append(
            f'<rect x="{x(start):.1f}" y="{top:.1f}" width="{max(x(end) - x(start), 0.5):.1f}" '
            f'height="{height}" fill="{colour}"><title>{status} from {start:.1f} s</title></rect>'
        )
    return "".join(out)


def statuses_svg(traces: Sequence[Trace]) -> str:
    """The statuses of every output over time, one row each."""
    row, top = 22, 8
    height = top + row * len(traces) + 26
    t0 = min((tr.changes[0][0] for tr in traces if tr.changes), default=0.0)
    t1 = max((tr.end_s for tr in traces), default=1.0)
    t1 = max(t1, t0 + 1.0)

    def x(t: float) -> float:
        return _L + (t - t0) / (t1 - t0) * (_W_WIDE - _L - _R)

    out = [_svg_open(height, "statuses", _W_WIDE)]
    for i, tr in enumerate(traces):
        y = top + i * row
        out.append(
            f'<text class="lab" x="{_L - 8}" y="{y + 14}" text-anchor="end">'
            f"{html.escape(tr.name)}</text>"
        )
        out.append(_strip(tr, x, y + 3, row - 6, t1))
    out.append(_time_axis(t0, t1, x, height - 6))
    out.append("</svg>")
    return "".join(out)


# ---------------------------------------------------------------------- HTML
_CSS = """
body{margin:0;background:#f4f6f8;color:#1d2733;font:14px/1.45 system-ui,-apple-system,"Segoe UI",
Roboto,sans-serif}header{background:#17212c;color:#e8eef5;padding:14px 24px}h1{margin:0;
font-size:19px;font-weight:600}header p{margin:4px 0 0;color:#b8c6d4;font-size:13px}main{max-width:
1180px;margin:0 auto;padding:16px 24px;display:grid;gap:16px}section{background:#fff;border:1px
solid #dde3ea;border-radius:8px;padding:12px 16px}h2{margin:0 0 8px;font-size:13px;
text-transform:uppercase;letter-spacing:.06em;color:#6b7785}.grid2{display:grid;
grid-template-columns:1fr 1fr;gap:8px 20px}h3{margin:6px 0 0;font-size:14px}svg.fig{display:block;
width:100%;height:auto}.grid{stroke:#edf0f4}.ax,.lab{fill:#6b7785;font:11px system-ui,sans-serif}
.lab{font-size:13px;fill:#1d2733}.band{fill:#1f5fa8;fill-opacity:.16}.line{fill:none;
stroke:#1f5fa8;stroke-width:1.5;stroke-linejoin:round}.truth{stroke:#1d2733;stroke-dasharray:5 4;
stroke-width:1.2}table{border-collapse:collapse;width:100%;font-variant-numeric:tabular-nums}
th,td{padding:4px 8px;border-bottom:1px solid #eef1f4;text-align:right}th{color:#6b7785;
font-weight:600;font-size:12px}td:first-child,th:first-child{text-align:left}.nz{color:#b9770e;
font-weight:600}.none{color:#6b7785;font-style:italic}.key span{display:inline-block;margin-right:
14px;font-size:12px}.key i{display:inline-block;width:12px;height:12px;border-radius:2px;
margin-right:5px;vertical-align:-2px}footer{color:#6b7785;font-size:12px;text-align:center;
padding:0 24px 18px}@media(max-width:800px){.grid2{grid-template-columns:1fr}}
"""


def _table(rows: Sequence[dict[str, Any]]) -> str:
    if not rows:
        return '<p class="none">no rows</p>'
    head = "".join(f"<th>{html.escape(str(k))}</th>" for k in rows[0])
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in row.values()) + "</tr>"
        for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.1f}"
    return str(value)


#: Counters that count good work, not faults: never highlighted (here and on the live page).
NOT_FAULTS = frozenset({"ok", "samples", "commands", "RxFrames"})


def _counters(counters: dict[str, int]) -> str:
    if not counters:
        return '<p class="none">no counters</p>'
    cells = "".join(
        f"<tr><td>{html.escape(k)}</td>"
        f'<td class="{"nz" if v and k not in NOT_FAULTS else ""}">{v}</td></tr>'
        for k, v in counters.items()
    )
    return f"<table>{cells}</table>"


def _key() -> str:
    return (
        '<p class="key">'
        + "".join(
            f'<span><i style="background:{c}"></i>{s}</span>' for s, c in STATUS_COLOURS.items()
        )
        + "</p>"
    )


def render_report(report: DriveReport) -> str:
    """The report as one HTML document (no script, no external file)."""
    figures = "".join(
        f"<div><h3>{html.escape(tr.name)}</h3>"
        f"{convergence_svg(tr, report.truths.get(tr.name))}</div>"
        for tr in report.traces
    )
    notes = "".join(f"<p>{html.escape(n)}</p>" for n in report.notes)
    half = (len(report.counters) + 1) // 2
    items = list(report.counters.items())
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(report.title)}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{html.escape(report.title)}</h1>{notes}</header><main>"
        f"<section><h2>Summary</h2>{_table(report.summary)}</section>"
        "<section><h2>Convergence: the estimate, its 2-sigma band, the true value dashed</h2>"
        f'<div class="grid2">{figures}</div></section>'
        f"<section><h2>Statuses over time</h2>{_key()}{statuses_svg(report.traces)}</section>"
        '<section><h2>Frame and fault counters (highlighted: faults seen)</h2><div class="grid2">'
        f"{_counters(dict(items[:half]))}{_counters(dict(items[half:]))}</div></section>"
        "</main><footer>can-mass drive report. Times are the estimator's sample time.</footer>"
        "</body></html>"
    )


def index_html(title: str, entries: Iterable[tuple[str, str, str]]) -> str:
    """An index of per-file reports: (link, file, one line about it) each."""
    rows = "".join(
        f'<tr><td><a href="{html.escape(link)}">{html.escape(name)}</a></td>'
        f"<td>{html.escape(about)}</td></tr>"
        for link, name, about in entries
    )
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{html.escape(title)}</h1></header><main><section>"
        f"<table><tr><th>file</th><th>result</th></tr>{rows}</table></section></main></body></html>"
    )


__all__ = [
    "DRAWN_STATUSES",
    "NOT_FAULTS",
    "STATUS_COLOURS",
    "TOTAL",
    "DriveReport",
    "Trace",
    "TraceRecorder",
    "convergence_svg",
    "index_html",
    "render_report",
    "statuses_svg",
]
