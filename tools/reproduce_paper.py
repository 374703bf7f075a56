"""Reproduce the paper's Section IV (Figs. 5-10, the CPU table) with the peers, as a page.

Usage::

    python tools/reproduce_paper.py            # full: >= 10 seeds x 4 corners per point
    python tools/reproduce_paper.py --quick    # reduced (3 seeds, 120 s), about a minute
    python tools/reproduce_paper.py --out DIR  # write DIR/results.md, DIR/results.json,
                                               # DIR/figures/*.png (default: docs/)

Every number on the page comes from this run; the paper's figures are quoted as the
paper's (Pence, Fathy, Stein, DSCC2009-2641). The experiments:

* Figs. 5-6: PCE mass / damping against time for S = 2, 3, 4, 5, 7, noise-free, linear
  damper 7000 N*s/m; final error per S beside the paper's "< 1.5 % mass, < 3 % damping".
* CPU table: CPU seconds per simulated second, single stream, beside the paper's.
* Fig. 7: MIT-rule gain sweep; Fig. 8: speed sweep (noise 0.73); Fig. 9: noise sweep.
* Fig. 10: PCE against the base-excitation RLS on the same runs; Fig. 11: with the EKF.
* Summary over the default scenario: time to within 10 % / 5 %, error at fixed times,
  damping bias against the least-squares equivalent linear damping of the true damper,
  CPU per simulated second, confidence calibration.

Monte Carlo: each point is ``seeds`` simulated drives x 4 corners (independent estimators
on each corner), plotted as the median and the 10-90 % band across them.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass._blas import limit_blas_threads

limit_blas_threads()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass, field, replace  # noqa: E402
from datetime import UTC, datetime  # noqa: E402
from functools import partial  # noqa: E402
from typing import Any  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from scipy import signal  # noqa: E402

from can_mass.bench import PAPER_CPU_PER_SIM_S, machine_description, time_estimator  # noqa: E402
from can_mass.estimation import (  # noqa: E402
    EkfConfig,
    EkfEstimator,
    EstimateRun,
    PceConfig,
    PceEstimator,
    RlsConfig,
    RlsEstimator,
)
from can_mass.sim import TS, Scenario, simulate_many  # noqa: E402

FloatArray = NDArray[np.float64]

TRUE_MASS = 803.0  # Table I [kg]
LINEAR_DAMPING = 7000.0  # Figs. 5-6 [N*s/m]
PAPER_SIGMA_ZS = 3.6  # Section IV, noise-free std of zs'' [m/s^2]
PAPER_SIGMA_ZU = 9.3
# RLS reporting range for the comparison: wide, so the plots show where the least squares
# actually is rather than the clamp (RlsConfig's default clamp is the PCE prior 700-1800 kg).
RLS_WIDE_MASS = (200.0, 5000.0)
SETTLE_TOLS = (0.10, 0.05)  # settling bands around an estimator's own final value [1]
RLS_WIDE_DAMPING = (200.0, 50000.0)


@dataclass(frozen=True)
class Plan:
    """What one run computes. ``FULL`` and ``QUICK`` below."""

    quick: bool
    seeds: tuple[int, ...]
    duration: float
    orders: tuple[int, ...] = (2, 3, 4, 5, 7)
    gammas: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2, 0.5)
    speeds: tuple[float, ...] = (1.0, 2.0, 3.2, 5.0, 8.0)
    noises: tuple[float, ...] = (0.0, 0.27, 0.54, 1.08)
    check_times: tuple[float, ...] = (60.0, 120.0, 300.0)
    rls_tune_seeds: tuple[int, ...] = (1000, 1001, 1002)
    rls_tune_duration: float = 200.0
    rls_highpass: tuple[float, ...] = (0.1, 0.3, 1.0)
    rls_orders: tuple[int, ...] = (2, 3)
    rls_forgetting: tuple[float, ...] = (0.9995, 0.9998, 0.99995)
    rls_prefilter: tuple[float | None, ...] = (None, 3.0, 5.0)
    cpu_steps: int = 4000
    cpu_repeats: int = 5
    plot_step: float = 0.5  # [s] between plotted points
    calib_from: float = 60.0  # [s] confidence calibration over t >= this
    chunk: int = 5  # scenarios per simulate_many call (memory)
    extra: dict[str, Any] = field(default_factory=dict)


FULL = Plan(quick=False, seeds=tuple(range(10)), duration=300.0)
QUICK = Plan(
    quick=True,
    seeds=(0, 1, 2),
    duration=120.0,
    check_times=(30.0, 60.0, 120.0),
    rls_tune_seeds=(1000,),
    rls_tune_duration=100.0,
    rls_highpass=(0.3, 1.0),
    rls_orders=(3,),
    rls_forgetting=(0.9998,),
    rls_prefilter=(None, 3.0),
    cpu_steps=1000,
    cpu_repeats=1,
    calib_from=30.0,
)


# --------------------------------------------------------------------------- simulation


@dataclass
class Runs:
    """Measured inputs and truth of ``len(seeds)`` drives x 4 corners, as columns (T, N)."""

    zs: FloatArray
    zu: FloatArray
    mass: FloatArray
    c_eq: FloatArray  # (N,) least-squares equivalent linear damping of the true damper
    sigma_zs: FloatArray  # (N,) std of the noise-free zs'' [m/s^2]
    sigma_zu: FloatArray

    @property
    def n(self) -> int:
        return int(self.zs.shape[1])

    @property
    def t(self) -> FloatArray:
        return np.arange(self.zs.shape[0], dtype=np.float64) * TS


def drive(scenarios: Sequence[Scenario], chunk: int) -> Runs:
    """Simulate ``scenarios`` and keep only what the estimators and the metrics need."""
    parts: dict[str, list[FloatArray]] = {k: [] for k in ("zs", "zu", "m", "c", "ss", "su")}
    for i in range(0, len(scenarios), chunk):
        for r in simulate_many(list(scenarios[i : i + chunk])):
            parts["zs"].append(r.zs_dd)
            parts["zu"].append(r.zu_dd)
            parts["m"].append(r.mass)
            f, v = r.damping_force, r.rel_velocity
            # c_eq minimizes sum (F - c v)^2 over the drive: the linear damper closest to
            # the true one in the least-squares sense, the natural target of a linear model.
            parts["c"].append(np.sum(f * v, axis=0) / np.sum(v * v, axis=0))
            parts["ss"].append(np.std(r.zs_dd_true, axis=0))
            parts["su"].append(np.std(r.zu_dd_true, axis=0))
    cat = {k: np.concatenate(v, axis=-1) for k, v in parts.items()}
    return Runs(cat["zs"], cat["zu"], cat["m"], cat["c"], cat["ss"], cat["su"])


# --------------------------------------------------------------------------- estimators


class PrefilteredRls:
    """RLS fed through the same causal 2nd-order Butterworth low-pass on both accelerations.

    Not part of :class:`RlsConfig`: a variant tried by this script. The filter is linear and
    time invariant, so for a linear damper the filtered signals satisfy the same force
    balance; it removes sensor noise above the cut-off before it enters the regressor.
    """

    def __init__(self, config: RlsConfig, cutoff_hz: float, count: int = 1) -> None:
        self.count = count
        self.inner = RlsEstimator(config, count=count)
        self.sos = signal.butter(2, cutoff_hz, fs=1.0 / config.sample_time, output="sos")
        b0, b1, b2, _, a1, a2 = (float(c) for c in self.sos[0])
        self._c = (b0, b1, b2, a1, a2)
        self._z = np.zeros((2, 2, count))

    def reset(self) -> None:
        self.inner.reset()
        self._z[:] = 0.0

    def step(self, zu_dd: Any, zs_dd: Any) -> None:
        b0, b1, b2, a1, a2 = self._c
        x = np.array(
            [np.broadcast_to(zu_dd, (self.count,)), np.broadcast_to(zs_dd, (self.count,))],
            dtype=np.float64,
        )
        y = b0 * x + self._z[0]
        self._z[0] = b1 * x - a1 * y + self._z[1]
        self._z[1] = b2 * x - a2 * y
        self.inner.step(y[0], y[1])

    def run(self, zu: FloatArray, zs: FloatArray) -> EstimateRun:
        zi = np.zeros((1, 2, zu.shape[1]))
        fu, _ = signal.sosfilt(self.sos, zu, axis=0, zi=zi)
        fs, _ = signal.sosfilt(self.sos, zs, axis=0, zi=zi)
        return self.inner.run(fu, fs)


@dataclass(frozen=True)
class RlsChoice:
    config: RlsConfig
    prefilter: float | None

    def label(self) -> str:
        c = self.config
        pre = f", low-pass {self.prefilter:g} Hz" if self.prefilter else ""
        return (
            f"high-pass {c.highpass_hz:g} Hz order {c.highpass_order}, lambda {c.forgetting:g}{pre}"
        )

    def make(self, count: int) -> RlsEstimator | PrefilteredRls:
        if self.prefilter is None:
            return RlsEstimator(self.config, count=count)
        return PrefilteredRls(self.config, self.prefilter, count=count)


# --------------------------------------------------------------------------- metrics


@dataclass
class Track:
    """One estimator on one set of runs: plotted trajectories and metrics."""

    label: str
    t: FloatArray  # (P,) plotted times [s]
    mass: FloatArray  # (P, N) mass estimate [kg]
    damping: FloatArray  # (P, N)
    rel_err: FloatArray  # (T, N) full-resolution relative mass error
    final_damping: FloatArray  # (N,) mean damping estimate over the last window
    within_1: float  # fraction of samples (t >= calib_from) with |err| <= 1 mass_std
    within_2: float
    settle: dict[float, FloatArray]  # tol -> (N,) time [s] after which the mass stays within
    # tol of its own final value (mean of the last window): the convergence *rate*, whatever
    # the bias


def track(label: str, out: EstimateRun, runs: Runs, plan: Plan) -> Track:
    t_all = runs.t
    step = max(1, round(plan.plot_step / TS))
    idx = np.unique(np.r_[np.arange(0, len(t_all), step), len(t_all) - 1])
    err = (out.mass - runs.mass) / runs.mass
    tail = max(1, round(min(60.0, 0.2 * t_all[-1]) / TS))
    sel = t_all >= plan.calib_from
    abs_err = np.abs(out.mass - runs.mass)[sel]
    std = out.mass_std[sel]
    return Track(
        label=label,
        t=t_all[idx],
        mass=out.mass[idx],
        damping=out.damping[idx],
        rel_err=err,
        final_damping=out.damping[-tail:].mean(axis=0),
        within_1=float(np.mean(abs_err <= std)),
        within_2=float(np.mean(abs_err <= 2.0 * std)),
        settle={
            tol: time_within(out.mass / out.mass[-tail:].mean(axis=0) - 1.0, tol)
            for tol in SETTLE_TOLS
        },
    )


def time_within(rel_err: FloatArray, tol: float) -> FloatArray:
    """Per column, the time [s] after which |error| stays <= tol to the end (inf: never)."""
    outside = np.abs(rel_err) > tol
    t_n = rel_err.shape[0]
    last = t_n - 1 - np.argmax(outside[::-1], axis=0)  # last sample outside
    out = (last + 1) * TS
    out = np.where(outside.any(axis=0), out, 0.0)
    result: FloatArray = np.where(outside[-1], np.inf, out)
    return result


def err_at(tr: Track, t_s: float) -> FloatArray:
    k = min(round(t_s / TS), tr.rel_err.shape[0] - 1)
    row: FloatArray = tr.rel_err[k]
    return row


def worst_signed(x: FloatArray) -> float:
    return float(x[np.argmax(np.abs(x))])


def median(x: FloatArray) -> float:
    return float(np.median(x))


def band_end(tr: Track) -> tuple[float, float]:
    p10, p90 = np.percentile(tr.rel_err[-1], [10, 90])
    return float(p10), float(p90)


def jitter(tr: Track) -> float:
    """Median over runs of the std in time of the relative error over the last third [1]."""
    k = tr.rel_err.shape[0] // 3
    return float(np.median(np.std(tr.rel_err[-k:], axis=0)))


# --------------------------------------------------------------------------- formatting


class Table:
    """A markdown table that also goes into results.json (cells: str, float, or None)."""

    def __init__(self, name: str, columns: Sequence[str]) -> None:
        self.name = name
        self.columns = list(columns)
        self.rows: list[list[Any]] = []
        self.fmt: list[list[str]] = []

    def add(self, *cells: tuple[Any, str] | str) -> None:
        raw: list[Any] = []
        txt: list[str] = []
        for c in cells:
            if isinstance(c, str):
                raw.append(c)
                txt.append(c)
                continue
            value, spec = c
            if value is None or (isinstance(value, float) and math.isinf(value)):
                raw.append(None)
                txt.append("never")
            else:
                raw.append(float(value))
                txt.append(format(value, spec))
        self.rows.append(raw)
        self.fmt.append(txt)

    def markdown(self) -> str:
        lines = [
            "| " + " | ".join(self.columns) + " |",
            "|" + "|".join("---:" if i else ":---" for i in range(len(self.columns))) + "|",
        ]
        lines += ["| " + " | ".join(r) + " |" for r in self.fmt]
        return "\n".join(lines)

    def as_json(self) -> dict[str, Any]:
        return {"columns": self.columns, "rows": self.rows}


def pct(x: float) -> tuple[float, str]:
    return (100.0 * x, "+.2f")


def secs(x: float) -> tuple[float | None, str]:
    return (None if math.isinf(x) else x, ".1f")


# --------------------------------------------------------------------------- plotting

COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def plot_band(
    ax: Any, t: FloatArray, y: FloatArray, label: str, color: str, style: str = "-"
) -> None:
    p10, p50, p90 = np.percentile(y, [10, 50, 90], axis=1)
    ax.fill_between(t, p10, p90, color=color, alpha=0.18, linewidth=0)
    ax.plot(t, p50, style, color=color, label=label, linewidth=1.4)


def finish(ax: Any, ylabel: str, truth: float | None, truth_label: str) -> None:
    if truth is not None:
        ax.axhline(truth, color="k", linestyle="--", linewidth=1.0, label=truth_label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --------------------------------------------------------------------------- experiments


class Repro:
    def __init__(self, plan: Plan, out: Path) -> None:
        self.plan = plan
        self.out = out
        self.fig_dir = out / "figures"
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        self.tables: dict[str, Table] = {}
        self.md: list[str] = []
        self.figures: list[str] = []
        self.facts: dict[str, Any] = {}
        self.n_runs = 4 * len(plan.seeds)
        self.band_note = (
            f"median (line) and 10-90 % band (shade) over {len(plan.seeds)} seeds "
            f"x 4 corners = {self.n_runs} estimators"
        )

    def log(self, msg: str) -> None:
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)

    def table(self, name: str, columns: Sequence[str]) -> Table:
        tab = Table(name, columns)
        self.tables[name] = tab
        return tab

    def figure(self, name: str, fig: Any) -> str:
        path = self.fig_dir / name
        save(fig, path)
        self.figures.append(name)
        return f"![{name}](figures/{name})"

    def scenarios(self, **kw: Any) -> list[Scenario]:
        return [Scenario(seed=s, duration=self.plan.duration, **kw) for s in self.plan.seeds]

    def pce(self, runs: Runs, cfg: PceConfig, label: str) -> Track:
        return track(label, PceEstimator(cfg, count=runs.n).run(runs.zu, runs.zs), runs, self.plan)

    # ---- Figs. 5-6 -------------------------------------------------------------------
    def orders(self) -> None:
        p = self.plan
        self.log("Figs. 5-6: noise-free, linear damper, S sweep")
        runs = drive(
            self.scenarios(noise_std=0.0, damper="linear", linear_damping=LINEAR_DAMPING), p.chunk
        )
        tracks = [self.pce(runs, PceConfig(order=s), f"S = {s}") for s in p.orders]
        tab = self.table(
            "orders",
            [
                "S",
                "states",
                "mass err median [%]",
                "mass err worst [%]",
                "damping err median [%]",
                "damping err worst [%]",
                "paper (S >= 3)",
            ],
        )
        claim_m, claim_b = 0.0, 0.0
        for s, tr in zip(p.orders, tracks, strict=True):
            dm = tr.rel_err[-1]
            db = (tr.damping[-1] - LINEAR_DAMPING) / LINEAR_DAMPING
            if s >= 3:
                claim_m = max(claim_m, float(np.max(np.abs(dm))))
                claim_b = max(claim_b, float(np.max(np.abs(db))))
            states = PceEstimator(PceConfig(order=s)).filter_state.shape[1]
            tab.add(
                str(s),
                (states, "d"),
                pct(median(dm)),
                pct(worst_signed(dm)),
                pct(median(db)),
                pct(worst_signed(db)),
                "< 1.5 % mass, < 3 % damping" if s >= 3 else "-",
            )
        self.facts["claim"] = (claim_m, claim_b)
        for name, attr, truth, ylabel in (
            ("fig05_mass_vs_order.png", "mass", TRUE_MASS, "sprung mass estimate [kg]"),
            ("fig06_damping_vs_order.png", "damping", LINEAR_DAMPING, "damping estimate [N*s/m]"),
        ):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            for i, tr in enumerate(tracks):
                plot_band(ax, tr.t, getattr(tr, attr), tr.label, COLORS[i])
            finish(ax, ylabel, truth, f"true {truth:g}")
            ax.set_title(f"PCE, noise-free, linear damper {LINEAR_DAMPING:g} N*s/m, gamma 0.1")
            self.facts[name] = self.figure(name, fig)
        self.md += [
            "## Figs. 5-6: polynomial order S (noise-free, linear damper)",
            "",
            (
                f'Scenario: default terrain and speed, `noise_std=0`, `damper="linear"`, '
                f"`linear_damping={LINEAR_DAMPING:g}`; PCE gamma 0.1, S as listed. Error at the "
                f"end of the {p.duration:g} s run, relative to the truth (803 kg, "
                f"{LINEAR_DAMPING:g} N*s/m); 'worst' is the largest magnitude over the "
                f'{self.n_runs} estimators. Paper: "as long as S >= 3, the estimation errors '
                'remained less than 1.5% for mass and 3% for damping" (one run per S).'
            ),
            "",
            tab.markdown(),
            "",
            self.facts["fig05_mass_vs_order.png"],
            "",
            self.facts["fig06_damping_vs_order.png"],
            "",
            f"Figures: {self.band_note}.",
            "",
        ]

    # ---- CPU table -------------------------------------------------------------------
    def cpu(self, rls: RlsChoice) -> None:
        p = self.plan
        self.log("CPU table")
        rng = np.random.default_rng(0)
        tab = self.table(
            "cpu",
            [
                "estimator",
                "us/step (single)",
                "CPU s / sim s",
                "paper CPU s / sim s (Matlab/Simulink)",
                "batched us per estimator-step (256)",
            ],
        )
        makers: list[tuple[str, Callable[[int], Any], float | None]] = [
            (f"PCE S={s}", partial(PceEstimator, PceConfig(order=s)), PAPER_CPU_PER_SIM_S[s])
            for s in p.orders
        ]
        makers.append(("RLS (defaults)", partial(RlsEstimator, RlsConfig()), None))
        makers.append(("RLS (chosen)", rls.make, None))
        makers.append(("EKF", partial(EkfEstimator, EkfConfig()), None))
        cpu: dict[str, float] = {}
        for name, make, paper in makers:
            single, batched = time_estimator(make, rng, p.cpu_steps, 256, p.cpu_repeats)
            cpu[name] = single / TS
            tab.add(
                name,
                (single * 1e6, ".1f"),
                (single / TS, ".4f"),
                (paper, ".3f") if paper is not None else "-",
                (batched * 1e6, ".3f"),
            )
        self.facts["cpu"] = cpu
        self.md += [
            "## CPU time",
            "",
            (
                f"Machine: {machine_description()}; BLAS single-threaded. CPU time of this process "
                f"(`time.process_time`), best of {p.cpu_repeats}, over {p.cpu_steps} samples, "
                "one estimator stepped with Python floats as a real-time loop would "
                "(`can_mass.bench.time_estimator`). CPU s / sim s = time per step x 200 Hz. "
                "The paper's column is its Matlab/Simulink figure, which also includes the "
                "simulation of the vehicle; ours is the estimator alone."
            ),
            "",
            tab.markdown(),
            "",
        ]

    # ---- RLS tuning ------------------------------------------------------------------
    def tune_rls(self) -> RlsChoice:
        p = self.plan
        self.log("RLS: sweep on tuning seeds")
        scen = [Scenario(seed=s, duration=p.rls_tune_duration) for s in p.rls_tune_seeds]
        runs = drive(scen, p.chunk)
        tail = round(0.2 * p.rls_tune_duration / TS)
        tab = self.table(
            "rls_sweep",
            [
                "high-pass [Hz]",
                "order",
                "forgetting",
                "low-pass prefilter [Hz]",
                "mass err median [%]",
                "mass err worst [%]",
                "unclamped mass median [kg]",
            ],
        )
        best: tuple[float, RlsChoice] | None = None
        for hp in p.rls_highpass:
            for order in p.rls_orders:
                for lam in p.rls_forgetting:
                    for pre in p.rls_prefilter:
                        cfg = RlsConfig(
                            highpass_hz=hp,
                            highpass_order=order,
                            forgetting=lam,
                            mass_range=RLS_WIDE_MASS,
                            damping_range=RLS_WIDE_DAMPING,
                        )
                        choice = RlsChoice(cfg, pre)
                        out = choice.make(runs.n).run(runs.zu, runs.zs)
                        m = out.mass[-tail:].mean(axis=0)
                        e = (m - TRUE_MASS) / TRUE_MASS
                        score = float(np.median(np.abs(e)))
                        tab.add(
                            (hp, "g"),
                            (order, "d"),
                            (lam, "g"),
                            (pre, "g") if pre else "none",
                            pct(median(e)),
                            pct(worst_signed(e)),
                            (median(m), ".0f"),
                        )
                        if best is None or score < best[0]:
                            best = (score, choice)
        assert best is not None
        # What the defaults do, unclamped: the known issue (pinned at the 700 kg clamp).
        dflt = RlsEstimator(
            replace(RlsConfig(), mass_range=RLS_WIDE_MASS, damping_range=RLS_WIDE_DAMPING),
            count=runs.n,
        )
        m_dflt = dflt.run(runs.zu, runs.zs).mass[-tail:].mean(axis=0)
        clamped = RlsEstimator(RlsConfig(), count=runs.n).run(runs.zu, runs.zs).mass[-1]
        # The same estimator on noise-free data and on a linear damper: which part is which.
        diag = self.table(
            "rls_diagnosis",
            ["data (tuning seeds)", ("defaults, unclamped mass median [kg]"), "error [%]"],
        )
        diag.add(
            "default scenario (Table-I damper, noise 0.54)",
            (median(m_dflt), ".0f"),
            pct(median(m_dflt) / TRUE_MASS - 1),
        )
        for tag, kw in (
            ("Table-I damper, noise-free", {"noise_std": 0.0}),
            ("linear damper 7000, noise 0.54", {"damper": "linear"}),
            ("linear damper 7000, noise-free", {"damper": "linear", "noise_std": 0.0}),
        ):
            r2 = drive([replace(sc, **kw) for sc in scen], p.chunk)
            m2 = RlsEstimator(dflt.config, count=r2.n).run(r2.zu, r2.zs).mass[-tail:]
            m2m = m2.mean(axis=0)
            diag.add(tag, (median(m2m), ".0f"), pct(median(m2m) / TRUE_MASS - 1))
        self.facts["rls_defaults_clamped"] = float(np.median(clamped))
        self.facts["rls_defaults_unclamped"] = float(np.median(m_dflt))
        self.facts["rls_best_score"] = best[0]
        self.rls_sweep_md = [
            "### RLS settings",
            "",
            (
                f"With `RlsConfig()` defaults the RLS estimate sits at its lower clamp "
                f"(median final {self.facts['rls_defaults_clamped']:.0f} kg on the tuning seeds). "
                "The clamp hides where the least squares actually is. Unclamped, and on "
                "variations of the tuning drives (same seeds and terrain):"
            ),
            "",
            diag.markdown(),
            "",
            (
                "So the estimate is not stuck: the regression converges to a biased value. Two "
                "causes, both structural to equation-error least squares, not bugs: (1) the "
                "Table-I damper is asymmetric, and the part of its force the linear term b_s x' "
                "cannot represent (even in x') is correlated with the regressor zs''; "
                "(2) sensor noise on zs'' enters the regressor itself (errors in variables) and, "
                "integrated, the velocity and stroke, which biases the fit towards a smaller mass. "
                "On a linear damper without noise the same code is exact."
            ),
            "",
            (
                f"Sweep (on tuning seeds {', '.join(map(str, p.rls_tune_seeds))}, not the "
                f"evaluation seeds; {p.rls_tune_duration:g} s x 4 corners; score: median over "
                "the estimators of |error| of the estimate averaged over the last 20 % of the "
                "run). Reporting range widened to "
                f"{RLS_WIDE_MASS[0]:g}-{RLS_WIDE_MASS[1]:g} kg so the numbers are the "
                "estimator's, not the clamp's. The low-pass prefilter is not part of "
                "`RlsConfig`: it is a causal 2nd-order Butterworth applied by this script to "
                "both accelerations before the RLS (it keeps the force balance of a linear "
                "damper and cuts the noise above the body modes)."
            ),
            "",
            tab.markdown(),
            "",
            f"Chosen (best score, applied to all evaluation seeds alike): **{best[1].label()}**.",
            "",
        ]
        return best[1]

    # ---- the default scenario: gamma sweep, summary, Fig. 10 --------------------------
    def default(self, rls: RlsChoice) -> Runs:
        p = self.plan
        self.log("default scenario: simulate")
        runs = drive(self.scenarios(), p.chunk)
        self.log("Fig. 7: gamma sweep")
        gam = {g: self.pce(runs, PceConfig(gains=(g, g)), f"gamma = {g:g}") for g in p.gammas}
        self.gamma_tracks = gam
        self.log("peers on the default runs")
        pce = gam[0.1] if 0.1 in gam else self.pce(runs, PceConfig(), "PCE")
        pce.label = "PCE (S=7, gamma 0.1)"
        rls_t = track(f"RLS ({rls.label()})", rls.make(runs.n).run(runs.zu, runs.zs), runs, p)
        rls_d = track(
            "RLS (RlsConfig defaults)",
            RlsEstimator(RlsConfig(), count=runs.n).run(runs.zu, runs.zs),
            runs,
            p,
        )
        rls_raw = track(
            "RLS (RlsConfig defaults, unclamped)",
            RlsEstimator(
                replace(RlsConfig(), mass_range=RLS_WIDE_MASS, damping_range=RLS_WIDE_DAMPING),
                count=runs.n,
            ).run(runs.zu, runs.zs),
            runs,
            p,
        )
        ekf = track(
            "EKF (EkfConfig defaults)",
            EkfEstimator(EkfConfig(), count=runs.n).run(runs.zu, runs.zs),
            runs,
            p,
        )
        self.peers = {
            "PCE": pce,
            "RLS (chosen)": rls_t,
            "RLS (defaults)": rls_d,
            "RLS (defaults, unclamped)": rls_raw,
            "EKF": ekf,
        }
        self.default_runs_meta: dict[str, Any] = {
            "c_eq_median": float(np.median(runs.c_eq)),
            "c_eq_min": float(runs.c_eq.min()),
            "c_eq_max": float(runs.c_eq.max()),
            "sigma_zs": float(np.mean(runs.sigma_zs)),
            "sigma_zu": float(np.mean(runs.sigma_zu)),
            "c_eq": runs.c_eq,
        }
        return runs

    def gamma_section(self) -> None:
        p = self.plan
        gam = self.gamma_tracks
        tab = self.table(
            "gamma",
            [
                "gamma",
                "t within 10 % median [s]",
                "t within 5 % median [s]",
                "final err median [%]",
                "final err 10-90 % [%]",
                "jitter (last third) [%]",
            ],
        )
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [2, 1]})
        pts = []
        for i, (g, tr) in enumerate(gam.items()):
            plot_band(ax, tr.t, tr.mass, tr.label, COLORS[i])
            t10 = time_within(tr.rel_err, 0.10)
            t5 = time_within(tr.rel_err, 0.05)
            lo, hi = band_end(tr)
            jit = jitter(tr)
            tab.add(
                (g, "g"),
                secs(median(t10)),
                secs(median(t5)),
                pct(median(tr.rel_err[-1])),
                f"{100 * lo:+.1f} .. {100 * hi:+.1f}",
                (100 * jit, ".2f"),
            )
            pts.append((median(t10), jit, g, COLORS[i]))
        finish(ax, "sprung mass estimate [kg]", TRUE_MASS, "true 803")
        ax.set_title("PCE, noise 0.54 m/s^2, Table-I damper")
        for t10_med, jit, g, c in pts:
            ax2.plot(
                t10_med if math.isfinite(t10_med) else p.duration,
                100 * jit,
                "o",
                color=c,
                label=f"gamma = {g:g}",
            )
        ax2.set_xlabel("median time to stay within 10 % [s]")
        ax2.set_ylabel("median jitter of the error, last third [%]")
        ax2.set_title("rate vs precision")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8)
        img = self.figure("fig07_gamma.png", fig)
        self.md += [
            "## Fig. 7: MIT-rule gain gamma (gamma1 = gamma2)",
            "",
            (
                f"Default scenario (noise 0.54 m/s^2 on both channels, Table-I piecewise damper), "
                f"S = 7. 'jitter' is the median over the estimators of the standard deviation in "
                f"time of the relative error over the last third of the run: the precision. "
                f"'never' means the median estimator did not stay within the band by "
                f"{p.duration:g} s. Paper: higher gains converge faster but less precisely."
            ),
            "",
            tab.markdown(),
            "",
            img,
            "",
            f"Left: {self.band_note}.",
            "",
        ]

    # ---- Figs. 8, 9 ------------------------------------------------------------------
    def sweep(
        self,
        key: str,
        values: Sequence[float],
        reuse: float | None,
        make_kw: Callable[[float], dict[str, Any]],
        label: Callable[[float], str],
    ) -> list[tuple[float, Track, tuple[float, float]]]:
        out: list[tuple[float, Track, tuple[float, float]]] = []
        for v in values:
            if reuse is not None and math.isclose(v, reuse):
                tr = self.peers["PCE"]
                meta = self.default_runs_meta
                out.append((v, replace(tr, label=label(v)), (meta["sigma_zs"], meta["sigma_zu"])))
                continue
            self.log(f"{key} = {v:g}")
            runs = drive(self.scenarios(**make_kw(v)), self.plan.chunk)
            tr = self.pce(runs, PceConfig(), label(v))
            out.append((v, tr, (float(np.mean(runs.sigma_zs)), float(np.mean(runs.sigma_zu)))))
            del runs
        return out

    def speed_section(self) -> None:
        p = self.plan
        self.log("Fig. 8: speed sweep (noise 0.73)")
        res = self.sweep(
            "speed",
            p.speeds,
            None,
            lambda v: {"speed": v, "noise_std": 0.73},
            lambda v: f"{v:g} m/s",
        )
        tab = self.table(
            "speed",
            [
                "speed [m/s]",
                "std zs'' true [m/s^2]",
                "std zu'' true [m/s^2]",
                "t within 10 % median [s]",
                "final err median [%]",
                "final err 10-90 % [%]",
                "jitter (last third) [%]",
            ],
        )
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for i, (v, tr, (sz, su)) in enumerate(res):
            plot_band(ax, tr.t, tr.mass, tr.label, COLORS[i])
            lo, hi = band_end(tr)
            tab.add(
                (v, "g"),
                (sz, ".2f"),
                (su, ".2f"),
                secs(median(time_within(tr.rel_err, 0.10))),
                pct(median(tr.rel_err[-1])),
                f"{100 * lo:+.1f} .. {100 * hi:+.1f}",
                (100 * jitter(tr), ".2f"),
            )
        finish(ax, "sprung mass estimate [kg]", TRUE_MASS, "true 803")
        ax.set_title("PCE (S=7, gamma 0.1), noise 0.73 m/s^2, Table-I damper, class F terrain")
        img = self.figure("fig08_speed.png", fig)
        self.md += [
            "## Fig. 8: vehicle speed (gamma 0.1, noise 0.73 m/s^2)",
            "",
            (
                "Same terrain class (F) at each speed, so the speed sets both the frequency "
                "content and the amplitude of the excitation (the columns 'std true' are the "
                "noise-free accelerations of these runs). Paper: faster converges faster; at "
                "higher speeds the damper nonlinearity degrades the precision. The paper does "
                "not give its speeds; ours bracket the calibrated 3.2 m/s."
            ),
            "",
            tab.markdown(),
            "",
            img,
            "",
            f"{self.band_note[0].upper()}{self.band_note[1:]}.",
            "",
        ]

    def noise_section(self) -> None:
        p = self.plan
        self.log("Fig. 9: noise sweep")
        res = self.sweep(
            "noise",
            p.noises,
            0.54,
            lambda v: {"noise_std": v},
            lambda v: f"sigma_noise = {v:g} m/s^2",
        )
        tab = self.table(
            "noise",
            [
                "sigma noise [m/s^2]",
                "SNR zs'' [dB]",
                "SNR zu'' [dB]",
                "t within 10 % median [s]",
                "t within 5 % median [s]",
                "final err median [%]",
                "final err 10-90 % [%]",
            ],
        )
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
        base = next((tr for v, tr, _ in res if v == 0.0), None)
        for i, (v, tr, (sz, su)) in enumerate(res):
            plot_band(ax, tr.t, tr.mass, tr.label, COLORS[i])
            lo, hi = band_end(tr)
            snr_s = 20 * math.log10(sz / v) if v > 0 else None
            snr_u = 20 * math.log10(su / v) if v > 0 else None
            tab.add(
                (v, "g"),
                (snr_s, ".1f") if snr_s else "inf",
                (snr_u, ".1f") if snr_u else "inf",
                secs(median(time_within(tr.rel_err, 0.10))),
                secs(median(time_within(tr.rel_err, 0.05))),
                pct(median(tr.rel_err[-1])),
                f"{100 * lo:+.1f} .. {100 * hi:+.1f}",
            )
        finish(ax, "sprung mass estimate [kg]", TRUE_MASS, "true 803")
        ax.set_title("PCE (S=7, gamma 0.1), default scenario, Table-I damper")
        if base is not None:
            # Same seeds and corners in every sweep point: the difference is the noise's doing.
            for i, (v, tr, _) in enumerate(res):
                if v > 0.0:
                    plot_band(ax2, tr.t, tr.mass - base.mass, tr.label, COLORS[i])
            finish(ax2, "estimate minus noise-free estimate [kg]", 0.0, "no effect")
            ax2.set_title("effect of the noise alone (same runs)")
        img = self.figure("fig09_noise.png", fig)
        meta = self.default_runs_meta
        self.md += [
            "## Fig. 9: sensor noise",
            "",
            (
                f"Default scenario; measured noise-free std of zs'' {meta['sigma_zs']:.2f} and of "
                f"zu'' {meta['sigma_zu']:.2f} m/s^2 (paper: {PAPER_SIGMA_ZS} and "
                f"{PAPER_SIGMA_ZU}). The same seeds (terrain) at each noise level. SNR = "
                "20 log10(std signal / std noise) as in the paper (16 and 25 dB at 0.54). "
                "Paper: noise affects the transient more than the steady state."
            ),
            "",
            tab.markdown(),
            "",
            img,
            "",
            f"{self.band_note[0].upper()}{self.band_note[1:]}.",
            "",
        ]

    # ---- Fig. 10, 11, summary ---------------------------------------------------------
    def peers_section(self) -> None:
        p = self.plan
        pce, rls_t, rls_d, ekf = (
            self.peers[k] for k in ("PCE", "RLS (chosen)", "RLS (defaults)", "EKF")
        )
        fig, ax = plt.subplots(figsize=(8, 4.5))
        plot_band(ax, pce.t, pce.mass, pce.label, COLORS[0])
        plot_band(ax, rls_t.t, rls_t.mass, "RLS (chosen settings)", COLORS[1])
        ax.plot(
            rls_d.t,
            np.median(rls_d.mass, axis=1),
            ":",
            color=COLORS[3],
            label="RLS (RlsConfig defaults, clamped), median",
        )
        ax.plot(
            pce.t,
            pce.mass[:, 0],
            color=COLORS[0],
            linewidth=0.6,
            alpha=0.8,
            label="PCE, one typical run (seed 0, FL)",
        )
        ax.plot(
            rls_t.t,
            rls_t.mass[:, 0],
            color=COLORS[1],
            linewidth=0.6,
            alpha=0.8,
            label="RLS, same run",
        )
        finish(ax, "sprung mass estimate [kg]", TRUE_MASS, "true 803")
        ax.set_title("PCE vs base-excitation RLS, default scenario (same runs)")
        img10 = self.figure("fig10_pce_vs_rls.png", fig)

        c_eq = self.default_runs_meta["c_eq_median"]
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        for i, tr in enumerate((pce, rls_t, ekf)):
            plot_band(a1, tr.t, tr.mass, tr.label.split(" (")[0], COLORS[i])
            plot_band(a2, tr.t, tr.damping, tr.label.split(" (")[0], COLORS[i])
        finish(a1, "sprung mass estimate [kg]", TRUE_MASS, "true 803")
        # Cropped to the steady range: the first seconds' bands would flatten the rest.
        a1.set_ylim(600.0, 1150.0)
        a2.set_ylim(4000.0, 9500.0)
        a2.axhline(
            7000.0,
            color="grey",
            linestyle=":",
            linewidth=1.0,
            label="mean of Table-I branches 7000",
        )
        finish(a2, "damping estimate [N*s/m]", c_eq, f"c_eq (median) {c_eq:.0f}")
        a1.set_title("mass: PCE, RLS (chosen), EKF")
        a2.set_title("damping")
        img11 = self.figure("fig11_peers.png", fig)

        cols = [
            "estimator",
            "t settle 10 % median [s]",
            "t settle 5 % median [s]",
            "t 10 % median [s]",
            "t 10 % worst [s]",
            "t 5 % median [s]",
            "t 5 % worst [s]",
        ]
        for ct in p.check_times:
            cols += [f"err {ct:g} s median [%]", f"err {ct:g} s worst [%]"]
        cols += ["damping bias vs c_eq median [%]", "damping bias worst [%]", "CPU s / sim s"]
        tab = self.table("summary", cols)
        cal = self.table(
            "calibration",
            ["estimator", "abs err <= 1 std [%]", "abs err <= 2 std [%]", "ideal Gaussian [%]"],
        )
        cpu = self.facts["cpu"]
        c_eq_runs = self.default_runs_meta["c_eq"]
        for name, tr, cpu_key in (
            ("PCE", pce, "PCE S=7"),
            ("RLS (chosen)", rls_t, "RLS (chosen)"),
            ("RLS (defaults)", rls_d, "RLS (defaults)"),
            (
                "RLS (defaults, unclamped)",
                self.peers["RLS (defaults, unclamped)"],
                "RLS (defaults)",
            ),
            ("EKF", ekf, "EKF"),
        ):
            t10 = time_within(tr.rel_err, 0.10)
            t5 = time_within(tr.rel_err, 0.05)
            cells: list[Any] = [
                name,
                secs(median(tr.settle[0.10])),
                secs(median(tr.settle[0.05])),
                secs(median(t10)),
                secs(float(t10.max())),
                secs(median(t5)),
                secs(float(t5.max())),
            ]
            for ct in p.check_times:
                e = err_at(tr, ct)
                cells += [pct(median(e)), pct(worst_signed(e))]
            bias = (tr.final_damping - c_eq_runs) / c_eq_runs
            cells += [pct(median(bias)), pct(worst_signed(bias)), (cpu[cpu_key], ".4f")]
            tab.add(*cells)
            cal.add(name, (100 * tr.within_1, ".1f"), (100 * tr.within_2, ".1f"), "68.3 / 95.4")
        self.summary_tracks = {"PCE": pce, "RLS": rls_t, "EKF": ekf}
        meta = self.default_runs_meta
        t_pce = median(time_within(pce.rel_err, 0.10))
        t_rls = median(time_within(rls_t.rel_err, 0.10))
        e_pce = median(pce.rel_err[-1])
        e_rls = median(rls_t.rel_err[-1])
        t_ekf = median(time_within(ekf.rel_err, 0.10))
        self.facts["peers"] = {
            "t_pce": t_pce,
            "t_pce_worst": float(time_within(pce.rel_err, 0.10).max()),
            "t_rls": t_rls,
            "t_ekf": t_ekf,
            "s_pce": median(pce.settle[0.10]),
            "s_rls": median(rls_t.settle[0.10]),
            "s_rls_raw": median(self.peers["RLS (defaults, unclamped)"].settle[0.10]),
            "e_rls_raw": median(self.peers["RLS (defaults, unclamped)"].rel_err[-1]),
            "e_pce": e_pce,
            "e_rls": e_rls,
            "e_ekf": median(ekf.rel_err[-1]),
            "cal_pce": (pce.within_1, pce.within_2),
            "cal_ekf": (ekf.within_1, ekf.within_2),
        }
        faster = "faster" if t_rls < t_pce else "not faster"
        less = "less" if abs(e_pce) < abs(e_rls) else "not less"
        self.md += [
            "## Fig. 10: PCE against the base-excitation RLS (same runs)",
            "",
            (
                'Paper: "The RLS method converges at a faster rate, but the PCE method produces '
                f'a less biased estimate." Here (medians): the RLS reaches and keeps 10 % '
                f"at {self._s(t_rls)} vs the PCE at {self._s(t_pce)} ({faster}); final error "
                f"RLS {100 * e_rls:+.1f} % vs PCE {100 * e_pce:+.1f} % (PCE {less} biased)."
            ),
            "",
            img10,
            "",
            *self.rls_sweep_md,
            "## Summary: PCE, RLS and EKF on the default scenario",
            "",
            (
                f"{len(p.seeds)} seeds x 4 corners = {self.n_runs} estimators of each kind on the "
                f"same runs (default scenario: class F terrain, 3.2 m/s, Table-I damper, noise "
                f"0.54 m/s^2, {p.duration:g} s). 't 10 %' is the time after which the error stays "
                "within 10 % of the truth to the end of the run ('never' if it is outside at the "
                "end); 't settle' the time after which it stays within 10 % (5 %) of "
                "the estimator's own final value (mean of the last window), i.e. the "
                "convergence rate regardless of bias; "
                "'worst' is the largest over the estimators, for errors the one of largest "
                "magnitude (signed). Damping bias: the damping estimate averaged over the last "
                f"{min(60.0, 0.2 * p.duration):g} s against c_eq = sum(F v) / sum(v^2), the "
                "least-squares equivalent linear damping computed per run from the simulator's "
                "true damper force F and suspension velocity v (median c_eq "
                f"{meta['c_eq_median']:.0f}, range {meta['c_eq_min']:.0f}-{meta['c_eq_max']:.0f} "
                "N*s/m; the mean of the two Table-I branches is 7000). CPU: single-stream, "
                "from the CPU table above. EKF: `EkfConfig()` defaults (noise 0.54 assumed, the "
                "true level here), not tuned."
            ),
            "",
            tab.markdown(),
            "",
            img11,
            "",
            (
                "Axes cropped to 600-1150 kg and 4000-9500 N*s/m; the bands of the first "
                "seconds reach beyond."
            ),
            "",
            (
                f"Confidence calibration: the fraction of samples (t >= {p.calib_from:g} s, all "
                "estimators) with |mass estimate - true mass| within 1 and 2 reported "
                "`mass_std`. PCE's `mass_std` includes a 2 % model floor (PceConfig.model_floor)."
            ),
            "",
            cal.markdown(),
            "",
        ]

    def findings(self) -> list[str]:
        """Short computed statements, each beside the paper's claim."""
        p = self.plan
        cm, cb = self.facts["claim"]
        f = self.facts["peers"]
        cpu = self.facts["cpu"]
        ok = "holds" if cm < 0.015 and cb < 0.03 else "does NOT hold"
        return [
            "## Findings (computed by this run)",
            "",
            (
                f'* **Figs. 5-6.** The paper\'s "< 1.5 % mass, < 3 % damping for S >= 3" {ok} '
                f"here: worst final error over S >= 3 and all estimators {100 * cm:.2f} % mass, "
                f"{100 * cb:.2f} % damping."
            ),
            (
                f"* **CPU.** PCE S = 7: {cpu['PCE S=7']:.4f} CPU s per simulated s (paper, "
                f"Matlab/Simulink with the simulation: {PAPER_CPU_PER_SIM_S[7]}); the cost grows "
                "little with S here, because at these sizes the per-step Python overhead dominates."
            ),
            (
                f"* **Convergence.** PCE on the default scenario stays within 10 % after "
                f"{self._s(f['t_pce'])} (median; worst {self._s(f['t_pce_worst'])}); the paper: "
                '"typically within 120 seconds". Final error (median) '
                f"{100 * f['e_pce']:+.1f} %."
            ),
            f"* **Fig. 10.** RLS (chosen settings): within 10 % after {self._s(f['t_rls'])}, "
            f'final error {100 * f["e_rls"]:+.1f} %. The paper\'s "PCE less biased" is '
            + ("reproduced" if abs(f["e_pce"]) < abs(f["e_rls"]) else "NOT reproduced")
            + '; its "RLS converges faster" (to its own, biased, value) is '
            + ("reproduced" if f["s_rls"] < f["s_pce"] else "NOT reproduced")
            + ": settling time (median, within 10 % of the own final value) "
            + f"RLS {self._s(f['s_rls'])} vs PCE {self._s(f['s_pce'])}; the RLS with its "
            + f"default settings, unclamped, settles in {self._s(f['s_rls_raw'])} at "
            + f"{100 * f['e_rls_raw']:+.1f} %.",
            (
                f"* **EKF** (not in the paper): within 10 % after {self._s(f['t_ekf'])}, final "
                f"error {100 * f['e_ekf']:+.1f} %; its `mass_std` covers the error "
                f"{100 * f['cal_ekf'][0]:.0f} % / {100 * f['cal_ekf'][1]:.0f} % of the time at "
                f"1 / 2 sigma (PCE: {100 * f['cal_pce'][0]:.0f} % / {100 * f['cal_pce'][1]:.0f} %)."
            ),
            f"* Monte Carlo: {len(p.seeds)} seeds x 4 corners per point.",
            "",
        ]

    @staticmethod
    def _s(t: float) -> str:
        return "never" if math.isinf(t) else f"{t:.1f} s"

    # ---- page --------------------------------------------------------------------------
    def write(self, elapsed: float, argv: Sequence[str]) -> None:
        p = self.plan
        head = [
            "# Reproduction of the paper's Section IV" + (" (QUICK RUN)" if p.quick else ""),
            "",
        ]
        if p.quick:
            head += [
                (
                    "> **Quick run** (`--quick`): reduced seeds and durations, for the test. "
                    "The numbers are not the reproduction; run the full mode."
                ),
                "",
            ]
        head += [
            "Written by `python tools/reproduce_paper.py"
            + (" " + " ".join(argv) if argv else "")
            + "` on "
            f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} in {elapsed:.0f} s "
            f"(machine: {machine_description()}). Every number below comes from that run, "
            "except those quoted as the paper's (Pence, Fathy, Stein, DSCC2009-2641, "
            "Section IV). Seeds: "
            f"{', '.join(map(str, p.seeds))} (x 4 corners), {p.duration:g} s each; "
            "estimators start from the prior means (1008 kg, 7000 N*s/m) and the truth is "
            "803 kg.",
            "",
            "## Where we differ from the paper, and why",
            "",
            (
                "* **Terrain.** Kern's ARIMA(8,1,0) coefficients are not available; ours are "
                "fitted to an ISO 8608 spectrum with a tire-enveloping low-pass "
                "(docs/simulator.md). The default scenario (class F, 3.2 m/s) is calibrated to "
                "the paper's noise-free sigma(zs'') 3.6 and sigma(zu'') 9.3 m/s^2; the paper "
                "gives neither its speed nor its speeds for Fig. 8, so our speed axis is ours."
            ),
            (
                "* **Discretization.** The PCE filter is discretized exactly with a first-order "
                "hold of zu'' at Ts = 5 ms, and the MIT rule by forward Euler; the paper ran "
                "Simulink (solver not stated)."
            ),
            (
                "* **Simulator.** Exact piecewise-linear integration at 4 substeps per sample, "
                "with the damper switch placed within a step; accelerometers quantized to "
                "0.005 m/s^2. Four corners on two tracks, each corner an independent "
                "estimator; the paper shows one quarter car and (as far as it says) one run per "
                "curve, we show medians and 10-90 % bands."
            ),
            (
                "* **CPU.** Our figures are the estimator alone in Python/numpy; the paper's "
                "Matlab/Simulink figures include its simulation."
            ),
            (
                "* **RLS.** Ours is a re-implementation of the base-excitation RLS of the "
                "paper's ref. [1] (can_mass/estimation/rls.py); its settings for the comparison "
                "are chosen by a documented sweep (below). The EKF is our addition."
            ),
            "",
        ]
        text = "\n".join(head + self.findings() + self.md)
        (self.out / "results.md").write_text(text, encoding="utf-8")
        data = {
            "quick": p.quick,
            "elapsed_s": elapsed,
            "machine": machine_description(),
            "seeds": list(p.seeds),
            "duration_s": p.duration,
            "figures": self.figures,
            "tables": {k: t.as_json() for k, t in self.tables.items()},
        }
        (self.out / "results.json").write_text(json.dumps(data, indent=1), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced run (~1 min)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "docs",
        help="output directory (results.md, results.json, figures/)",
    )
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    t0 = time.perf_counter()
    rep = Repro(plan, args.out)
    rep.orders()
    choice = rep.tune_rls()
    rep.cpu(choice)
    rep.default(choice)
    rep.gamma_section()
    rep.speed_section()
    rep.noise_section()
    rep.peers_section()
    elapsed = time.perf_counter() - t0
    rep.write(elapsed, sys.argv[1:] if argv is None else argv)
    rep.log(f"done in {elapsed:.1f} s: {args.out / 'results.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
