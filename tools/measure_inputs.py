"""What resampling a vehicle's own signals by timestamp costs (issue 22, docs/inputs.md).

    python -m tools.measure_inputs                     # 2 seeds x 300 s, all the cases
    python -m tools.measure_inputs --seeds 1 --seconds 120 --jobs 2

One drive is simulated at 4 kHz (the quarter cars integrated with 20 substeps of the 5 ms
sample, the true accelerations kept at every substep), and its accelerometers are then
sampled as a sensor at 100, 200, 250 or 500 Hz would sample them, with timestamps that may
jitter (normal, seeded). The reference is the same drive at 200 Hz with SampleIndex (the
ICD's SuspAccel), with the same noise. Each sensor stream is resampled onto the 5 ms grid by
:class:`~can_mass.core.resample.LinearResampler` (what the node does), and the estimator
(the default, PCE-ML) runs over both. Two figures per case:

* the **signal error**: the rms of the resampled noise-free signal against the true 200 Hz
  one, over the true signal's rms (body and axle, all corners): interpolation and jitter
  alone, without the sensor noise; beside it what a (non-causal) cubic spline through the
  same samples would give, for the choice of the interpolator;
* the **mass shift**: each corner's final estimate against the reference's, in % (mean of
  |shift| and worst over corners and seeds), and the reference's own 1-sigma in %.

At 200 Hz the sensor's noise samples are the reference's own, so the shift is the
resampling's alone; at other rates the sensor has other samples, so their noise differs and
the shift also holds the estimate's own scatter (compare it with the 1-sigma).
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.interpolate import CubicSpline

from can_mass.core.bulk import BulkPipeline
from can_mass.core.resample import CornerJoin, LinearResampler
from can_mass.sim import TS, Scenario
from can_mass.sim.sensors import saturate_quantize
from can_mass.sim.vehicle import _Engine

#: Substeps of the 5 ms sample: 4 kHz, on which 100, 200, 250 and 500 Hz all fall.
SUB = 20
H = TS / SUB
#: (rate Hz, timestamp jitter 1-sigma in ms) of each case.
CASES = ((200, 0.0), (200, 0.2), (200, 0.5), (200, 1.0), (100, 0.0), (100, 0.5),
         (250, 0.0), (250, 0.5), (500, 0.0), (500, 0.5))  # fmt: skip


def fine_drive(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """True body and axle accelerations [m/s^2] at every substep, shape (T * SUB, 4) each."""
    engine = _Engine([scenario])
    bank, zg = engine.bank, engine.zg
    n = engine.t_samples * SUB
    out = np.empty((n, 4, 2))
    out[0] = engine._raw_acc(0)
    for k in range(n - 1):
        bank.step(zg[k], zg[k + 1])
        out[k + 1] = engine._raw_acc(k + 1)
    return out[..., 0], out[..., 1]


def sensor(true: np.ndarray, every: int, rng: np.random.Generator, noise: float) -> np.ndarray:
    """The accelerometer at every ``every``-th substep: + white noise, to the ICD's 0.005."""
    picked = true[::every]
    q, _ = saturate_quantize(picked + noise * rng.standard_normal(picked.shape), None)
    return q


def resample(
    times: np.ndarray, zs: np.ndarray, zu: np.ndarray, max_gap: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Through the node's resampler and join: (corner, k, zu, zs) in arrival order."""
    streams = [[LinearResampler(TS, max_gap) for _ in range(2)] for _ in range(4)]
    joins = [CornerJoin() for _ in range(4)]
    rows: list[tuple[int, int, float, float]] = []
    for i in range(times.shape[0]):
        for c in range(4):
            t = float(times[i, c])
            for kind, value in ((0, zs[i, c]), (1, zu[i, c])):
                for k, v in streams[c][kind].push(t, float(value)):
                    done = joins[c].add(kind, k, v)
                    if done is not None:
                        rows.append((c, k, done[2], done[1]))
    rows.sort(key=lambda r: r[1])
    a = np.array(rows)
    return a[:, 0].astype(np.intp), a[:, 1].astype(np.int64), a[:, 2], a[:, 3]


def estimate(corner: np.ndarray, k: np.ndarray, zu: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """Final (mass, 1-sigma) per corner of the default pipeline, shape (4, 2)."""
    pipeline = BulkPipeline()
    batches = pipeline.push_frames(corner, k % 65536, zu, zs) + pipeline.finish()
    last = batches[-1]
    return np.array([[ce.mass, ce.mass_std] for ce in last.corners], dtype=float)


def _grid_rows(zs: np.ndarray, zu: np.ndarray) -> tuple[np.ndarray, ...]:
    n = zs.shape[0]
    k = np.repeat(np.arange(n), 4)
    corner = np.tile(np.arange(4), n)
    return corner, k, zu.reshape(-1), zs.reshape(-1)


def _signal_error(times, zs_t, zu_t, every, max_gap, true_zs, true_zu) -> tuple[float, float]:
    """Rms error of the resampled noise-free signals / rms of the signals: linear, spline."""
    corner, k, zu, zs = resample(times, zs_t, zu_t, max_gap)
    ref_zs, ref_zu = true_zs[k * SUB, corner], true_zu[k * SUB, corner]
    err = np.concatenate([zs - ref_zs, zu - ref_zu])
    ref = np.concatenate([ref_zs, ref_zu])
    linear = float(np.sqrt(np.mean(err**2) / np.mean(ref**2)))
    spline_err = []
    for c in range(4):
        grid = np.arange(int(np.ceil(times[0, c] / TS)), int(times[-1, c] / TS)) * TS
        # A spline needs increasing times: a sample overtaken by its jitter is left out.
        keep = np.concatenate(([True], np.diff(np.maximum.accumulate(times[:, c])) > 0))
        for sig, true in ((zs_t, true_zs), (zu_t, true_zu)):
            fit = CubicSpline(times[keep, c], sig[keep, c])(grid)
            spline_err.append(fit - true[np.rint(grid / H).astype(int), c])
    spline = float(np.sqrt(np.mean(np.concatenate(spline_err) ** 2) / np.mean(ref**2)))
    return linear, spline


def run_seed(seed: int, seconds: float) -> list[dict[str, float]]:
    scenario = Scenario(duration=seconds, seed=seed, substeps=SUB)
    true_zs, true_zu = fine_drive(scenario)
    noise = scenario.noise_std
    ref_rng = np.random.default_rng([seed, 200])
    ref_zs = sensor(true_zs, SUB, ref_rng, noise)
    ref_zu = sensor(true_zu, SUB, ref_rng, noise)
    reference = estimate(*_grid_rows(ref_zs, ref_zu))
    rows = []
    for rate, jitter_ms in CASES:
        every = round(4000 / rate)
        if rate == 200:  # the reference's own noise: the shift is the resampling's alone
            zs, zu = ref_zs, ref_zu
        else:
            rng = np.random.default_rng([seed, rate])
            zs, zu = sensor(true_zs, every, rng, noise), sensor(true_zu, every, rng, noise)
        n = zs.shape[0]
        jit = np.random.default_rng([seed, rate, 7]).standard_normal((n, 4)) * jitter_ms * 1e-3
        times = (np.arange(n) * every * H)[:, None] + jit
        max_gap = 2.5 / rate
        linear, spline = _signal_error(
            times, true_zs[::every], true_zu[::every], every, max_gap, true_zs, true_zu
        )
        got = estimate(*resample(times, zs, zu, max_gap))
        shift = 100.0 * (got[:, 0] / reference[:, 0] - 1.0)
        rows.append(
            {
                "seed": seed,
                "rate_hz": rate,
                "jitter_ms": jitter_ms,
                "signal_rms_linear_pct": 100.0 * linear,
                "signal_rms_spline_pct": 100.0 * spline,
                "shift_mean_abs_pct": float(np.mean(np.abs(shift))),
                "shift_worst_pct": float(shift[np.argmax(np.abs(shift))]),
                "ref_sigma_pct": float(np.mean(100.0 * reference[:, 1] / reference[:, 0])),
            }
        )
        print(
            f"  seed {seed} {rate:>3} Hz jitter {jitter_ms:.1f} ms: signal rms err "
            f"{100 * linear:.3f} % (spline {100 * spline:.3f} %), mass shift "
            f"{rows[-1]['shift_mean_abs_pct']:.3f} % mean |.|, worst "
            f"{rows[-1]['shift_worst_pct']:+.3f} %",
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=300.0)
    parser.add_argument("--jobs", type=int, default=1, help="seeds run in this many processes")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max(args.jobs, 1)) as pool:
        for part in pool.map(run_seed, range(args.seeds), [args.seconds] * args.seeds):
            rows += part
    print(
        f"\n{args.seeds} seeds x {args.seconds:g} s (Scenario defaults), PCE-ML; "
        f"{time.perf_counter() - t0:.0f} s\n"
    )
    print("| sensor | jitter 1-sigma | signal rms error, linear (cubic spline) "
          "| mass shift, mean abs / worst | reference 1-sigma |")  # fmt: skip
    print("|---|---|---|---|---|")
    for rate, jitter_ms in CASES:
        sel = [r for r in rows if r["rate_hz"] == rate and r["jitter_ms"] == jitter_ms]
        worst = max((r["shift_worst_pct"] for r in sel), key=abs)
        print(
            f"| {rate} Hz | {jitter_ms:g} ms "
            f"| {np.mean([r['signal_rms_linear_pct'] for r in sel]):.3f} % "
            f"({np.mean([r['signal_rms_spline_pct'] for r in sel]):.3f} %) "
            f"| {np.mean([r['shift_mean_abs_pct'] for r in sel]):.3f} / {worst:+.3f} % "
            f"| {np.mean([r['ref_sigma_pct'] for r in sel]):.2f} % |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
