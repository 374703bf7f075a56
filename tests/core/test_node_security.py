"""Issue 21, commands: one CMAC per frame, rate-limited refusals, the accepted freshness
saved before a command is obeyed, and an acknowledgement for every command judged.

Each test here fails on main before issue 21: main tried 16 freshness candidates per
forged frame (a ``cryptography`` import in each), had no rate limit, kept the accepted
freshness only in the 5 s state save, and answered no command.
"""

import can
import numpy as np
import pytest

from can_mass.core.node import CMD_CHECK_BURST, CMD_CHECKS_PER_S, EstimatorNode
from can_mass.core.state import AcceptedFreshnessFile
from can_mass.errors import StateFileError
from can_mass.services.command_sender import command_frame
from can_mass.wire import secoc
from can_mass.wire.codec import FrameChecker
from can_mass.wire.dbc import ESTIMATOR_CMD_ACK_ID, ESTIMATOR_CMD_ID, Command
from can_mass.wire.e2e import e2e_crc
from can_mass.wire.secoc import FRESHNESS_WINDOW, CmdResult

pytest.importorskip("cryptography")

KEY = bytes(range(16))


def _forged_commands(n, rate_hz, seed=21):
    """``n`` EstimatorCmd frames whose E2E and ranges pass and whose MAC is random,
    ``rate_hz`` per second of node time: what defect 1's attacker sent."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        data = bytearray(rng.integers(0, 256, 8, dtype=np.uint8).tobytes())
        data[1] = (i % 15) | (int(rng.integers(1, 4)) << 4)  # a new counter, a command
        data[2] = int(rng.integers(1, 16))  # CornerMask 1..15, Reserved 0
        data[0] = e2e_crc(ESTIMATOR_CMD_ID, data)
        msg = can.Message(arbitration_id=ESTIMATOR_CMD_ID, is_extended_id=False, data=bytes(data))
        out.append((i / rate_hz, msg))
    return out


def _acks(frames):
    checker = FrameChecker(ids=[ESTIMATOR_CMD_ACK_ID])
    return [checker.check(f).values for f in frames if f.arbitration_id == ESTIMATOR_CMD_ACK_ID]


def test_a_flood_of_forged_commands_costs_a_bounded_number_of_cmacs(monkeypatch):
    """Defect 1: 10^4 forged frames/s for 3 s of node time. Main computed 16 CMACs for
    each (480 000, ~1.2 ms per frame); now at most two per frame the budget lets through,
    and the rest are dropped unchecked, counted in RejectedCmds."""
    cmacs = 0
    tag = secoc.KeyedCmac.tag

    def counted(self, data):
        nonlocal cmacs
        cmacs += 1
        return tag(self, data)

    monkeypatch.setattr(secoc.KeyedCmac, "tag", counted)
    node = EstimatorNode(command_key=KEY)
    flood = _forged_commands(30_000, 10_000.0)
    out = []
    for now, frame in flood:
        out += node.receive(frame, now)
    seconds = flood[-1][0]
    checked = CMD_CHECK_BURST + CMD_CHECKS_PER_S * seconds
    assert cmacs <= 2 * (checked + 1)
    assert node.pipeline.counters.commands == 0
    assert node.diag_counters()["RejectedCmds"] == len(flood)
    assert node.rate_limited_cmds >= len(flood) - checked - 1
    acks = _acks(out)
    # Each check is acknowledged; the rate-limited ones once a second, not 10^4 times.
    assert len(acks) <= checked + seconds + 2
    assert {a["Result"] for a in acks} == {CmdResult.BAD_MAC, CmdResult.RATE_LIMITED}
    # One second after the flood the genuine sender is heard again, with one CMAC.
    ok = command_frame(Command.HOLD, 0b0001, 1, key=KEY, freshness=1)
    before = cmacs
    (ack,) = _acks(node.receive(ok, seconds + 1.0))
    assert ack["Result"] == CmdResult.ACCEPTED and node.pipeline.counters.commands == 1
    assert cmacs - before == 1


def test_the_freshness_is_rebuilt_from_trunc_and_counter_with_one_cmac():
    auth = secoc.CommandAuthenticator(KEY, last_freshness=1000)
    for ahead in (1, 255, 256, 1283, FRESHNESS_WINDOW):
        f = 1000 + ahead
        frame = command_frame(Command.RESET, 15, f % 15, key=KEY, freshness=f)
        assert secoc.rebuilt_freshness(1000, frame.data[3], frame.data[1] & 0x0F) == f
        assert auth.check(frame.data) == (CmdResult.ACCEPTED, f)
    # At or below the last accepted: STALE, not obeyed; beyond the window: BAD_MAC.
    old = command_frame(Command.RESET, 15, 999 % 15, key=KEY, freshness=999)
    assert auth.check(old.data).result is CmdResult.STALE
    far = 1001 + FRESHNESS_WINDOW
    beyond = command_frame(Command.RESET, 15, far % 15, key=KEY, freshness=far)
    assert auth.check(beyond.data).result is CmdResult.BAD_MAC


def test_the_accepted_freshness_is_saved_before_the_command_is_obeyed(tmp_path):
    """Defect 2: main saved it with the 5 s state only, so a kill -9 in between and the
    same frame replayed was obeyed again; and a fresh state started it at 0."""
    file = AcceptedFreshnessFile(tmp_path / "fresh.json")
    file.save(0)
    node = EstimatorNode(command_key=KEY)
    node.authenticator.accept(file.load())
    seen = []

    def save(value):
        # The command is not obeyed yet when its freshness is saved.
        seen.append((value, node.pipeline.counters.commands))
        file.save(value)

    node.save_freshness = save
    hold = command_frame(Command.HOLD, 0b0001, 7, key=KEY, freshness=7)
    node.receive(hold, 0.0)
    assert seen == [(7, 0)] and node.pipeline.counters.commands == 1
    assert file.load() == 7
    # A daemon killed at once, restarted with no state at all: the file alone refuses it.
    again = EstimatorNode(command_key=KEY)
    again.authenticator.accept(file.load())
    (ack,) = _acks(again.receive(hold, 1.0))
    assert ack["Result"] == CmdResult.STALE and again.pipeline.counters.commands == 0
    assert ack["LastFreshness"] == 7


def test_a_command_whose_freshness_cannot_be_saved_is_not_obeyed():
    node = EstimatorNode(command_key=KEY)

    def broken(value):
        raise StateFileError("cannot save state to /x: No space left on device")

    node.save_freshness = broken
    (ack,) = _acks(node.receive(command_frame(Command.RESET, 15, 1, key=KEY, freshness=1), 0.0))
    assert ack["Result"] == CmdResult.NOT_SAVED
    assert node.pipeline.counters.commands == 0 and node.authenticator.last_freshness == 0


def test_every_judged_command_is_acknowledged_with_the_reason():
    """Defect 6: a refused sender learnt nothing; now the ack says why."""
    keyed, blind = EstimatorNode(command_key=KEY), EstimatorNode()
    first = command_frame(Command.HOLD, 0b0010, 5, key=KEY, freshness=5)
    other_key = command_frame(Command.HOLD, 0b0010, 6, key=bytes(16), freshness=6)
    results = [_acks(keyed.receive(f, 0.0))[0] for f in (first, other_key)]
    assert [r["Result"] for r in results] == [CmdResult.ACCEPTED, CmdResult.BAD_MAC]
    assert results[0]["CmdCounter"] == 5 and results[0]["CmdCommand"] == Command.HOLD
    assert results[0]["CmdFreshnessTrunc"] == 5 and results[1]["LastFreshness"] == 5
    (no_key,) = _acks(blind.receive(first, 0.0))
    assert no_key["Result"] == CmdResult.NO_KEY
    # An ICD v1 bench daemon (--insecure-commands) stays as it was: no acknowledgement.
    assert EstimatorNode(insecure_commands=True).receive(first, 0.0) == []


def test_past_the_budget_a_forged_command_is_counted_but_not_decoded():
    """Issue 21's live flood: past the check budget a forged command's E2E is checked
    and counted (RxFrames, and a bad CRC as CrcErrors), but it is not decoded: the
    checker's full check runs for the budget's frames and one a second for the
    RATE_LIMITED acknowledgement only."""
    node = EstimatorNode(command_key=KEY)
    full_checks = 0
    check = node.checker.check

    def counted(msg):
        nonlocal full_checks
        full_checks += 1
        return check(msg)

    node.checker.check = counted
    flood = _forged_commands(20_000, 10_000.0)
    bad_crc = 0
    for i, (now, frame) in enumerate(flood):
        if i % 100 == 50:  # a broken frame among them: counted as what it is
            frame.data[0] ^= 0xFF
            bad_crc += 1
        node.receive(frame, now)
    seconds = flood[-1][0]
    checked = CMD_CHECK_BURST + CMD_CHECKS_PER_S * seconds
    assert full_checks <= checked + bad_crc + seconds + 2
    counters = node.diag_counters()
    assert counters["RxFrames"] == len(flood)
    assert counters["CrcErrors"] == bad_crc
    assert counters["RejectedCmds"] == len(flood)
    assert node.cmd_results["rate_limited"] >= len(flood) - bad_crc - checked - 1
    assert node.pipeline.counters.commands == 0
