"""A short, derandomized run of tools/fuzz_node.py (issue 11): 10^4 fuzz frames, seed 0."""

import pytest

from tools.fuzz_node import fuzz


@pytest.mark.slow
def test_ten_thousand_fuzz_frames_find_nothing():
    pytest.importorskip("cryptography")
    report = fuzz(10_000, seed=0)
    assert report.failures == []
    assert report.fuzz_frames == 10_000
    # The fuzz reached every guard, and estimates were there to be corrupted.
    diag = report.diag
    for name in ("CrcErrors", "WrongDlc", "OutOfRange", "RejectedCmds", "SecondSender"):
        assert diag[name] > 0, name
    assert report.estimates > 500
