"""First- against zero-order hold in the PCE discretization: ``python tools/compare_holds.py``.

Noise-free default terrain and speed, linear damper 7000 N*s/m (the paper's Figs. 5-6
setting), 300 s, 2 seeds x 4 corners, S = 7. Prints the mass and damping error of each
hold, averaged over the last 100 s (so the MIT rule's wander does not decide it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from can_mass._blas import limit_blas_threads

limit_blas_threads()

from can_mass.estimation import PceConfig, PceEstimator  # noqa: E402
from can_mass.sim import Scenario, simulate_many  # noqa: E402


def main() -> int:
    runs = simulate_many(
        [
            Scenario(
                model="quarter-car", seed=s, noise_std=0.0, damper="linear", linear_damping=7000.0
            )
            for s in (0, 1)
        ]
    )
    zu = np.concatenate([r.zu_dd for r in runs], axis=1)
    zs = np.concatenate([r.zs_dd for r in runs], axis=1)
    tail = slice(-20000, None)
    print("hold  mass error [%] median (worst)   damping error [%] median (worst)")
    for hold in ("foh", "zoh"):
        res = PceEstimator(PceConfig(hold=hold), count=zu.shape[1]).run(zu, zs)
        m = 100 * (res.mass[tail].mean(axis=0) / 803.0 - 1)
        b = 100 * (res.damping[tail].mean(axis=0) / 7000.0 - 1)
        wm, wb = m[np.argmax(np.abs(m))], b[np.argmax(np.abs(b))]
        print(f"{hold}   {np.median(m):+6.2f} ({wm:+6.2f})                "
              f"{np.median(b):+6.2f} ({wb:+6.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
