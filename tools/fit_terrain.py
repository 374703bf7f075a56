"""Regenerate can_mass/sim/data/terrain_ar8.json: the default ARIMA(8,1,0) terrain model.

Procedure (docs/simulator.md): draw a long profile (2^22 samples at ds) whose
increments have the PSD of ISO 8608 ``Gd(n) = Gd(n0) (n/n0)^-2`` (n0 = 0.1
cycles/m, Gd(n0) = 1e-6 m^3) times a Butterworth tire-enveloping low-pass, fit
AR(8) to the increments by Yule-Walker, check stability, and write the
coefficients with their provenance.

Usage::

    python tools/fit_terrain.py [--cutoff 2.2] [--ds 0.02] [--seed 2009] [--out PATH]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass.sim.terrain import (
    ar_roots,
    fit_ar_model,
    psd_fit_error_db,
)

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "can_mass" / "sim" / "data" / "terrain_ar8.json"

#: Tire-enveloping cut-off [cycles/m] of the calibrated default (docs/simulator.md).
DEFAULT_CUTOFF = 2.2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--order", type=int, default=8, help="AR order (default 8)")
    parser.add_argument("--ds", type=float, default=0.02, help="profile spacing [m]")
    parser.add_argument(
        "--cutoff", type=float, default=DEFAULT_CUTOFF, help="enveloping cut-off n_c [cycles/m]"
    )
    parser.add_argument(
        "--envelope-order", type=int, default=2, help="Butterworth order of the enveloping low-pass"
    )
    parser.add_argument(
        "--log2-samples", type=int, default=22, help="log2 of the synthesized profile length"
    )
    parser.add_argument("--seed", type=int, default=2009, help="seed of the synthesized profile")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output JSON path")
    args = parser.parse_args(argv)

    model, u = fit_ar_model(
        np.random.default_rng(args.seed),
        order=args.order,
        ds=args.ds,
        envelope_cutoff=args.cutoff,
        envelope_order=args.envelope_order,
        n_samples=1 << args.log2_samples,
    )
    radius = float(np.max(np.abs(ar_roots(np.asarray(model.phi)))))
    err = psd_fit_error_db(model)
    text = model.to_json(
        fit={
            "method": "Yule-Walker on profile increments",
            "target": "ISO 8608 Gd(n0)(n/n0)^-2 x Butterworth envelope, n0 = 0.1 cycles/m",
            "samples": 1 << args.log2_samples,
            "seed": args.seed,
            "max_root_modulus": radius,
            "max_psd_error_db_0p05_to_5": err,
        },
        regenerate="python tools/fit_terrain.py --cutoff "
        f"{args.cutoff} --ds {args.ds} --seed {args.seed}",
    )
    args.out.write_text(text)
    print(f"phi = {np.array2string(np.asarray(model.phi), precision=6)}")
    print(f"sigma_e = {model.sigma_e:.6e} m for Gd(n0) = {model.gd0_ref:g} m^3, ds = {model.ds} m")
    print(f"largest AR root modulus = {radius:.6f} (stable: < 1)")
    print(f"largest PSD error over 0.05-5 cycles/m = {err:.3f} dB (vs. the variance {u.var():.3e})")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
