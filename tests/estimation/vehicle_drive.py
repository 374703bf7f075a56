"""A small test-only full-vehicle simulation: one rigid body on four suspensions.

Deliberately independent of ``can_mass.sim`` (and of the estimator's code): its own equations,
written from docs/vehicle.md's conventions, integrated with semi-implicit Euler at eight substeps
per 5 ms sample, so that a test of the vehicle estimator does not share a mistake with it. Roads:
per side a random profile (integrated white noise, high-passed), left and right mixed by a
coherence, rear wheels on the front's track delayed by the wheelbase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, lfilter

from can_mass.vehicles import VehicleProfile

TS = 0.005


@dataclass
class Drive:
    zu: np.ndarray  # (T, 4) measured unsprung accelerations
    zs: np.ndarray  # (T, 4) measured body accelerations
    zs_true: np.ndarray
    mass: np.ndarray  # (T,) true total sprung mass
    a: np.ndarray
    e: np.ndarray
    loads: np.ndarray  # (T, 4) static corner loads
    x: np.ndarray | None = None  # (T, 4) true deflections
    v: np.ndarray | None = None


def road(
    n: int, speed: float, wheelbase: float, coherence: float, rms: float, seed: int
) -> np.ndarray:
    """Road heights (n, 4) under FL FR RL RR [m]."""
    rng = np.random.default_rng(seed)
    ds = speed * TS
    lead = int(np.ceil(wheelbase / ds)) + 2
    m = n + lead
    white = rng.standard_normal((m, 2))
    white[:, 1] = coherence * white[:, 0] + np.sqrt(1 - coherence**2) * white[:, 1]
    # Integrated white noise with a 0.05 1/m spatial high-pass: a rough road's low-pass slope.
    prof = np.zeros((m, 2))
    alpha = np.exp(-2 * np.pi * 0.05 * ds)
    for k in range(1, m):
        prof[k] = alpha * prof[k - 1] + white[k] * np.sqrt(ds)
    prof *= rms / prof.std()
    s = np.arange(m) * ds
    front = prof[lead:]
    rear = np.stack([np.interp(s[lead:] - wheelbase, s, prof[:, j]) for j in (0, 1)], axis=1)
    return np.stack([front[:, 0], front[:, 1], rear[:, 0], rear[:, 1]], axis=1)


def simulate(  # noqa: PLR0915  (one integration loop, kept whole to read as the equations)
    profile: VehicleProfile,
    mass: float,
    a: float,
    e: float,
    pitch_index: float = 1.0,
    roll_index: float = 1.0,
    duration: float = 60.0,
    speed: float = 8.0,
    coherence: float = 0.5,
    noise: float = 0.54,
    seed: int = 0,
    rms: float = 0.03,
    payload: tuple[float, float, float, float] | None = None,  # (time, kg, x, y)
    stop: tuple[float, float] | None = None,  # (start, length) [s]: road frozen
    frame_twist: float = 0.0,  # gain of a twist added to the body accelerations (w pattern)
) -> Drive:
    n = round(duration / TS)
    zr = road(n, speed, profile.wheelbase, coherence, rms, seed)
    if stop is not None:
        k0, k1 = int(stop[0] / TS), int((stop[0] + stop[1]) / TS)
        zr[k0:k1] = zr[k0]
        zr[k1:] = zr[k1:] - zr[k1] + zr[k0]
    pos = np.array(profile.corner_positions())
    X, Y = -pos[:, 0], pos[:, 1]
    ks = np.array(profile.corner_values("spring_stiffness"))
    kt = np.array(profile.corner_values("tyre_stiffness"))
    mu = np.array(profile.corner_values("unsprung_mass"))
    cext = np.array(profile.corner_values("damper_extension"))
    ccmp = np.array(profile.corner_values("damper_compression"))
    bars = [profile.front.anti_roll_stiffness, profile.rear.anti_roll_stiffness]
    t_half = [0.5 * profile.axle_track(0), 0.5 * profile.axle_track(1)]

    def body(m, a_, e_):
        L = profile.wheelbase
        iyy = pitch_index * m * a_ * (L - a_)
        ixx = roll_index * m * (t_half[0] - e_) * (t_half[0] + e_)
        return m, a_, e_, iyy, ixx

    m, a_, e_, iyy, ixx = body(mass, a, e)
    sub = 8
    dt = TS / sub
    h = th = ph = 0.0
    hd = thd = phd = 0.0
    zu = np.zeros(4)
    zud = np.zeros(4)
    out_zs = np.zeros((n * sub, 4))
    out_zu = np.zeros((n * sub, 4))
    out_x = np.zeros((n, 4))
    out_v = np.zeros((n, 4))
    masses = np.zeros(n)
    aa = np.zeros(n)
    ee = np.zeros(n)
    # start in equilibrium on the first road heights
    zu[:] = zr[0]
    h, th, ph = np.linalg.lstsq(np.stack([np.ones(4), X, Y], 1), zr[0], rcond=None)[0]
    prev = zr[0].copy()
    for k in range(n):
        if payload is not None and k == int(payload[0] / TS):
            pm, px, py = payload[1], payload[2], payload[3]
            # parallel axis: inertias about the new CG
            m_new = m + pm
            a_new = (m * a_ + pm * px) / m_new
            e_new = (m * e_ + pm * py) / m_new
            iyy = iyy + m * (a_ - a_new) ** 2 + pm * (px - a_new) ** 2
            ixx = ixx + m * (e_ - e_new) ** 2 + pm * (py - e_new) ** 2
            m, a_, e_ = m_new, a_new, e_new
        for j in range(sub):
            r = prev + (zr[k] - prev) * (j + 1) / sub
            zs_c = h + X * th + Y * ph
            zsd_c = hd + X * thd + Y * phd
            x = zs_c - zu
            v = zsd_c - zud
            f = -ks * x - np.where(v > 0, cext, ccmp) * v
            for ax, (left, rr) in enumerate(((0, 1), (2, 3))):
                bar = bars[ax] * (x[left] - x[rr])
                f[left] -= bar
                f[rr] += bar
            # about the CG: force and moments
            F = f.sum()
            My = ((X - a_) * f).sum()
            Mx = ((Y - e_) * f).sum()
            hcg_dd = F / m
            th_dd = My / iyy
            ph_dd = Mx / ixx
            # reference-point heave acceleration: h = hcg - a th - e ph
            h_dd = hcg_dd - a_ * th_dd - e_ * ph_dd
            zu_dd = (kt * (r - zu) - f) / mu
            hd += h_dd * dt
            thd += th_dd * dt
            phd += ph_dd * dt
            zud += zu_dd * dt
            h += hd * dt
            th += thd * dt
            ph += phd * dt
            zu += zud * dt
            out_zs[k * sub + j] = h_dd + X * th_dd + Y * ph_dd
            out_zu[k * sub + j] = zu_dd
        prev = zr[k].copy()
        out_x[k] = x
        out_v[k] = v
        masses[k], aa[k], ee[k] = m, a_, e_
    # The accelerometers' anti-alias filter (2nd-order Butterworth, 50 Hz) at the substep rate,
    # then one sample in eight: what a sensor with a filter delivers.
    bb, ab = butter(2, 50.0, fs=sub / TS)
    out_zs = lfilter(bb, ab, out_zs, axis=0)[sub - 1 :: sub]
    out_zu = lfilter(bb, ab, out_zu, axis=0)[sub - 1 :: sub]
    rng = np.random.default_rng(seed + 1000)
    zs_true = out_zs.copy()
    if frame_twist:
        tw = rng.standard_normal(n)
        tw = np.convolve(tw, np.ones(10) / 10, mode="same") * frame_twist
        out_zs = out_zs + tw[:, None] * np.array([1.0, -1.0, -1.0, 1.0])[None, :]
    zs = out_zs + noise * rng.standard_normal((n, 4))
    zu_m = out_zu + noise * rng.standard_normal((n, 4))
    loads = np.array(
        [profile.static_corner_loads(mm, a1, e1) for mm, a1, e1 in zip(masses, aa, ee, strict=True)]
    )
    return Drive(zu_m, zs, zs_true, masses, aa, ee, loads, out_x, out_v)
