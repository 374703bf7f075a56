"""Per-corner estimation on a vehicle whose axles differ: one estimator batch per axle.

``--model corner`` runs the per-corner estimator of each corner with the spring rate of its
own axle (:meth:`~can_mass.estimation.base.CornerModelConfig.for_vehicle`). On a vehicle
whose axles are alike (the hmmwv of Table I) that is one batch of four, as before issue 19.
On one whose axles differ (the example truck: 110 and 210 kN/m) the configurations differ,
and :class:`AxlePair` runs a batch of two per axle behind the one face of a batch of four
that the pipeline drives: FL, FR from the front batch, RL, RR from the rear one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from can_mass.errors import StateFileError
from can_mass.estimation import estimator_for
from can_mass.estimation.base import EstimateRun, Estimator, as_mask, as_series_pair
from can_mass.estimation.methods import EstimatorConfigs

#: The corners of each batch: front FL, FR; rear RL, RR.
_AXLE_CORNERS = (slice(0, 2), slice(2, 4))
#: The per-corner arrays an estimator may have besides the protocol's (PCE-ML's).
_OPTIONAL = ("ready", "excited", "out_of_prior", "damping_ext", "damping_cmp", "noise_std")


class AxlePair:
    """Two per-corner batches of two (front, rear) seen as one batch of four corners."""

    def __init__(self, front: EstimatorConfigs, rear: EstimatorConfigs) -> None:
        self.batches: tuple[Estimator, Estimator] = (
            estimator_for(front, 2),
            estimator_for(rear, 2),
        )

    def __getattr__(self, name: str) -> Any:
        # The optional arrays, joined: only where both batches have them (the same method).
        if name in _OPTIONAL:
            parts = [getattr(batch, name) for batch in self.batches]
            return np.concatenate(parts)
        raise AttributeError(name)

    @property
    def count(self) -> int:
        return 4

    @property
    def sample_time(self) -> float:
        return float(self.batches[0].config.sample_time)  # type: ignore[attr-defined]

    def _joined(self, name: str) -> Any:
        return np.concatenate([getattr(batch, name) for batch in self.batches])

    @property
    def mass(self) -> Any:
        return self._joined("mass")

    @property
    def damping(self) -> Any:
        return self._joined("damping")

    @property
    def mass_std(self) -> Any:
        return self._joined("mass_std")

    @property
    def converged(self) -> Any:
        return self._joined("converged")

    def step(self, zu_dd: ArrayLike, zs_dd: ArrayLike, adapt: ArrayLike | None = None) -> None:
        """One sample of the four corners [m/s^2], (4,); ``adapt`` as the protocol's."""
        zu, zs = np.asarray(zu_dd, dtype=float), np.asarray(zs_dd, dtype=float)
        gate = None if adapt is None else as_mask(adapt, 4, "adapt mask")
        for batch, part in zip(self.batches, _AXLE_CORNERS, strict=True):
            batch.step(zu[part], zs[part], adapt=None if gate is None else gate[part])

    def run(self, zu_dd: ArrayLike, zs_dd: ArrayLike) -> EstimateRun:
        """A record (T, 4) through both batches; the estimates joined, (T, 4) each."""
        zu, zs = as_series_pair(zu_dd, zs_dd, 4)
        runs = [
            batch.run(zu[:, part], zs[:, part])
            for batch, part in zip(self.batches, _AXLE_CORNERS, strict=True)
        ]

        def joined(name: str) -> Any:
            parts = [getattr(run, name) for run in runs]
            return None if any(p is None for p in parts) else np.concatenate(parts, axis=1)

        return EstimateRun(
            mass=joined("mass"),
            damping=joined("damping"),
            mass_std=joined("mass_std"),
            damping_ext=joined("damping_ext"),
            damping_cmp=joined("damping_cmp"),
        )

    def _masked(self, method: str, mask: ArrayLike | None) -> None:
        sel = as_mask(mask, 4, "mask") if mask is not None else np.ones(4, dtype=bool)
        for batch, part in zip(self.batches, _AXLE_CORNERS, strict=True):
            if sel[part].any():
                getattr(batch, method)(sel[part])

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Corners back to their prior (all, or where ``mask``)."""
        self._masked("reset", mask)

    def restart_filter(self, mask: ArrayLike | None = None) -> None:
        """Restart the corners' filters, keeping what was learned."""
        self._masked("restart_filter", mask)

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": "AxlePair",
            "front": self.batches[0].state_dict(),
            "rear": self.batches[1].state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if not isinstance(state, Mapping) or state.get("kind") != "AxlePair":
            raise StateFileError("state is not a per-axle estimator state")
        self.batches[0].load_state_dict(state["front"])
        self.batches[1].load_state_dict(state["rear"])


__all__ = ["AxlePair"]
