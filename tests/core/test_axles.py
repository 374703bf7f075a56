"""--model corner on a vehicle whose axles differ: a batch of two per axle behind one of four."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from can_mass.commands._options import add_estimator_options, pipeline_config_from_args
from can_mass.core.axles import AxlePair
from can_mass.core.pipeline import EstimatorPipeline, PipelineConfig, corner_estimators
from can_mass.errors import StateFileError
from can_mass.estimation import PceMlConfig, PceMlEstimator
from can_mass.vehicles import VehicleProfile

TRUCK = VehicleProfile.named("truck")


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_estimator_options(parser)
    return parser.parse_args(argv)


def test_the_truck_gets_each_axles_spring_rate_and_the_hmmwv_one_batch_as_before():
    truck = pipeline_config_from_args(_args("--vehicle", "truck", "--model", "corner"))
    assert truck.estimator.spring_stiffness == 110000.0
    assert truck.rear_estimator is not None and truck.rear_estimator.spring_stiffness == 210000.0
    assert isinstance(corner_estimators(truck), AxlePair)
    hmmwv = pipeline_config_from_args(_args("--model", "corner"))
    # The configuration (and state fingerprint) of the per-corner PCE-ML before issue 19, but
    # for the profile's tolerance in its published std (issue 20), which leaves the
    # fingerprint as it was.
    tolerance = VehicleProfile.named("hmmwv").mass_scale_tolerance(0)
    assert hmmwv == PipelineConfig(estimator=PceMlConfig(mass_scale_tolerance=tolerance))
    assert hmmwv.fingerprint() == PipelineConfig(estimator=PceMlConfig()).fingerprint()
    assert isinstance(corner_estimators(hmmwv), PceMlEstimator)
    # An option given wins over the profile, on both axles.
    given = pipeline_config_from_args(
        _args("--vehicle", "truck", "--model", "corner", "--spring-stiffness", "9e4")
    )
    assert given.estimator.spring_stiffness == 9e4 and given.rear_estimator is None


def test_each_axle_estimates_as_its_own_batch_would_and_its_state_round_trips():
    front = PceMlConfig().for_vehicle(TRUCK, 0)
    rear = PceMlConfig().for_vehicle(TRUCK, 1)
    rng = np.random.default_rng(3)
    zu, zs = rng.normal(0, 3, (600, 4)), rng.normal(0, 1, (600, 4))
    pair = AxlePair(front, rear)
    alone = PceMlEstimator(rear, count=2)
    pair.run(zu[:400], zs[:400])
    alone.run(zu[:400, 2:], zs[:400, 2:])
    for k in range(400, 600):
        pair.step(zu[k], zs[k])
        alone.step(zu[k, 2:], zs[k, 2:])
    np.testing.assert_array_equal(pair.mass[2:], alone.mass)
    np.testing.assert_array_equal(pair.mass_std[2:], alone.mass_std)
    assert pair.ready.shape == (4,) and pair.damping_ext.shape == (4,)
    again = AxlePair(front, rear)
    again.load_state_dict(pair.state_dict())
    np.testing.assert_array_equal(again.mass, pair.mass)


def test_a_pipeline_on_the_truck_saves_and_loads_its_per_axle_state():
    config = pipeline_config_from_args(_args("--vehicle", "truck", "--model", "corner"))
    pipeline = EstimatorPipeline(config)
    state = pipeline.state_dict()
    assert state["estimator"]["kind"] == "AxlePair"
    EstimatorPipeline(config).load_state_dict(state)
    with pytest.raises(StateFileError, match="configuration"):
        EstimatorPipeline(PipelineConfig(estimator=PceMlConfig())).load_state_dict(state)
