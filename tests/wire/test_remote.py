"""The buffered python-can-remote websocket (wire/remote.py): the library's wire format."""

import can
import pytest

pytest.importorskip("can_remote")

from can_remote.protocol import BINARY_MSG_STRUCT

from can_mass.wire.remote import client_frame, server_frames, take_message


def _msg(fid=0x0F0, data=b"\x01\x02\x03\x04\x05\x06\x07\x08", **kw):
    return can.Message(timestamp=12.5, arbitration_id=fid, is_extended_id=False, data=data, **kw)


def test_a_client_frame_is_the_librarys_binary_message_masked():
    frame = client_frame(_msg())
    assert frame[0] == 0x82 and frame[1] == 0x80 | (1 + BINARY_MSG_STRUCT.size + 8)
    mask, payload = frame[2:6], frame[6:]
    plain = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    assert plain[0] == 1
    assert BINARY_MSG_STRUCT.unpack_from(plain, 1) == (12.5, 0x0F0, 8, 0)
    assert plain[1 + BINARY_MSG_STRUCT.size :] == bytes(range(1, 9))


@pytest.mark.parametrize("side", ["client", "server"])
def test_whole_frames_are_taken_and_a_partial_one_is_left(side):
    msgs = [_msg(0x200 + i, bytes([i] * 8)) for i in range(3)]
    msgs.append(_msg(0x18FEF100, b"\xaa", is_remote_frame=False))
    msgs[-1].is_extended_id = True
    if side == "client":
        wire = b"".join(client_frame(m) for m in msgs)
    else:
        wire = server_frames(msgs)
    buffer = bytearray(wire[:-3])  # the last frame not all there yet
    got = [take_message(buffer) for _ in range(3)]
    assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in got] == [
        (0x200 + i, bytes([i] * 8), False) for i in range(3)
    ]
    assert take_message(buffer) is None and len(buffer) == len(wire[:-3]) - sum(
        len(client_frame(m)) if side == "client" else len(server_frames([m])) for m in msgs[:3]
    )
    buffer += wire[-3:]
    last = take_message(buffer)
    assert last.arbitration_id == 0x18FEF100 and last.is_extended_id and bytes(last.data) == b"\xaa"
    assert not buffer


def test_anything_but_a_binary_can_message_is_left_to_the_library():
    text = bytearray(b"\x81\x05hello")  # a JSON event's text frame
    assert take_message(text) is None and text == b"\x81\x05hello"
