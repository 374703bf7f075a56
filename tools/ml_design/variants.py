"""The estimator variants measured against PCE-ML's defaults, built from the package's pieces.

Node counts, the errors-in-variables compensation and the crossing correction are knobs of
:class:`~can_mass.estimation.PceMlConfig`; the damping axis is not (the package places the
damping nodes in ``log b``), so :class:`LinearDampingConfig` swaps the node bank the estimator
asks its configuration for, and the whole estimator (likelihood, windows, confidence, pooling)
runs unchanged on damping nodes evenly spread in ``b``.
"""

from __future__ import annotations

from dataclasses import dataclass

from can_mass.estimation import PceMlConfig
from can_mass.estimation.collocation import NodeBank

from .nodes import node_bank


@dataclass(frozen=True)
class LinearDampingConfig(PceMlConfig):
    """PCE-ML with its damping chaos variables linear in ``b`` (``b = b0 + b1 xi``) instead of
    ``log b``: same prior box, same node counts."""

    def bank(self) -> NodeBank:
        bank = self._derived.get("bank")
        if bank is None:
            bank = node_bank(self.nodes, "linear", self)
            self._derived["bank"] = bank
        return bank


def grid_name(grid: tuple[int, ...]) -> str:
    """``(7, 4, 4)``."""
    return "(" + ", ".join(map(str, grid)) + ")"
