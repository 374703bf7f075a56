"""The rigid truck's noise-free bias is aliasing of its sampled accelerations (ml_design 11).

``can_mass.sim``'s road is piecewise linear on a 2 cm grid, so at 4 m/s the tyre force puts
content up to 200 Hz into the unsprung acceleration, above the 100 Hz Nyquist frequency. Its
unfiltered point samples (``zu_dd_true``, and ``zu_dd`` with the default ``antialias_hz=None``)
do not integrate to the simulator's own suspension velocity, and the estimator, which integrates
them, reads the truck about 0.5 % light. With the simulator's anti-alias low-pass on both
channels (noise off) the same drive is fitted to about 0.1 %: the model is not what is wrong.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np

from can_mass import VehicleProfile
from can_mass.estimation import VehicleConfig, VehicleEstimator
from can_mass.sim import Scenario, SimResult, simulate

TRUCK = replace(VehicleProfile.named("truck"), spring_tolerance=0.0, sensor_gain_tolerance=0.0)
TS = 0.005


@cache
def drive(antialias_hz: float | None) -> SimResult:
    """40 s of the rigid truck at 4 m/s, 7000 kg, sensor noise off."""
    return simulate(Scenario(duration=40.0, speed=4.0, vehicle=TRUCK, total_mass=7000.0,
                             cg_from_front=2.4, cg_lateral=0.05, track_coherence=0.5,
                             noise_std=0.0, antialias_hz=antialias_hz, seed=1))  # fmt: skip


def total_error(zu: np.ndarray, zs: np.ndarray, truth: float) -> float:
    out = VehicleEstimator(VehicleConfig(profile=TRUCK)).run(zu, zs)
    return float(out.total_mass[-1] / truth - 1.0)


def test_unfiltered_samples_do_not_integrate_to_the_simulators_velocity() -> None:
    """Flat in frequency, not the trapezoidal rule's ``tan(x) / x`` (1.0005 at 3.5 Hz)."""
    d = drive(None)
    rel = d.zs_dd_true - d.zu_dd_true
    step = np.diff(d.rel_velocity, axis=0)
    trap = 0.5 * TS * (rel[1:] + rel[:-1])
    f = np.fft.rfftfreq(len(step), TS)
    band = (f > 2.0) & (f < 5.0)
    s, t = np.fft.rfft(step, axis=0)[band], np.fft.rfft(trap, axis=0)[band]
    gain = np.sum(np.real(s * np.conj(t)), axis=0) / np.sum(np.abs(t) ** 2, axis=0)
    assert np.all(gain > 1.004), gain


def test_the_truck_bias_goes_with_an_anti_alias_filter() -> None:
    raw = drive(None)
    filtered = drive(50.0)
    aliased = total_error(raw.zu_dd_true, raw.zs_dd_true, float(raw.total_mass[-1]))
    clean = total_error(filtered.zu_dd, filtered.zs_dd, float(filtered.total_mass[-1]))
    assert aliased < -0.003, aliased
    assert abs(clean) < 0.5 * abs(aliased), (clean, aliased)
