"""The gateway: decode the estimate, damper and diagnostic frames, as a gateway ECU would.

Every frame is checked like any receiver checks it (E2E CRC and counter, length,
range); only accepted frames are taken in. A value outside the DBC's physical limits
(SprungMass 0..6500 kg since ICD v1.3, 4000 in v1.2: the CRC-8 lets one random frame in 256
through)
is refused, and the view says which signal and which limits (:attr:`GatewayView.refusal`).
The vehicle estimator's centre of gravity, axle loads and inertias (ICD v1.3: VehicleCg,
AxleLoad, VehicleInertia) are decoded beside the corners' frames. The J1939 weight messages
(VW, CVW; from one source address) are decoded too, through
cantools from ``dbc/j1939_weight.dbc``.

**Trust (ICD v1.3, issue 21).** E2E catches damage, not a forger: of 14 000 random
valid-CRC frames main showed 2 996. So the view refuses, and counts, a CONVERGED frame
whose MassStd / SprungMass (TotalMassStd / TotalMass) is above the converged bound the
ICD gives (:data:`CONVERGED_MAX_STD`, 6 % since ICD v1.4: the fit's 2 % and an uncalibrated
profile's model tolerance; ``--converged-max-std`` for a profile with wider tolerances).
Given the signing key (``--verify-key-file``) it holds each
cycle's MassEst and VehicleMass frames until the cycle's EstimateAuth arrives and takes
them in only when its MAC is right (else "forged", or "stale" for a replay, counted);
without a key it shows every estimate as "unauthenticated".
:class:`GatewayView` keeps the latest values and each corner's history (a live table,
the demo's plot); :class:`RecordWriter` writes each accepted frame as one JSON object or
as CSV rows with the same columns as ``can-mass replay --out``. Both are listeners
(:class:`can.Listener`) of the receive loop.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass, field
from typing import IO, Any

import can

from can_mass.wire.bus import CanFilter, exact_filters
from can_mass.wire.codec import FrameChecker, FrameClass, readable_values
from can_mass.wire.dbc import (
    AXLE_LOAD_ID,
    BODY_MESSAGE_IDS,
    CORNERS,
    DAMPER_EST_ID,
    DIAG_PAGES,
    ESTIMATE_AUTH_ID,
    MASS_EST_IDS,
    MASS_EST_NAMES,
    MESSAGE_IDS,
    VEHICLE_CG_ID,
    VEHICLE_MASS_ID,
    EstStatus,
    cycle_time_s,
    load_database,
    not_available_raw,
)
from can_mass.wire.j1939 import (
    AXLE_NAMES,
    DEFAULT_SOURCE_ADDRESS,
    FRONT_AXLE,
    Indicator,
    J1939Decoder,
    J1939Record,
    weight_filters,
)
from can_mass.wire.secoc import EstimateVerifier

#: Statuses whose values are learned ones (not INIT, DEGRADED or FAULT).
_FRESH_STATUSES = frozenset({EstStatus.CONVERGING, EstStatus.CONVERGED, EstStatus.HOLD})
CSV_HEADER = ("time_s", "corner", "mass_kg", "damping_Nspm", "mass_std_kg", "status")
_MASS_EST_CYCLE = cycle_time_s(MASS_EST_NAMES[0])
assert _MASS_EST_CYCLE is not None  # MassEst_* are cyclic in ICD v1
#: Estimate frames are sent once per MassEst cycle (100 ms) of sample time.
ESTIMATE_PERIOD_S: float = _MASS_EST_CYCLE
#: The largest 1-sigma / mass of a CONVERGED estimate (docs/icd.md, "What EstStatus
#: means"): the fit's own 2 % with, since ICD v1.4, the profile's model tolerance added in
#: quadrature (5.1 % for an uncalibrated default profile: 5.5 % in all; issue 20).
CONVERGED_MAX_STD = 0.06
#: What a std and a mass may be off by on the wire [kg] (0.1 kg steps, rounded).
_WIRE_SLACK_KG = 0.1
#: The frames an EstimateAuth signs, and the mass and std signals of each that a CONVERGED
#: status must agree with (None: the frame's values are no mass, nothing to contradict).
_SIGNED: dict[int, tuple[str | None, str | None]] = {
    **dict.fromkeys(MASS_EST_IDS, ("SprungMass", "MassStd")),
    VEHICLE_MASS_ID: ("TotalMass", "TotalMassStd"),
    VEHICLE_CG_ID: (None, None),
    AXLE_LOAD_ID: (None, None),
}


def estimate_message_ids() -> tuple[int, ...]:
    """Every message the DBC says the estimator sends (MASS_EST), in the DBC's order.

    Read from the DBC, not listed here: a message added to the ICD (the vehicle's CG, its
    axle loads) is then decoded, checked and shown (``--format json``, ``--web``) as it is.
    """
    return tuple(m.frame_id for m in load_database().messages if "MASS_EST" in m.senders)


def status_name(value: Any) -> str:
    try:
        return EstStatus(int(value)).name
    except (TypeError, ValueError):
        return str(value)


def format_value(value: Any, fmt: str) -> str:
    """A value for a table, "n/a" when it is not available."""
    return "n/a" if value is None else format(float(value), fmt)


def csv_row(time_s: float, corner: int, values: dict[str, Any]) -> list[str]:
    """One row of :data:`CSV_HEADER` from decoded MassEst values (empty = not available)."""

    def fmt(v: Any, digits: int) -> str:
        return "" if v is None else f"{float(v):.{digits}f}"

    return [
        f"{time_s:.3f}",
        CORNERS[corner],
        fmt(values.get("SprungMass"), 1),
        fmt(values.get("Damping"), 0),
        fmt(values.get("MassStd"), 1),
        status_name(values.get("EstStatus")),
    ]


@dataclass
class CornerTrace:
    """What the gateway received of one corner's MassEst, in sample time."""

    times: list[float] = field(default_factory=list)
    mass: list[float | None] = field(default_factory=list)
    damping: list[float | None] = field(default_factory=list)
    std: list[float | None] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    frames: int = 0


class GatewayView(can.Listener):
    """The latest decoded estimate and diagnostic values, and each corner's history.

    The n-th MassEst frame of a corner is taken to describe sample time ``n x 0.1 s``
    (frames lost on the way, which the counter reveals, count too): the frames carry no
    time, and the gateway's own clock would run at the simulator's speed-up.

    Parameters
    ----------
    j1939_source_address : int or None
        Decode the J1939 weight messages from this source address (None: from any).
    keep_history : bool
        Keep every estimate in :attr:`traces` (the demo's plot). A gateway that runs for
        good passes False: the history grew its memory by 19 MB/h (tools/soak.py).
    verifier : EstimateVerifier, optional
        Check each estimate cycle's EstimateAuth (``--verify-key-file``); None: every
        estimate is shown, as unauthenticated.
    converged_max_std : float
        The largest MassStd / SprungMass a CONVERGED frame may carry.
    """

    def __init__(
        self,
        j1939_source_address: int | None = DEFAULT_SOURCE_ADDRESS,
        keep_history: bool = True,
        verifier: EstimateVerifier | None = None,
        converged_max_std: float = CONVERGED_MAX_STD,
    ) -> None:
        self.keep_history = keep_history
        self.verifier = verifier
        self.converged_max_std = converged_max_std
        # Every message the estimator sends (EstimateAuth among them), from the DBC.
        self.checker = FrameChecker(ids=estimate_message_ids())
        #: Estimate frames refused, by why: "contradiction" (CONVERGED with a std above
        #: the bound), "forged" (a wrong MAC), "stale" (a replayed cycle), "unsigned" (no
        #: EstimateAuth for them, with a key).
        self.refused = dict.fromkeys(("contradiction", "forged", "stale", "unsigned"), 0)
        #: Why the latest estimate frame was refused as untrustworthy (None before one).
        self.distrust: str | None = None
        #: Cycles whose EstimateAuth was right.
        self.authenticated_cycles = 0
        #: Frames held until their cycle's EstimateAuth: (frame, check result).
        self._pending: list[tuple[can.Message, Any]] = []
        #: Frames taken in at an EstimateAuth, for :meth:`take_released` (RecordWriter).
        self._released: list[tuple[can.Message, str, dict[str, Any], float | None]] = []
        #: Decodes the J1939 weights from that source address (None: from any).
        self.j1939 = J1939Decoder(j1939_source_address)
        #: The latest J1939 weights: "front", "rear" (VW), "powered", "gross" (CVW).
        self.weights: dict[str, float | str | None] = {}
        self._corner_of = {fid: i for i, fid in enumerate(MASS_EST_IDS)}
        self.corners: list[dict[str, Any] | None] = [None] * len(CORNERS)
        #: The latest DamperEst of each corner (ICD v1.1; None before one arrives).
        self.dampers: list[dict[str, Any] | None] = [None] * len(CORNERS)
        self.vehicle: dict[str, Any] | None = None
        #: The latest VehicleCg, AxleLoad and VehicleInertia by message name (ICD v1.3: only
        #: the vehicle estimator sends them; empty before one arrives).
        self.body: dict[str, dict[str, Any]] = {}
        self._body_ids = {fid: name for name, fid in BODY_MESSAGE_IDS.items()}
        #: The latest VehicleMass and body frames with a learned value, by message name.
        self.fresh: dict[str, dict[str, Any]] = {}
        self.diag: dict[str, int] = {}
        self.traces = [CornerTrace() for _ in CORNERS]
        #: The VehicleMass history if kept (mass: TotalMass, std: TotalMassStd), at the
        #: sample time of the corner furthest on.
        self.vehicle_trace = CornerTrace()
        #: Why the latest frame outside the DBC's limits was refused (None before one).
        self.refusal: str | None = None

    def on_message_received(self, msg: can.Message) -> None:
        self.receive(msg)

    @property
    def sample_time_s(self) -> float:
        """Sample time [s] of the newest estimate frame of the corner furthest on."""
        return max((tr.frames for tr in self.traces), default=0) * ESTIMATE_PERIOD_S

    def can_filters(self) -> list[CanFilter]:
        """python-can filters for exactly the frames the gateway decodes."""
        filters = exact_filters(self.checker.frame_ids)
        if self.j1939.source_address is not None:
            filters += weight_filters(self.j1939.source_address)
        return filters

    def receive(self, msg: can.Message) -> tuple[str, dict[str, Any], float | None] | None:
        """Check and take in one frame; returns (message, values, sample time) if accepted.

        Values are the decoded ones (None: not available), J1939 indicators as ``None``
        (not available) or ``"ERROR"``, the axle location as its name.
        """
        if msg.is_extended_id:
            rec = self.j1939.decode(msg)
            return None if rec is None else (rec.name, self._take_j1939(rec), None)
        res = self.checker.check(msg)
        if res.values is None or res.name is None:
            if res.frame_class == FrameClass.OUT_OF_RANGE and res.name is not None:
                self.refusal = out_of_range_reason(res.name, msg.data)
            return None
        if res.frame_id in _SIGNED:
            if self._contradicts(res.name, res.values):
                return None
            if self.verifier is not None:
                if any(m.arbitration_id == res.frame_id for m, _ in self._pending):
                    self._refuse("unsigned", len(self._pending), "no EstimateAuth for a cycle")
                    self._pending = []
                self._pending.append((msg, res))
                return None
        elif res.frame_id == ESTIMATE_AUTH_ID:
            self._authenticate(res.values)
            return res.name, dict(res.values), None
        return self._take(res)

    def _take(self, res: Any) -> tuple[str, dict[str, Any], float | None]:
        """Take in one accepted frame (an estimate: authenticated, or no key is given)."""
        values = dict(res.values)
        corner = self._corner_of.get(res.frame_id)
        t = None
        if corner is not None:
            t = self._take_estimate(corner, values, res.lost)
        elif res.frame_id == VEHICLE_MASS_ID:
            self._take_vehicle(values)
        elif res.frame_id in self._body_ids:
            self.body[self._body_ids[res.frame_id]] = values
            self._keep_fresh(self._body_ids[res.frame_id], values)
        elif res.frame_id == DAMPER_EST_ID:
            self.dampers[int(values["Corner"])] = values
        else:
            page = int(values.get("DiagPage", -1))
            if 0 <= page < len(DIAG_PAGES):
                for name in DIAG_PAGES[page]:
                    if values.get(name) is not None:
                        self.diag[name] = int(values[name])
        return res.name, values, t

    def _contradicts(self, name: str, values: dict[str, Any]) -> bool:
        """A CONVERGED frame whose std is above the converged bound: refused, counted."""
        mass_signal, std_signal = _SIGNED[MESSAGE_IDS[name]]
        if mass_signal is None or std_signal is None:
            return False
        mass, std = values.get(mass_signal), values.get(std_signal)
        if values.get("EstStatus") != EstStatus.CONVERGED or mass is None or std is None:
            return False
        if std <= self.converged_max_std * mass + _WIRE_SLACK_KG:
            return False
        self._refuse(
            "contradiction",
            1,
            f"{name}: CONVERGED with {std_signal} {std:.1f} kg = {100 * std / max(mass, 0.1):.1f} "
            f"% of {mass_signal} {mass:.1f} kg, above the {100 * self.converged_max_std:g} % "
            "the ICD gives",
        )
        return True

    def _authenticate(self, values: dict[str, Any]) -> None:
        """An EstimateAuth: the held cycle is taken in when its MAC is right."""
        pending, self._pending = self._pending, []
        if self.verifier is None:
            return
        frames = [(m.arbitration_id, bytes(m.data)) for m, _ in pending]
        why = self.verifier.verify(frames, int(values["FreshnessTrunc"]), int(values["Mac"]))
        if why is not None:
            self._refuse(why, max(len(pending), 1), f"EstimateAuth {why}: cycle not shown")
            return
        self.authenticated_cycles += 1
        for msg, res in pending:
            self._released.append((msg, *self._take(res)))

    def _refuse(self, why: str, frames: int, reason: str) -> None:
        self.refused[why] += frames
        self.distrust = reason

    def take_released(self) -> list[tuple[can.Message, str, dict[str, Any], float | None]]:
        """The estimate frames an EstimateAuth let in since the last call."""
        out, self._released = self._released, []
        return out

    def _take_estimate(self, corner: int, values: dict[str, Any], lost: int) -> float:
        """One corner's MassEst: its sample time [s], and its history if kept."""
        trace = self.traces[corner]
        trace.frames += 1 + lost
        t = (trace.frames - 1) * ESTIMATE_PERIOD_S
        self.corners[corner] = values
        if self.keep_history:
            _append(trace, t, values, "SprungMass", "MassStd")
            trace.damping.append(values.get("Damping"))
        return t

    def _take_vehicle(self, values: dict[str, Any]) -> None:
        self.vehicle = values
        self._keep_fresh("VehicleMass", values)
        if self.keep_history:
            _append(self.vehicle_trace, self.sample_time_s, values, "TotalMass", "TotalMassStd")

    def _keep_fresh(self, name: str, values: dict[str, Any]) -> None:
        """The latest frame of ``name`` with a learned value (CONVERGING, CONVERGED, HOLD):
        what a closing report shows once the sensors have gone silent (the body FAULT)."""
        if values.get("EstStatus") in _FRESH_STATUSES:
            self.fresh[name] = values

    def _render_body(self) -> list[str]:
        """The lines of the vehicle estimator's CG, axle loads and inertias (ICD v1.3)."""
        num = format_value
        lines = []
        axles = self.body.get("AxleLoad")
        if axles is not None:
            for axle in ("Front", "Rear"):
                lines.append(
                    f"{axle.lower():<7}{num(axles.get(f'{axle}AxleLoad'), '.0f'):>10}"
                    f"{num(axles.get(f'{axle}AxleLoadStd'), '.0f'):>9}{'':>30}  "
                    f"{status_name(axles.get('EstStatus'))} (axle load)"
                )
        cg = self.body.get("VehicleCg")
        if cg is not None:
            lines.append(
                f"CG: {num(cg.get('CgFromFront'), '.3f')} +/- "
                f"{num(cg.get('CgFromFrontStd'), '.3f')} m behind the front axle, "
                f"{num(cg.get('CgLateral'), '+.3f')} +/- {num(cg.get('CgLateralStd'), '.3f')} m "
                f"left of centre  {status_name(cg.get('EstStatus'))}"
            )
        inertia = self.body.get("VehicleInertia")
        if inertia is not None:
            lines.append(
                f"inertia: pitch {num(inertia.get('PitchInertia'), '.0f')} kg*m^2, roll "
                f"{num(inertia.get('RollInertia'), '.0f')} kg*m^2  "
                f"{status_name(inertia.get('EstStatus'))}"
            )
        return lines

    def _take_j1939(self, rec: J1939Record) -> dict[str, Any]:
        values: dict[str, Any] = {
            k: _indicated(v) for k, v in rec.values.items() if k != "AxleLocation"
        }
        if rec.name == "VW":
            location = int(rec.values["AxleLocation"])  # type: ignore[arg-type]
            values = {"AxleLocation": AXLE_NAMES.get(location, location), **values}
            if location in AXLE_NAMES:
                self.weights["front" if location == FRONT_AXLE else "rear"] = values["AxleWeight"]
        else:
            self.weights["powered"] = values["PoweredVehicleWeight"]
            self.weights["gross"] = values["GrossCombinationVehicleWeight"]
        return values

    def render(self) -> str:
        """The live table."""
        num = format_value
        header = f"{'corner':<7}{'mass kg':>10}{'+/- kg':>9}{'damping N*s/m':>15}"
        lines = [header + f"{'ext/cmp N*s/m':>15}  status"]
        for c, name in enumerate(CORNERS):
            v = self.corners[c]
            if v is None:
                lines.append(f"{name:<7}{'-':>10}{'-':>9}{'-':>15}{'-':>15}  (no frame yet)")
                continue
            d = self.dampers[c] or {}
            branches = f"{num(d.get('DampingExt'), '.0f')}/{num(d.get('DampingCmp'), '.0f')}"
            lines.append(
                f"{name:<7}{num(v.get('SprungMass'), '.1f'):>10}{num(v.get('MassStd'), '.1f'):>9}"
                f"{num(v.get('Damping'), '.0f'):>15}{branches if d else '-':>15}  "
                f"{status_name(v.get('EstStatus'))}"
            )
        if self.vehicle is not None:
            v = self.vehicle
            lines.append(
                f"{'total':<7}{num(v.get('TotalMass'), '.1f'):>10}"
                f"{num(v.get('TotalMassStd'), '.1f'):>9}{'':>30}  "
                f"{status_name(v.get('EstStatus'))} (corners {int(v.get('CornerMask', 0)):04b})"
            )
        lines += self._render_body()
        if self.diag:
            lines.append("diag: " + ", ".join(f"{k} {v}" for k, v in self.diag.items()))
        if self.weights:
            sa = self.j1939.source_address
            shown = ", ".join(f"{k} {_weight_text(v)}" for k, v in self.weights.items())
            lines.append(f"J1939{'' if sa is None else f' (SA 0x{sa:02X})'}: {shown}")
        if self.verifier is None:
            lines.append("estimates unauthenticated (no --verify-key-file)")
        else:
            lines.append(f"estimates authenticated: {self.authenticated_cycles} cycles")
        if self.refusal is not None:
            count = self.checker.total[FrameClass.OUT_OF_RANGE]
            lines.append(f"refused {count} frames out of range, the latest: {self.refusal}")
        if self.distrust is not None:
            why = ", ".join(f"{k} {v}" for k, v in self.refused.items() if v)
            lines.append(f"refused estimate frames: {why}; the latest: {self.distrust}")
        stats = self.checker.total
        # Frames of other IDs (the sensors' SuspAccel, say) are not the gateway's business.
        rejected = stats.rejected - stats[FrameClass.UNKNOWN_ID]
        lines.append(
            f"gateway: {stats.accepted} estimate frames accepted, {rejected} rejected, "
            f"{stats.lost} lost"
        )
        return "\n".join(lines)


def _append(trace: CornerTrace, t: float, values: dict[str, Any], mass: str, std: str) -> None:
    trace.times.append(t)
    trace.mass.append(values.get(mass))
    trace.std.append(values.get(std))
    trace.status.append(status_name(values.get("EstStatus")))


def _indicated(value: float | Indicator) -> float | str | None:
    if value is Indicator.NOT_AVAILABLE:
        return None
    if value is Indicator.ERROR:
        return "ERROR"
    return float(value)


def _weight_text(value: float | str | None) -> str:
    if value is None:
        return "n/a"
    return value if isinstance(value, str) else f"{value:.1f} kg"


def out_of_range_reason(name: str, data: bytes | bytearray) -> str:
    """Which signal of a frame lies outside the DBC's limits, and the limits, in one line."""
    msg = load_database().get_message_by_name(name)
    try:
        raw = msg.decode(bytes(data), decode_choices=False, scaling=False, allow_truncated=True)
    except Exception:  # noqa: BLE001  (cantools: a multiplexer value with no signals, ...)
        return f"{name}: a value outside the DBC"
    if not isinstance(raw, dict):
        return f"{name}: a value outside the DBC"
    for sig in msg.signals:
        value = raw.get(sig.name)
        if not isinstance(value, int | float):
            continue
        choices = set(sig.choices or ())
        na_raw = not_available_raw(sig.length, dict(sig.choices or {}))
        if na_raw is not None:  # a value signal: all ones (0xFFFF) is "not available"
            if value == na_raw:
                continue
        elif choices and value not in choices:
            return f"{name}: {sig.name} {value} is not in its value table"
        phys = value * sig.scale + sig.offset
        lo, hi = sig.minimum, sig.maximum
        if (lo is not None and phys < lo) or (hi is not None and phys > hi):
            unit = f" {sig.unit}" if sig.unit else ""
            return f"{name}: {sig.name} {phys:g}{unit} outside the DBC's [{lo:g}, {hi:g}]"
    return f"{name}: a value outside the DBC"


class RecordWriter(can.Listener):
    """Feeds a :class:`GatewayView` and writes every accepted frame to ``out``.

    ``fmt`` "json": one object per frame, ``time_s`` [s] on this process's clock from
    the writer's creation, each value rounded to its DBC resolution and named where the
    DBC's value table names it (``"EstStatus": "CONVERGED"``, as the CSV has it);
    "csv": the MassEst frames as rows of :data:`CSV_HEADER` (header first), in the
    corner's sample time.
    """

    def __init__(self, view: GatewayView, out: IO[str], fmt: str) -> None:
        if fmt not in ("json", "csv"):
            raise ValueError(f"record format {fmt!r} is not json or csv")
        self.view = view
        self.out = out
        self.fmt = fmt
        self._writer = csv.writer(out) if fmt == "csv" else None
        if self._writer is not None:
            self._writer.writerow(CSV_HEADER)
        self._start = time.monotonic()

    def on_message_received(self, msg: can.Message) -> None:
        got = self.view.receive(msg)
        for held in self.view.take_released():
            self._write(*held)
        if got is not None:
            self._write(msg, *got)

    def _write(self, msg: can.Message, name: str, values: dict[str, Any], t: float | None) -> None:
        if self._writer is None:
            rec: dict[str, Any] = {"time_s": round(time.monotonic() - self._start, 4)}
            rec["message"] = name
            if msg.is_extended_id:  # J1939: already rounded by the decoder
                rec["source_address"] = msg.arbitration_id & 0xFF
                rec.update(values)
            else:
                rec.update(readable_values(msg.arbitration_id, values))
            self.out.write(json.dumps(rec) + "\n")
        elif t is not None:
            corner = MASS_EST_IDS.index(msg.arbitration_id)
            self._writer.writerow(csv_row(t, corner, values))


__all__ = [
    "CONVERGED_MAX_STD",
    "CSV_HEADER",
    "ESTIMATE_PERIOD_S",
    "GatewayView",
    "RecordWriter",
    "csv_row",
    "estimate_message_ids",
    "format_value",
    "out_of_range_reason",
    "status_name",
]
