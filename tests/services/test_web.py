"""The live web view's server without a browser: its address option, the rule that picks
what is drawn with a band, the bounded history, the event stream over real HTTP, and
``can-mass gateway --web`` as a process on the loopback bus."""

from __future__ import annotations

import json
import urllib.request

import cantools
import pytest

from can_mass.errors import ConfigError
from can_mass.services.web import LiveFeed, LiveServer, banded_signals, parse_address
from can_mass.wire.codec import Encoder
from can_mass.wire.dbc import MASS_EST_NAMES, EstStatus, load_database
from tests.support import BusProcess, can_mass, http_get, stop


def _mass_est(encoder: Encoder, corner: int, mass: float, std: float = 4.2, status=None):
    values = {
        "EstStatus": EstStatus.CONVERGED if status is None else status,
        "SprungMass": mass,
        "Damping": 3500,
        "MassStd": std,
    }
    return encoder.encode(MASS_EST_NAMES[corner], values)


@pytest.mark.parametrize(
    ("text", "address"),
    [
        ("127.0.0.1:8765", ("127.0.0.1", 8765)),
        ("0.0.0.0:80", ("0.0.0.0", 80)),
        (":9000", ("127.0.0.1", 9000)),
        ("[::1]:8765", ("::1", 8765)),
        ("localhost", ("localhost", 8765)),
    ],
)
def test_a_web_address_is_host_and_port(text, address):
    assert parse_address(text) == address


@pytest.mark.parametrize("text", ["127.0.0.1:http", "127.0.0.1:70000", "127.0.0.1:-1"])
def test_a_web_address_with_a_bad_port_is_refused_by_name(text):
    with pytest.raises(ConfigError, match=r"--web .*port .* is not a number in 0..65535"):
        parse_address(text)


def test_bands_are_found_by_name_so_a_new_message_is_drawn_without_code():
    db = load_database()
    assert banded_signals(db.get_message_by_name("MassEst_FL")) == {"SprungMass": "MassStd"}
    assert banded_signals(db.get_message_by_name("VehicleMass")) == {"TotalMass": "TotalMassStd"}
    assert banded_signals(db.get_message_by_name("EstimatorDiag")) == {}
    new = cantools.database.load_string(
        'VERSION ""\nBU_: MASS_EST\nBO_ 785 VehicleCG: 8 MASS_EST\n'
        ' SG_ CgX : 0|16@1- (0.001,0) [-10|10] "m" Vector__XXX\n'
        ' SG_ CgXStd : 16|16@1+ (0.001,0) [0|10] "m" Vector__XXX\n'
        ' SG_ CgY : 32|16@1- (0.001,0) [-10|10] "m" Vector__XXX\n',
        database_format="dbc",
    )
    assert banded_signals(new.get_message_by_name("VehicleCG")) == {"CgX": "CgXStd"}


def test_the_feed_keeps_only_its_window_and_hands_each_page_what_is_new():
    feed = LiveFeed(window_s=5.0)
    enc = Encoder()
    for n in range(400):  # 40 s of sample time of the front left corner
        feed.on_message_received(_mass_est(enc, 0, 800.0 + n / 10))
    upto, everything = feed.delta(0)
    points = everything["series"]["MassEst_FL.SprungMass"]
    assert len(points) == 51  # 5 s at 10 frames/s, both ends
    assert points[-1] == [39.9, 839.9, 4.2, "CONVERGED"]
    assert everything["messages"]["MassEst_FL"]["SprungMass"] == 839.9
    feed.on_message_received(_mass_est(enc, 0, 700.0, status=EstStatus.HOLD))
    _, new = feed.delta(upto)
    assert new["series"] == {"MassEst_FL.SprungMass": [[40.0, 700.0, 4.2, "HOLD"]]}
    assert list(new["messages"]) == ["MassEst_FL"]
    assert feed.delta(upto + 1)[1]["series"] == {}


def test_the_event_stream_starts_with_the_schema_and_pushes_each_update():
    feed = LiveFeed(window_s=60.0)
    enc = Encoder()
    server = LiveServer(feed, "127.0.0.1", 0)
    with server, urllib.request.urlopen(server.url + "events", timeout=10) as stream:
        assert stream.headers["Content-Type"].startswith("text/event-stream")
        name, init = _event(stream)
        assert name == "init" and init["corners"] == list(MASS_EST_NAMES)
        assert init["schema"]["MassEst_FL"]["signals"]["SprungMass"] == {
            "unit": "kg",
            "decimals": 1,
        }
        feed.on_message_received(_mass_est(enc, 2, 1234.5))
        feed.publish()
        name, update = _event(stream)
        assert name == "update"
        assert update["messages"]["MassEst_RL"]["SprungMass"] == 1234.5
        assert update["series"]["MassEst_RL.SprungMass"] == [[0.0, 1234.5, 4.2, "CONVERGED"]]
    assert feed.closed


def _event(stream) -> tuple[str, dict]:
    name, data = "", ""
    for raw in stream:
        line = raw.decode().rstrip("\n")
        if line.startswith("event: "):
            name = line[7:]
        elif line.startswith("data: "):
            data = line[6:]
        elif not line and data:
            return name, json.loads(data)
    raise AssertionError("the stream ended")


def test_gateway_web_serves_the_page_of_the_bus_it_reads():
    with BusProcess() as bus:
        gateway = can_mass(
            "gateway", "--interface", "remote", "--channel", bus.url, "--web", "127.0.0.1:0"
        )
        try:
            lines = []  # it says where it reads, then where it serves
            while gateway.stderr and len(lines) < 5 and "live web view at" not in "".join(lines):
                lines.append(gateway.stderr.readline())
            line = lines[-1] if lines else ""
            assert "live web view at http://127.0.0.1:" in line, lines
            url = line.rsplit(" ", 1)[1].strip()
            status, page = http_get(url)
            assert status == 200 and "<title>can-mass live</title>" in page
            status, state = http_get(url + "state.json")
            assert status == 200 and json.loads(state)["frames"]["accepted"] == 0
        finally:
            code, _, err = stop(gateway)
    assert code == 0, err


def test_with_an_estimate_key_the_page_gets_only_cycles_whose_estimate_auth_is_right():
    from can_mass.services.gateway import GatewayView  # noqa: PLC0415
    from can_mass.wire.secoc import EstimateSigner, EstimateVerifier  # noqa: PLC0415

    key = bytes(range(16))
    feed = LiveFeed(GatewayView(keep_history=False, verifier=EstimateVerifier(key)))
    enc, signer, forger = Encoder(), EstimateSigner(key), EstimateSigner(bytes(16))

    def cycle(sign, mass):
        frame = _mass_est(enc, 0, mass)
        trunc, mac = sign.sign([(frame.arbitration_id, bytes(frame.data))])
        feed.on_message_received(frame)
        held = "MassEst_FL" not in feed.delta(0)[1]["messages"]
        auth = {"Reserved": 0, "FreshnessTrunc": trunc, "Mac": mac}
        feed.on_message_received(enc.encode("EstimateAuth", auth))
        return held

    assert cycle(signer, 811.1)  # held until its EstimateAuth
    cycle(forger, 999.9)
    _, state = feed.delta(0)
    assert state["messages"]["MassEst_FL"]["SprungMass"] == 811.1  # the forged cycle is not
    assert state["series"]["MassEst_FL.SprungMass"] == [[0.0, 811.1, 4.2, "CONVERGED"]]
    assert state["trust"] == {
        "verified": True,
        "cycles": 1,
        "refused": {"forged": 1},
        "latest": "EstimateAuth forged: cycle not shown",
    }
