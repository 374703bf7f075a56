"""docs/ml_design.md: what each measurement is, its size, its table and the command."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tools.paper.table import Table

COMMAND = "python -m tools.compare_ml_methods"

_INTRO = f"""# PCE-ML: the design choices, measured

Every design choice of the default estimator, PCE maximum likelihood
(`can_mass/estimation/pce_ml.py` with `collocation.py`, `likelihood.py`, `confidence.py`,
`windows.py`), against the alternative it was chosen over, on the project's simulator
(`can_mass.sim`: Table I's quarter cars, the piecewise damper, seeded drives) and on an ISO 8608
road of random-phase sinusoids (a terrain not of the simulator). Errors are relative mass errors
`m_hat / m - 1` in per cent over every corner of every drive: "worst" is the largest magnitude,
"mean" the mean magnitude, "mean signed" the bias. Noisy drives carry 0.54 m/s^2 on both
accelerometers (the paper's Section IV); the first of them the prior's edges and two masses
inside (700, 950, 1300, 1800 kg), the others uniform draws over the prior. Noise-free drives,
where a bias is measured, have masses inside the prior (750-1750 kg), since PCE-ML reports a
mass beyond the prior at its edge, which would hide a bias outwards.

Every figure on this page was printed by the command below in one run; nothing is typed in by
hand. Timings are CPU time of one process on a shared 2-core machine: compare them as ratios
within the cost table, not with other pages.

    {COMMAND} --jobs 2

(`--jobs 2`: the experiments in two processes, the same figures; the costs run last, alone.)
One experiment only: `{COMMAND} --only NAME` (NAME: `accuracy`, `interpolation`, `input_noise`,
`pooling`, `costs`; the other tables are kept). The sizes are `tools/ml_design/config.py`'s
`FULL`, printed at each section. The test runs `{COMMAND} --quick --out DIR`.
"""

_ACCURACY = (
    "Experiment `accuracy`: every variant is the whole estimator (or the Galerkin ML) run as "
    "one batch over the same drives and observed at the same marks; rows differ only in the "
    "choice they name."
)

#: Table name -> (experiment that makes it, title, what was measured and how).
SECTIONS: dict[str, tuple[str, str, str]] = {
    "galerkin_vs_collocation": (
        "accuracy",
        "1. Galerkin projection against stochastic collocation with two damper branches",
        (
            f"{_ACCURACY} The Galerkin ML is the paper's intrusive projection (S = 7: 72 "
            "states, one linear damping uniform on the paper estimator's range) with the exact "
            "quadratic form of "
            "its output error and a global minimum over the prior (a grid, then bounded "
            "quasi-Newton: `tools/ml_design/galerkin.py`); with the input noise compensated it "
            "subtracts the noise's stationary covariance (a Lyapunov equation). PCE-ML simulates "
            "the nonlinear quarter car at collocation nodes of (1/m, log b_ext, log b_cmp)."
        ),
    ),
    "nodes": (
        "accuracy",
        "2. Collocation nodes (1/m, b_ext, b_cmp)",
        (
            f"{_ACCURACY} `PceMlConfig(nodes=...)`: the tensor Gauss-Legendre grid; the cost of "
            "each grid is in the cost table."
        ),
    ),
    "damping_axis": (
        "accuracy",
        "3. Damping nodes in log b against linear in b",
        (
            f"{_ACCURACY} The linear variant swaps the estimator's node bank for one whose damping "
            "variables are `b = b0 + b1 xi` on the same prior (`tools/ml_design/variants.py`); "
            "everything else is the package's estimator."
        ),
    ),
    "input_noise_compensation": (
        "accuracy",
        "4. Errors-in-variables compensation (noise twins) on and off",
        (
            f"{_ACCURACY} Off is `input_noise_std = 0`: no compensation (on these drives, which "
            "never stop, the standstill test it also disables has nothing to hold). Noisy drives "
            "only: without noise the two coincide. The bias is isolated over noise realizations "
            "in section 8."
        ),
    ),
    "whitening": (
        "accuracy",
        "5. Prewhitening of the residual on and off",
        (
            f"{_ACCURACY} `PceMlConfig(whitening_ratio=...)`: measurement and node outputs "
            "filtered by `W = A / D` (`can_mass/estimation/whitening.py`), which whitens the "
            "residual's input noise coloured by the suspension. Off, with the default grid and "
            "with (7, 4, 4), the grid of the unwhitened estimator."
        ),
    ),
    "crossing_correction": (
        "accuracy",
        "6. Crossing correction (the model floor)",
        f"{_ACCURACY} Noise-free rows are the model's own bias, behind `model_floor`.",
    ),
    "interpolation": (
        "interpolation",
        "7. The collocation model alone: interpolation error and bare-likelihood bias",
        (
            "Noise-free drives. Output rms error: the node outputs interpolated to the true "
            "parameters against the same discretized model simulated at them (relative rms), the "
            "collocation error alone. Mass bias of the bare likelihood (no twins, windows or "
            "pooling), once against that model at the true parameters (interpolation alone) and "
            "once against the simulator (interpolation plus discretization). Damping nodes in "
            "log b (the package's) or linear in b, several grids."
        ),
    ),
    "input_noise_realizations": (
        "input_noise",
        "8. The errors-in-variables bias over noise realizations",
        (
            "One noise-free drive, several realizations of 0.54 m/s^2 sensor noise added to it: "
            "the mean over realizations is the bias, sd its spread. Noise on zu'' alone (sigma "
            "given) isolates the errors-in-variables mechanism; on both channels with sigma "
            "estimated online is the default."
        ),
    ),
    "pooling": (
        "pooling",
        "9. Damper pooling across a vehicle's corners",
        (
            "0.54 m/s^2 noise. `damper_group = 4` (default) pools the damper information of a "
            "vehicle's corners when their estimates agree; forced pooling ignores that test; 1 "
            "pools nothing. A vehicle whose rear dampers differ from the front shows why the test "
            "is there."
        ),
    ),
    "costs": (
        "costs",
        "10. Cost per four-corner sample",
        (
            "CPU time, best of the repeats, all rows measured back to back in one process: the "
            "ratios are the figures; the microseconds are this loaded machine's. The first two "
            "rows "
            "are this tool's propagate-and-sum loops of the same shape (Galerkin against "
            "collocation); the others are the package's full `PceMlEstimator.step` (count 4) "
            "for each variant of the accuracy tables."
        ),
    ),
}


def render(
    tables: Mapping[str, Table],
    sizes: Mapping[str, Any],
    quick: bool,
    seconds: Mapping[str, float],
) -> str:
    """The page from the tables measured so far (in the order of :data:`SECTIONS`); ``sizes``
    is the :class:`~.config.Plan` as a dict."""
    parts = [_INTRO]
    if quick:
        parts.append(
            "**This is a `--quick` run: the sizes are the test's, not the figures to cite.**\n"
        )
    size_of = {"input_noise": "noise", "costs": "cost"}
    for name, (experiment, title, text) in SECTIONS.items():
        if name not in tables:
            continue
        size = sizes[size_of.get(experiment, experiment)]
        took = f", {seconds[experiment]:.0f} s for the experiment" if experiment in seconds else ""
        parts.append(
            f"## {title}\n\n{text}\n\nSize: `{size}`{took}. "
            f"Rerun: `{COMMAND} --only {experiment}`.\n\n{tables[name].markdown()}\n"
        )
    return "\n".join(parts)
