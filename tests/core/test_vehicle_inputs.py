"""The node on a vehicle's own frames (issue 22): the same samples as the ICD's, resampled
by timestamp; the vehicle DBC's faults in EstimatorDiag; the bus filters; one channel."""

from pathlib import Path

import can
import numpy as np
import pytest

from can_mass import ConfigError, VehicleProfile
from can_mass.core.node import EstimatorNode, NodeOptions
from can_mass.core.vehicle_inputs import VehicleInputAdapter
from can_mass.sim import TS, Scenario, simulate
from can_mass.wire.vehicle_signals import VehicleFrameEncoder

EXAMPLE = Path(__file__).parents[2] / "can_mass" / "vehicles" / "examples" / "truck.toml"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The example truck with its sensors at 100 Hz instead of 200 Hz (GenMsgCycleTime)."""
    folder = tmp_path_factory.mktemp("truck100")
    dbc = (EXAMPLE.parent / "truck.dbc").read_text()
    assert dbc.count(" 5;\n") == 4  # the four cycle times, and nothing else
    (folder / "truck.dbc").write_text(dbc.replace(" 5;\n", " 10;\n"))
    (folder / "truck.toml").write_text(EXAMPLE.read_text())
    profile = VehicleProfile.from_toml(folder / "truck.toml")
    assert profile.inputs is not None
    return profile.inputs


@pytest.fixture(scope="module")
def drive():
    return simulate(Scenario(duration=6.0, seed=3))


def _truck_frames(inputs, res, t0=1000.0):
    encoder = VehicleFrameEncoder(inputs, TS)
    frames = []
    for k in range(res.time.size):
        frames += encoder.frames(k, res.zs_dd[k], res.zu_dd[k], t0 + k * TS, res.present[k])
    return frames


def test_samples_at_100_hz_are_the_drives_own_and_between_them_their_interpolation(inputs, drive):
    adapter = VehicleInputAdapter(inputs)
    got = {}
    for frame in _truck_frames(inputs, drive):
        taken = adapter.receive(frame)
        assert taken is not None and taken.accepted
        for corner, index, zu, zs in taken.samples:
            got[corner, index] = (zu, zs)
    n = drive.time.size
    for c in range(4):
        ks = sorted(k for cc, k in got if cc == c)
        assert ks == list(range(n - 1))  # every grid point up to the last 100 Hz sample
        zu = np.array([got[c, k][0] for k in ks])
        zs = np.array([got[c, k][1] for k in ks])
        # Even k: a 100 Hz sample (to the truck DBC's resolution, 0.001 g and 0.0005 g).
        assert np.max(np.abs(zu[0::2] - drive.zu_dd[0 : n - 1 : 2, c])) <= 0.0049 + 1e-9
        assert np.max(np.abs(zs[0::2] - drive.zs_dd[0 : n - 1 : 2, c])) <= 0.0025 + 1e-9
        # Odd k: halfway between its neighbours.
        between = 0.5 * (zu[0:-1:2] + zu[2::2])
        assert np.allclose(zu[1:-1:2], between, atol=1e-9)


def test_the_node_estimates_from_them_and_counts_their_faults_in_estimator_diag(inputs, drive):
    node = EstimatorNode(inputs=inputs)
    frames = _truck_frames(inputs, drive)
    corrupt = frames[40]
    frames[40] = can.Message(
        timestamp=corrupt.timestamp,
        arbitration_id=corrupt.arbitration_id,
        is_extended_id=True,
        data=bytes([corrupt.data[0] ^ 1, *corrupt.data[1:]]),
    )
    for frame in frames:
        node.receive(frame, frame.timestamp)
    published = node.take_published()
    assert len(published) == pytest.approx(drive.time.size / 20, abs=2)
    diag = node.diag_counters()
    assert diag["RxFrames"] == len(frames) and diag["CrcErrors"] == 1
    assert diag["LostFrames"] == 0  # the corrupted frame filled its own counter slot
    # Its 10 ms are interpolated across (one lost frame is, MAX_GAP_PERIODS): no grid
    # point is missing, nothing left to the pipeline to bridge.
    assert node.pipeline.counters.samples == drive.time.size - 1
    assert node.pipeline.counters.bridged == 0


def test_the_node_asks_the_bus_for_the_input_messages_and_still_for_commands(inputs):
    filters = EstimatorNode(inputs=inputs).can_filters()
    extended = {f["can_id"] for f in filters if f["extended"]}
    assert extended == {0x18FF5A10, 0x18FF5A11, 0x18FF5A12, 0x18FF5A13}
    assert 0x0F0 in {f["can_id"] for f in filters if not f["extended"]}


def test_with_a_channel_the_node_drops_the_other_channels_frames(inputs, drive):
    node = NodeOptions(inputs=inputs, channel="can1").node(EstimatorNode().pipeline.config)
    frames = _truck_frames(inputs, drive)[:400]
    for i, frame in enumerate(frames):
        frame.channel = "can1" if i % 2 else "can0"
        node.receive(frame, frame.timestamp)
    assert node.other_channel_frames == 200
    assert node.diag_counters()["RxFrames"] == 200


def test_a_sped_up_sender_is_resampled_on_sample_time(inputs, drive):
    """``estimate --speedup 2`` beside ``simulate --speedup 2``: timestamps run at half."""
    frames = _truck_frames(inputs, drive)[:400]  # 1 s of sample time at 100 Hz
    for frame in frames:
        frame.timestamp = 1000.0 + (frame.timestamp - 1000.0) / 2.0
    adapter = VehicleInputAdapter(inputs, speedup=2.0)
    ks = [s[1] for f in frames for s in adapter.receive(f).samples if s[0] == 0]
    assert ks == list(range(199))
    with pytest.raises(ConfigError, match=r"input speedup 0 must be a finite number > 0"):
        VehicleInputAdapter(inputs, speedup=0)
