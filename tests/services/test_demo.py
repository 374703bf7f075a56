"""The demo's closing figures: what counts as an estimate, and why frames were lost."""

from can_mass.core.node import EstimatorNode
from can_mass.services.demo import fresh_points, lost_frames_line
from can_mass.services.gateway import CornerTrace, GatewayView
from can_mass.wire.dbc import MASS_EST_IDS


def test_only_fresh_published_values_are_the_estimate():
    trace = CornerTrace(
        times=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
        mass=[None, 1008.0, 812.0, 805.0, 1800.0, None],
        status=["INIT", "DEGRADED", "CONVERGING", "CONVERGED", "DEGRADED", "FAULT"],
    )
    assert fresh_points(trace) == [2, 3]


def _view_of(frames):
    view = GatewayView()
    for msg in frames:
        view.receive(msg)
    return view


def test_the_lost_frames_line_says_the_daemon_held_them_back(frames):
    node = EstimatorNode(keep_published=False)
    sent = [out for msg in frames[: 20 * 800] for out in node.receive(msg, msg.timestamp)]
    fl = [m for m in sent if m.arbitration_id == MASS_EST_IDS[0]]
    kept = [m for m in sent if m not in fl[10:13]]  # three FL frames never sent
    view = _view_of(kept)
    assert view.checker.total.lost == 3
    line = lost_frames_line(view, held_back=3, speedup=3.0)
    assert line.startswith("gateway: 3 estimate frames counted lost: the daemon held back 3")
    assert "lost on the bus" not in line
    assert lost_frames_line(view, held_back=1, speedup=3.0).endswith("; 2 lost on the bus")
    assert lost_frames_line(_view_of(sent), held_back=5, speedup=3.0) == (
        "gateway: no estimate frame lost"
    )
