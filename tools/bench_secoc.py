"""What a forged EstimatorCmd costs the node, before and after issue 21 (side by side).

    python tools/bench_secoc.py

Before: each frame tried 16 freshness candidates, each building its CMAC with an import
(``main``'s ``secoc.mac``, rebuilt here as it was). After: the keyed CMAC context is kept
(one copy per MAC), the freshness is rebuilt once (at most two CMACs for a refused
frame), and past the node's check budget a frame is dropped unchecked. Best of 5 runs
each, on this machine, in one process; the ratios hold on a loaded machine, the
microseconds do not.
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from can_mass.core.node import EstimatorNode
from can_mass.wire.dbc import ESTIMATOR_CMD_ID
from can_mass.wire.secoc import EstimateSigner, EstimateVerifier, KeyedCmac
from tools.fuzz_node import forged_command

KEY = bytes(range(16))
#: Candidates main tried per frame.
OLD_WINDOW = 16


def old_mac(key: bytes, auth_payload: bytes, freshness: int) -> int:
    """``secoc.mac`` as main had it: the CMAC class imported and keyed at every call."""
    from cryptography.hazmat.primitives.ciphers.algorithms import AES  # noqa: PLC0415
    from cryptography.hazmat.primitives.cmac import CMAC  # noqa: PLC0415

    c = CMAC(AES(key))
    c.update(ESTIMATOR_CMD_ID.to_bytes(2, "big") + auth_payload + freshness.to_bytes(8, "big"))
    return int.from_bytes(c.finalize()[:4], "little")


def best_us(fn, number: int) -> float:
    return 1e6 * min(timeit.repeat(fn, number=number, repeat=5)) / number


def main() -> int:
    rng = np.random.default_rng(0)
    frames = [forged_command(rng, k, 0.0) for k in range(4096)]
    keyed = KeyedCmac(KEY)
    msg = bytes(12)
    it = iter(range(1 << 62))

    def old_verify() -> None:
        data = frames[next(it) % len(frames)].data
        for k in range(OLD_WINDOW):
            old_mac(KEY, bytes(data[1:3]), data[3] + 256 * k)

    node_open = EstimatorNode(command_key=KEY)
    clock = [0.0]

    def checked() -> None:
        # One frame a second of node time: always within the check budget (2 CMACs).
        clock[0] += 1.0
        node_open.receive(frames[next(it) % len(frames)], clock[0])

    node_flooded = EstimatorNode(command_key=KEY)

    def limited() -> None:
        # 10^4 frames per second of node time: past the budget, dropped unchecked.
        clock[0] += 1e-4
        node_flooded.receive(frames[next(it) % len(frames)], clock[0])

    cycle = [(0x300 + k, bytes(range(k, k + 8))) for k in range(4)] + [(0x310, bytes(8))]
    ticks = iter(range(1 << 62))
    signer = EstimateSigner(KEY, lambda: next(ticks))
    verifier = EstimateVerifier(KEY, lambda: 10**9, tolerance=1 << 62)

    figures = {
        "old mac() per call (import + key schedule + CMAC)": best_us(
            lambda: old_mac(KEY, b"ab", 5), 2000
        ),
        "raw CMAC from the kept context (KeyedCmac.tag)": best_us(lambda: keyed.tag(msg), 20000),
        "old: one forged frame, 16 candidates": best_us(old_verify, 200),
        "new: one forged frame within the check budget": best_us(checked, 5000),
        "new: one forged frame past the budget (a flood)": best_us(limited, 20000),
        "EstimateAuth: one estimate cycle signed (5 frames)": best_us(
            lambda: signer.sign(cycle), 20000
        ),
        "EstimateAuth: one forged cycle verified by the gateway": best_us(
            lambda: verifier.verify(cycle, 0, 0), 20000
        ),
    }
    for what, us in figures.items():
        print(f"bench_secoc: {what}: {us:.2f} us")
    old = figures["old: one forged frame, 16 candidates"]
    within = figures["new: one forged frame within the check budget"]
    flood = figures["new: one forged frame past the budget (a flood)"]
    # At 10^4 frames/s, x us per frame is x % of a core.
    print(
        f"bench_secoc: a forged frame costs {old / within:.0f}x less within the budget, "
        f"{old / flood:.0f}x less in a flood; 10^4 forged frames/s cost the node "
        f"{flood:.1f} % of a core (main: {old:.0f} %)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
