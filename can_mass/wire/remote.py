"""python-can-remote's websocket, buffered: what a frame costs a ``remote`` client and server.

python-can-remote 0.3 reads every websocket frame with three or four ``recv`` calls
after a ``select``, and masks every frame a client sends byte by byte in Python with a
random byte drawn per mask byte. At 10^4 frames/s that alone was 6-9 % of a core in a
receiving daemon (issue 21's forged-command flood: 6-9 us of CPU per frame before the
node saw it, against 1.3-1.4 us here, ``python tools/fuzz_node.py --reject-cost``), and
more in a sender. Here:

* reads take what the socket has (up to :data:`READ_CHUNK` bytes) into a buffer, and
  a frame already in the buffer is taken without a system call (a ``recv(timeout=0)``
  with frames queued does not ``select`` either);
* a client masks a frame with one integer XOR, and a server unmasks it with one;
* a server writes the frames queued for a client with one ``sendall``
  (:func:`server_frames`).

The wire format is the library's, unchanged (RFC 6455 frames, ``can.binary+json.v1``):
these classes speak to its own server and clients. :func:`buffer_remote_bus` fits a
python-can ``remote`` bus with them (:func:`~can_mass.wire.bus.open_bus` does);
:class:`BufferedWebSocket` is also the loopback bus server's
(:mod:`~can_mass.services.bus_server`).
"""

from __future__ import annotations

import random
import struct
from functools import cache
from typing import Any

import can

#: Bytes read from a socket at once.
READ_CHUNK = 65536
#: python-can-remote's binary CAN message: type byte, then timestamp, ID, DLC, flags, data.
_BINARY_MESSAGE = struct.Struct(">BdIBB")
_BINARY_OPCODE = 0x2
#: Bits of python-can-remote's binary flags byte.
_EXTENDED, _REMOTE, _ERROR, _FD, _BRS, _ESI = 0x1, 0x2, 0x4, 0x8, 0x10, 0x20


@cache
def buffered_websocket_class() -> Any:  # noqa: C901  (one class of five small methods)
    """:class:`BufferedWebSocket`: the library's WebSocket with buffered reads and one-XOR
    masking (made once, by a function: the library is an optional extra, imported when a
    remote bus is used)."""
    from can_remote.websocket import WebSocket, WebsocketClosed  # noqa: PLC0415

    class BufferedWebSocket(WebSocket):
        """See the module docstring; :meth:`adopt` turns the library's own one into this."""

        _buffer: bytearray

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self._buffer = bytearray()
            super().__init__(*args, **kwargs)

        @classmethod
        def adopt(cls, websocket: Any) -> Any:
            """``websocket`` (the library's, connected) made one of these, in place."""
            websocket.__class__ = cls
            websocket._buffer = bytearray()
            return websocket

        def wait(self, timeout: float | None = None) -> bool:
            return bool(self._buffer) or super().wait(timeout)

        def _read_exactly(self, n: int) -> bytearray:
            buffer = self._buffer
            while len(buffer) < n:
                chunk = self.socket.recv(READ_CHUNK)
                if not chunk:
                    raise WebsocketClosed(1006, "Socket closed unexpectedly")
                buffer += chunk
            out = buffer[:n]
            del buffer[:n]
            return out

        def read_frame(self) -> tuple[int, bytearray]:
            buffer = self._buffer
            if len(buffer) >= 2 and not buffer[1] & 0x80 and (length := buffer[1]) < 126:
                # The common case, a short unmasked frame (server to client): one slice.
                end = 2 + length
                if len(buffer) >= end:
                    opcode, data = buffer[0] & 0xF, buffer[2:end]
                    del buffer[:end]
                    return opcode, data
            b1, b2 = self._read_exactly(2)
            length = b2 & 0x7F
            if length == 126:
                (length,) = struct.unpack(">H", self._read_exactly(2))
            elif length == 127:
                (length,) = struct.unpack(">Q", self._read_exactly(8))
            mask = self._read_exactly(4) if b2 & 0x80 else None
            data = self._read_exactly(length)
            if mask is not None and length:
                data = bytearray(_masked(bytes(mask), bytes(data)))
            return b1 & 0xF, data

        def send_frame(self, opcode: int, data: bytes | bytearray = b"") -> None:
            if not self.mask or len(data) > 125:
                super().send_frame(opcode, data)
                return
            frame = masked_frame(opcode, bytes(data))
            with self._send_lock:
                if not self.closed:
                    self.socket.sendall(frame)

        def send_raw(self, frames: bytes) -> None:
            """Frames already made (:func:`masked_frame`), in one ``sendall``: a sender's
            batch is still one websocket frame, one CAN frame, each."""
            with self._send_lock:
                if not self.closed:
                    self.socket.sendall(frames)

    return BufferedWebSocket


def _masked(mask: bytes, data: bytes) -> bytes:
    """``data`` XORed with the repeated 4-byte ``mask`` (RFC 6455 section 5.3)."""
    n = len(data)
    key = (mask * (n // 4 + 1))[:n]
    return (int.from_bytes(data, "big") ^ int.from_bytes(key, "big")).to_bytes(n, "big")


def masked_frame(opcode: int, data: bytes) -> bytes:
    """One client-to-server websocket frame of ``data`` (at most 125 bytes), masked."""
    mask = random.getrandbits(32).to_bytes(4, "big")
    return bytes((0x80 | opcode, 0x80 | len(data))) + mask + _masked(mask, data)


def _flags(msg: can.Message) -> int:
    return (
        (_EXTENDED if msg.is_extended_id else 0)
        | (_REMOTE if msg.is_remote_frame else 0)
        | (_ERROR if msg.is_error_frame else 0)
        | (_FD if msg.is_fd else 0)
        | (_BRS if msg.bitrate_switch else 0)
        | (_ESI if msg.error_state_indicator else 0)
    )


def binary_message(msg: can.Message) -> bytes:
    """``msg`` as python-can-remote's binary message (the payload of one websocket frame)."""
    head = _BINARY_MESSAGE.pack(1, msg.timestamp, msg.arbitration_id, msg.dlc, _flags(msg))
    return head + bytes(msg.data)


def client_frame(msg: can.Message) -> bytes:
    """``msg`` as a client sends it to the server: a masked binary websocket frame."""
    return masked_frame(_BINARY_OPCODE, binary_message(msg))


def take_message(buffer: bytearray) -> can.Message | None:
    """The binary CAN message of the whole websocket frame at the start of ``buffer``
    (a server's, or a client's, masked), taken out of it; None, and ``buffer`` as it
    was, when it starts with anything else (then the library's own code reads it)."""
    n = len(buffer)
    if n < 2 or buffer[0] != 0x80 | _BINARY_OPCODE:
        return None
    length = buffer[1] & 0x7F
    if not _BINARY_MESSAGE.size <= length < 126:
        return None
    masked = buffer[1] & 0x80
    end = (6 if masked else 2) + length
    if n < end:
        return None
    if masked:  # a client's frame, at the server
        payload: bytes | bytearray = _masked(bytes(buffer[2:6]), bytes(buffer[6:end]))
        start = 0
    else:  # a server's frame, at a client: read in place, one slice for the data
        payload, start = buffer, 2
    if payload[start] != 1:  # python-can-remote's BINARY_MESSAGE_TYPE
        return None
    _, timestamp, arbitration_id, dlc, flags = _BINARY_MESSAGE.unpack_from(payload, start)
    data = bytearray(payload[start + _BINARY_MESSAGE.size : start + length])
    del buffer[:end]
    if not flags:  # a classic data frame with an 11-bit ID: the defaults, fewer arguments
        return can.Message(timestamp, arbitration_id, False, dlc=dlc, data=data)
    return can.Message(
        timestamp=timestamp,
        arbitration_id=arbitration_id,
        dlc=dlc,
        is_extended_id=bool(flags & _EXTENDED),
        is_remote_frame=bool(flags & _REMOTE),
        is_error_frame=bool(flags & _ERROR),
        is_fd=bool(flags & _FD),
        bitrate_switch=bool(flags & _BRS),
        error_state_indicator=bool(flags & _ESI),
        data=data,
    )


def server_frames(msgs: list[can.Message]) -> bytes:
    """``msgs`` as a server sends them to a client: unmasked binary websocket frames, one
    per message, for one ``sendall``."""
    pack = _BINARY_MESSAGE.pack
    out = bytearray()
    for msg in msgs:
        payload = pack(1, msg.timestamp, msg.arbitration_id, msg.dlc, _flags(msg)) + msg.data
        out += bytes((0x80 | _BINARY_OPCODE, len(payload)))
        out += payload
    return bytes(out)


@cache
def _bus_class() -> type:
    """python-can-remote's bus, taking a binary CAN message already in the buffer before
    any call into its protocol and websocket (made once, as :func:`buffered_websocket_class`)."""
    from can_remote.client import RemoteBus  # noqa: PLC0415

    class BufferedRemoteBus(RemoteBus):
        """See :func:`take_message`; :func:`buffer_remote_bus` makes one."""

        _frames: bytearray  # its websocket's buffer

        def recv(self, timeout: float | None = None) -> can.Message | None:
            msg = take_message(self._frames)
            return msg if msg is not None else super().recv(timeout)

    return BufferedRemoteBus


def buffer_remote_bus(bus: can.BusABC) -> can.BusABC:
    """A python-can ``remote`` bus with its websocket buffered (see the module docstring);
    any other bus as it is."""
    protocol = getattr(bus, "remote_protocol", None)
    websocket = getattr(protocol, "_ws", None)
    if websocket is not None and not hasattr(websocket, "_buffer"):
        buffered_websocket_class().adopt(websocket)
        bus.__class__ = _bus_class()
        bus._frames = websocket._buffer  # type: ignore[attr-defined]
    return bus


def send_raw(bus: can.BusABC, frames: bytes) -> None:
    """Write frames made with :func:`client_frame` to a buffered ``remote`` bus at once."""
    bus.remote_protocol._ws.send_raw(frames)  # type: ignore[attr-defined]


__all__ = [
    "READ_CHUNK",
    "binary_message",
    "buffer_remote_bus",
    "buffered_websocket_class",
    "client_frame",
    "masked_frame",
    "send_raw",
    "server_frames",
    "take_message",
]
