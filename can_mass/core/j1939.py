"""What the J1939 weight messages carry, and when they are sent (``--j1939``).

The estimator learns the **sprung** mass each corner carries. A truck's J1939 axle
weight (SPN 582) is "the total mass imposed by the tires on the road surface at the
specified axle": the sprung mass plus the unsprung masses (axle, wheels, brakes), which
the estimator does not see. So the weights sent are

    axle weight     = sprung load of the axle + 2 x the axle's unsprung mass per wheel
    powered vehicle = total sprung mass       + both axles' unsprung masses
    gross combined  = powered vehicle + mass of the towed vehicles on their own axles

The sprung load of an axle is the vehicle estimator's axle load (ICD v1.3 AxleLoad) when it
runs, else the sum of the axle's two corners; the total likewise its total or the four
corners' sum. The unsprung mass per wheel of each axle comes from the vehicle profile
(``--vehicle``: the hmmwv's 98 kg; issue 19), or one configured for every wheel
(``--j1939-unsprung-mass``, 0 for the sprung sums alone); the towed mass is configured
(:class:`J1939Config`, 0 kg by default). docs/icd.md says the same.

A weight is sent only when it is worth using: every corner it sums (the vehicle
estimator: its body) is CONVERGED or HOLD (a learned value). A corner that is FAULT makes
it J1939's "error indicator"; one that is INIT, CONVERGING or DEGRADED, or has no value,
makes it "not available".

Timing is sample time, like every other output of the node: the weights go out with
every ``period`` of estimate batches (1 s by default; J1939-71 says "On request", and
:meth:`J1939Publisher.answer` answers a PGN 59904 Request at once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import can

from can_mass.core.estimates import EstimateBatch
from can_mass.errors import ConfigError
from can_mass.vehicles import VehicleProfile
from can_mass.wire.dbc import MASS_EST_NAMES, EstStatus, cycle_time_s, signal_range
from can_mass.wire.j1939 import (
    CVW_NAME,
    DEFAULT_SOURCE_ADDRESS,
    FRONT_AXLE,
    PGN_COMBINATION_VEHICLE_WEIGHT,
    PGN_VEHICLE_WEIGHT,
    REAR_AXLE,
    VW_NAME,
    Indicator,
    J1939Encoder,
    Weight,
    check_source_address,
    maximum,
    requested_pgn,
)

#: Corners of each axle, by SPN 928 Axle Location (corner order FL, FR, RL, RR).
AXLE_CORNERS: dict[int, tuple[int, int]] = {FRONT_AXLE: (0, 1), REAR_AXLE: (2, 3)}
#: Statuses whose mass is a learned value a J1939 receiver may use.
USABLE = frozenset({EstStatus.CONVERGED, EstStatus.HOLD})
#: Longest period [s] between two broadcasts.
MAX_PERIOD_S = 3600.0


@dataclass(frozen=True)
class J1939Config:
    """The ``--j1939`` options; checked on construction (ConfigError names the bound).

    Attributes
    ----------
    source_address : int
        The sender's J1939 address, 0..253.
    unsprung_mass_kg : float or None
        Unsprung mass per wheel [kg] added to the sprung loads, on every axle; None (the
        default): each axle's ``unsprung_mass`` from ``profile``.
    trailer_mass_kg : float
        Mass of the towed vehicles on their own axles [kg], added to the powered
        vehicle's for the gross combination weight (default 0: a solo vehicle).
    period_s : float
        Sample time [s] between broadcasts, a multiple of the 100 ms estimate cycle;
        0: only in answer to a Request.
    profile : VehicleProfile
        The vehicle (``--vehicle``; default the hmmwv), for its unsprung masses.
    """

    source_address: int = DEFAULT_SOURCE_ADDRESS
    unsprung_mass_kg: float | None = None
    trailer_mass_kg: float = 0.0
    period_s: float = 1.0
    profile: VehicleProfile = field(default_factory=lambda: VehicleProfile.named("hmmwv"))

    def __post_init__(self) -> None:
        check_source_address(self.source_address)
        corner_max = signal_range(MASS_EST_NAMES[0], "SprungMass")[1]
        axle_max = maximum(VW_NAME, "AxleWeight")
        gross_max = maximum(CVW_NAME, "GrossCombinationVehicleWeight")
        unsprung_max = (axle_max - 2 * corner_max) / 2
        for axle in (0, 1):
            _check("unsprung mass per wheel", self.unsprung_per_wheel(axle), unsprung_max)
        unsprung = 2 * (self.unsprung_per_wheel(0) + self.unsprung_per_wheel(1))
        trailer_max = gross_max - 4 * corner_max - unsprung
        _check("trailer mass", self.trailer_mass_kg, trailer_max)
        cycle = _estimate_cycle_s()
        if self.period_s != 0 and not cycle <= self.period_s <= MAX_PERIOD_S:
            raise ConfigError(
                f"J1939 period {self.period_s:g} s is not 0 (on request only) or in "
                f"[{cycle:g}, {MAX_PERIOD_S:g}] s"
            )

    def unsprung_per_wheel(self, axle: int) -> float:
        """Unsprung mass of one wheel of axle 0 (front) or 1 (rear) [kg]."""
        if self.unsprung_mass_kg is not None:
            return self.unsprung_mass_kg
        return self.profile.axle(axle).unsprung_mass

    @property
    def batches_per_send(self) -> int:
        """Estimate batches between broadcasts (0: never broadcast)."""
        return round(self.period_s / _estimate_cycle_s())


def _check(what: str, value: float, upper: float) -> None:
    if not (math.isfinite(value) and 0.0 <= value <= upper):
        raise ConfigError(
            f"{what} {value:g} kg is not in [0, {upper:g}] kg (the J1939 weights must fit "
            "their signals even with every corner at the wire's maximum)"
        )


def _estimate_cycle_s() -> float:
    cycle = cycle_time_s(MASS_EST_NAMES[0])
    assert cycle is not None  # MassEst_* are cyclic in ICD v1
    return cycle


@dataclass(frozen=True)
class VehicleWeights:
    """The four weights of the J1939 messages (kg, or why there is none)."""

    front: Weight
    rear: Weight
    powered: Weight
    gross: Weight


def _summed(batch: EstimateBatch, corners: tuple[int, ...]) -> Weight:
    """The sprung mass of ``corners``: their sum (per-corner estimators)."""
    total = 0.0
    unusable = False
    for c in corners:
        ce = batch.corners[c]
        if ce.status is EstStatus.FAULT:
            return Indicator.ERROR
        if ce.status not in USABLE or ce.mass is None:
            unusable = True
        else:
            total += ce.mass
    return Indicator.NOT_AVAILABLE if unusable else total


def _of_body(batch: EstimateBatch) -> tuple[Weight, Weight, Weight]:
    """The vehicle estimator's front and rear axle loads and its total (issue 19)."""
    body = batch.body
    assert body is not None
    if body.status is EstStatus.FAULT:
        return Indicator.ERROR, Indicator.ERROR, Indicator.ERROR
    values = (*body.axle_load, batch.vehicle.total_mass)
    if body.status not in USABLE or any(v is None for v in values):
        return Indicator.NOT_AVAILABLE, Indicator.NOT_AVAILABLE, Indicator.NOT_AVAILABLE
    front, rear, total = values
    assert front is not None and rear is not None and total is not None
    return front, rear, total


def _plus(weight: Weight, kg: float) -> Weight:
    return weight if isinstance(weight, Indicator) else weight + kg


def vehicle_weights(batch: EstimateBatch, config: J1939Config) -> VehicleWeights:
    """The weights ``batch`` gives under ``config`` (see the module docstring)."""
    if batch.body is not None:
        front, rear, sprung = _of_body(batch)
    else:
        front = _summed(batch, AXLE_CORNERS[FRONT_AXLE])
        rear = _summed(batch, AXLE_CORNERS[REAR_AXLE])
        sprung = _summed(batch, (0, 1, 2, 3))
    u_front, u_rear = 2 * config.unsprung_per_wheel(0), 2 * config.unsprung_per_wheel(1)
    powered = _plus(sprung, u_front + u_rear)
    return VehicleWeights(
        front=_plus(front, u_front),
        rear=_plus(rear, u_rear),
        powered=powered,
        gross=_plus(powered, config.trailer_mass_kg),
    )


_NOTHING_YET = VehicleWeights(*[Indicator.NOT_AVAILABLE] * 4)


class J1939Publisher:
    """VW (front, rear) and CVW frames from estimate batches, and answers to Requests."""

    def __init__(self, config: J1939Config | None = None) -> None:
        self.config = config or J1939Config()
        self.encoder = J1939Encoder(self.config.source_address)
        self.latest = _NOTHING_YET
        self._batches = 0

    def on_batch(self, batch: EstimateBatch, timestamp: float = 0.0) -> list[can.Message]:
        """Take a published batch; the frames to broadcast now (every ``period``)."""
        self.latest = vehicle_weights(batch, self.config)
        self._batches += 1
        every = self.config.batches_per_send
        if not every or self._batches % every:
            return []
        return self.frames(PGN_VEHICLE_WEIGHT, timestamp) + self.frames(
            PGN_COMBINATION_VEHICLE_WEIGHT, timestamp
        )

    def frames(self, pgn: int, timestamp: float = 0.0) -> list[can.Message]:
        """The frames of ``pgn`` with the latest weights (not available before any)."""
        w, enc = self.latest, self.encoder
        if pgn == PGN_VEHICLE_WEIGHT:
            return [
                enc.vehicle_weight(FRONT_AXLE, w.front, timestamp),
                enc.vehicle_weight(REAR_AXLE, w.rear, timestamp),
            ]
        if pgn == PGN_COMBINATION_VEHICLE_WEIGHT:
            return [enc.combination_weight(w.powered, w.gross, timestamp)]
        return []

    def answer(self, msg: can.Message, timestamp: float = 0.0) -> list[can.Message]:
        """The answer to ``msg`` if it is a Request for VW or CVW to this node (or all)."""
        pgn = requested_pgn(msg, self.config.source_address)
        return [] if pgn is None else self.frames(pgn, timestamp)


__all__ = ["AXLE_CORNERS", "J1939Config", "J1939Publisher", "VehicleWeights", "vehicle_weights"]
