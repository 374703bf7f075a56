"""What a run computes: one small frozen configuration per experiment, and the two plans.

Everything here is plain numbers, so a configuration prints, compares and goes into
results.json as it is. ``FULL`` regenerates docs/; ``QUICK`` is the test's reduced run.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from can_mass.errors import ConfigError

TRUE_MASS = 803.0  # Table I sprung mass [kg], every corner of the default scenario
DEFAULT_NOISE = 0.54  # Section IV accelerometer noise [m/s^2], Scenario's default
PRIOR_MASS = (700.0, 1800.0)  # the PCE prior's support (Section III.C) [kg]


@dataclass(frozen=True)
class Drives:
    """A set of simulated drives, four corners each, and how their estimates are sampled.

    Attributes
    ----------
    seeds : tuple of int
        One drive per seed (terrain and noise).
    duration : float
        Length of each drive [s].
    chunk : int
        Drives per ``simulate_many`` call; bounds the memory (about 2 MB per corner-minute).
    plot_step : float
        Time between plotted points [s].
    calib_from : float
        Confidence calibration counts the samples at ``t >= calib_from`` [s].
    """

    seeds: tuple[int, ...]
    duration: float
    chunk: int = 5
    plot_step: float = 0.5
    calib_from: float = 60.0

    @property
    def n_runs(self) -> int:
        """Estimators per point: drives x 4 corners."""
        return 4 * len(self.seeds)


@dataclass(frozen=True)
class OrdersConfig:
    """Figs. 5-6: the PCE at each polynomial order S, noise-free, on a linear damper."""

    orders: tuple[int, ...] = (2, 3, 4, 5, 7)
    linear_damping: float = 7000.0  # [N*s/m], the paper's Figs. 5-6


@dataclass(frozen=True)
class TuningConfig:
    """The RLS settings sweep, on its own seeds so the choice is not fitted to the evaluation."""

    drives: Drives = Drives(seeds=(1000, 1001, 1002), duration=200.0)
    highpass_hz: tuple[float, ...] = (0.1, 0.3, 1.0)
    highpass_orders: tuple[int, ...] = (2, 3)
    forgetting: tuple[float, ...] = (0.9995, 0.9998, 0.99995)
    prefilter_hz: tuple[float | None, ...] = (None, 3.0, 5.0)
    # Reporting range wide enough to show where the least squares is, not the clamp's
    # 700-1800 kg (RlsConfig's default is the PCE prior).
    wide_mass: tuple[float, float] = (200.0, 5000.0)
    wide_damping: tuple[float, float] = (200.0, 50000.0)


@dataclass(frozen=True)
class CpuConfig:
    """The CPU table: one estimator stepped with Python floats, and a batch."""

    orders: tuple[int, ...] = (2, 3, 4, 5, 7)
    steps: int = 4000
    repeats: int = 5
    batch: int = 256
    seed: int = 0


@dataclass(frozen=True)
class GainsConfig:
    """Fig. 7: the MIT-rule gain gamma1 = gamma2."""

    gammas: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2, 0.5)


@dataclass(frozen=True)
class SpeedConfig:
    """Fig. 8: constant speeds on the same class-F terrain."""

    speeds: tuple[float, ...] = (1.0, 2.0, 3.2, 5.0, 8.0)  # [m/s]
    noise_std: float = 0.73  # [m/s^2], the paper's Fig. 8


@dataclass(frozen=True)
class NoiseConfig:
    """Fig. 9: the accelerometer noise on both channels."""

    noises: tuple[float, ...] = (0.0, 0.27, 0.54, 1.08)  # [m/s^2]


@dataclass(frozen=True)
class PeersConfig:
    """Fig. 10-11, the summary and calibration tables: every registered estimator."""

    check_times: tuple[float, ...] = (60.0, 120.0, 300.0)  # [s]


@dataclass(frozen=True)
class MonteCarloConfig:
    """Issue 9's acceptance Monte Carlo: seeds x 4 corners at each speed, masses over the prior.

    Each (seed, corner) gets a mass drawn uniformly over ``mass_range`` by
    ``default_rng([mass_seed, seed])``, the same at every speed and whatever the number of
    seeds. ``edge_seeds`` add drives with all four corners at each of ``edge_masses``.
    Scenario defaults otherwise: class F terrain, the Table-I piecewise damper, noise 0.54.
    """

    seeds: tuple[int, ...] = tuple(range(100, 120))
    speeds: tuple[float, ...] = (1.5, 3.2, 8.0)  # [m/s]
    duration: float = 300.0  # [s]
    check_times: tuple[float, ...] = (30.0, 60.0, 120.0, 300.0)  # [s]
    calib_from: float = 60.0  # [s]
    mass_range: tuple[float, float] = PRIOR_MASS
    mass_seed: int = 9
    edge_masses: tuple[float, ...] = PRIOR_MASS
    edge_seeds: tuple[int, ...] = (100, 101, 102, 103, 104)
    chunk: int = 10
    plot_step: float = 1.0  # [s]
    # Issue 9's acceptance: worst |error| at each check time, the edges at the last one,
    # and the fraction of time within 1 and 2 sigma.
    targets: tuple[tuple[float, float], ...] = (
        (30.0, 3.0),
        (60.0, 2.0),
        (120.0, 1.5),
        (300.0, 1.0),
    )
    edge_target: float = 1.5  # [%] at the last check time
    calib_targets: tuple[tuple[float, float], tuple[float, float]] = ((55.0, 85.0), (90.0, 99.5))

    def __post_init__(self) -> None:
        if not self.seeds or not self.edge_seeds or not self.speeds:
            raise ConfigError("Monte Carlo needs >= 1 seed, edge seed and speed")
        if not all(v > 0 for v in self.speeds):
            raise ConfigError(f"Monte Carlo speeds {self.speeds} m/s must be > 0")
        late = [t for t in (*self.check_times, self.calib_from) if not 0 <= t <= self.duration]
        if late:
            raise ConfigError(
                f"Monte Carlo times {late} s must lie in the drive, [0, {self.duration:g}] s"
            )
        unchecked = [t for t, _ in self.targets if t not in self.check_times]
        if unchecked:
            raise ConfigError(f"Monte Carlo targets at {unchecked} s are not check times")


@dataclass(frozen=True)
class LoadChangeConfig:
    """A drive with a stop at which cargo is loaded on some corners only, then driving on.

    The vehicle brakes to a stop over ``ramp_s``, stands ``stop_s`` with the load change in
    the middle of the stop (at ``change_at``), then accelerates back to ``speed``.
    """

    seeds: tuple[int, ...] = (300, 301, 302, 303, 304)
    speed: float = 3.2  # [m/s]
    duration: float = 300.0  # [s]
    change_at: float = 150.0  # [s]
    stop_s: float = 10.0  # [s]
    ramp_s: float = 3.0  # [s]
    base_mass: float = TRUE_MASS  # [kg], every corner before the change
    added_mass: float = 350.0  # [kg] on each changed corner
    changed_corners: tuple[int, ...] = (2, 3)  # RL, RR
    after_s: float = 45.0  # [s] after the change, where the error is reported
    chunk: int = 5
    plot_step: float = 0.5  # [s]
    target: float = 3.0  # [%] issue 9: within 3 % of the new mass 45 s after the change

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ConfigError("the load change needs >= 1 seed")
        if not set(self.changed_corners) < {0, 1, 2, 3} or not self.changed_corners:
            raise ConfigError(
                f"load change corners {self.changed_corners} must be some of 0..3, not all"
            )
        start = self.change_at - 0.5 * self.stop_s - self.ramp_s
        if start <= 0 or self.change_at + self.after_s > self.duration:
            raise ConfigError(
                f"load change: braking at {start:g} s and reporting at "
                f"{self.change_at + self.after_s:g} s must lie inside the {self.duration:g} s drive"
            )


@dataclass(frozen=True)
class Plan:
    """Everything one run computes."""

    quick: bool
    drives: Drives  # the evaluation drives (default scenario and the sweeps)
    orders: OrdersConfig = OrdersConfig()
    tuning: TuningConfig = TuningConfig()
    cpu: CpuConfig = CpuConfig()
    gains: GainsConfig = GainsConfig()
    speed: SpeedConfig = SpeedConfig()
    noise: NoiseConfig = NoiseConfig()
    peers: PeersConfig = PeersConfig()
    montecarlo: MonteCarloConfig = MonteCarloConfig()
    load_change: LoadChangeConfig = LoadChangeConfig()


FULL = Plan(quick=False, drives=Drives(seeds=tuple(range(10)), duration=300.0))

# The test's run: every family once, with the fewest seeds and seconds that still exercise
# it (two seeds for a spread; 120 s for the Figs. 5-6 claim the test checks).
QUICK = Plan(
    quick=True,
    drives=Drives(seeds=(0, 1), duration=120.0, calib_from=30.0),
    tuning=TuningConfig(
        drives=Drives(seeds=(1000,), duration=60.0),
        highpass_hz=(0.3, 1.0),
        highpass_orders=(3,),
        forgetting=(0.9998,),
        prefilter_hz=(None, 3.0),
    ),
    cpu=CpuConfig(steps=1000, repeats=1),
    peers=PeersConfig(check_times=(30.0, 60.0, 120.0)),
    montecarlo=MonteCarloConfig(
        seeds=(100,),
        duration=60.0,
        check_times=(30.0, 60.0),
        calib_from=30.0,
        edge_seeds=(100,),
        targets=((30.0, 3.0), (60.0, 2.0)),
    ),
    load_change=LoadChangeConfig(seeds=(300,), duration=70.0, change_at=20.0),
)


def with_montecarlo(
    plan: Plan,
    seeds: int | None = None,
    edge_seeds: int | None = None,
    speeds: tuple[float, ...] | None = None,
) -> Plan:
    """``plan`` with ``seeds`` random-mass and ``edge_seeds`` edge-mass Monte Carlo drives
    (seeds counted from the plan's first) at ``speeds``; None keeps the plan's."""
    mc = plan.montecarlo
    first = mc.seeds[0]
    if seeds is not None:
        mc = replace(mc, seeds=tuple(range(first, first + seeds)))
    if edge_seeds is not None:
        mc = replace(mc, edge_seeds=tuple(range(first, first + edge_seeds)))
    if speeds is not None:
        mc = replace(mc, speeds=tuple(speeds))
    return replace(plan, montecarlo=mc)
