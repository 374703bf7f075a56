"""The README's example of the pytest plugin (can_mass.testing): a HIL test in a few lines."""

import pytest

from can_mass.core.pipeline import PipelineConfig
from can_mass.estimation import PceMlConfig

# Only needed where can-mass is not installed: installed, pytest loads the plugin itself.
pytest_plugins = ["can_mass.testing"]

MASSES = (803.0, 880.0, 1100.0, 1250.0)  # kg: FL, FR, RL, RR


@pytest.fixture
def can_mass_config():
    # The per-corner estimator (`can-mass estimate --model corner`) for four quarter cars.
    return PipelineConfig(estimator=PceMlConfig())


def test_the_daemon_learns_each_corners_mass(can_mass_daemon, can_mass_simulator, can_mass_bus):
    can_mass_simulator.drive(
        duration=60.0, masses=MASSES, model="quarter-car", speedup=20.0, wait=False
    )
    can_mass_bus.wait_for(
        lambda view: all(t.status[-1:] == ["CONVERGED"] for t in view.traces),
        sample_time_s=60.0,  # within the drive: its sample time, not the wall clock's
    )
    for estimate, truth in zip(can_mass_bus.view.corners, MASSES, strict=True):
        assert abs(estimate["SprungMass"] / truth - 1) < 0.10
