"""The estimation methods a user chooses between, by name, and the estimator of a configuration.

``ml`` (the default) is the PCE maximum likelihood of :mod:`.pce_ml`; ``paper`` is the paper's
MIT rule (:mod:`.pce`), kept exactly for reproduction.
"""

from __future__ import annotations

from can_mass.errors import ConfigError

from .base import Estimator
from .pce import PceConfig, PceEstimator
from .pce_ml import PceMlConfig, PceMlEstimator

#: Method name -> (configuration class, estimator class); the first is the default.
METHODS: dict[str, tuple[type, type]] = {
    "ml": (PceMlConfig, PceMlEstimator),
    "paper": (PceConfig, PceEstimator),
}
DEFAULT_METHOD = "ml"

EstimatorConfigs = PceMlConfig | PceConfig


def estimator_for(config: EstimatorConfigs, count: int) -> Estimator:
    """The estimator (batch of ``count``) that a configuration configures."""
    for config_class, estimator_class in METHODS.values():
        if type(config) is config_class:
            estimator: Estimator = estimator_class(config, count=count)
            return estimator
    raise ConfigError(f"no estimation method takes a {type(config).__name__}")


def method_of(config: EstimatorConfigs) -> str:
    """The method name of a configuration (``ml`` or ``paper``)."""
    for name, (config_class, _) in METHODS.items():
        if type(config) is config_class:
            return name
    raise ConfigError(f"no estimation method takes a {type(config).__name__}")


def describe(config: EstimatorConfigs) -> str:
    """One line for people: which estimator ``config`` makes, with what sets it apart.

    What ``can-mass estimate`` says when it starts, and the demo repeats: so a banner
    never names another estimator than the one that runs.
    """
    lo, hi = config.mass_range
    if isinstance(config, PceConfig):
        g1, g2 = config.gains
        return (
            f"the paper's PCE with its MIT rule (--method paper), S = {config.order}, "
            f"gains {g1:g} {g2:g}, prior {lo:g}-{hi:g} kg"
        )
    return (
        f"PCE-ML (--method {method_of(config)}): the likelihood's global maximum over the "
        f"prior {lo:g}-{hi:g} kg, the damper's two branches"
    )
