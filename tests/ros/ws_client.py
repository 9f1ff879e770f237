"""A minimal WebSocket client (RFC 6455, stdlib only) for the Foxglove bridge tests: the handshake, masked client
frames, and reading text, binary, ping and close frames. Also sends raw bytes, to test malformed input."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import os
import socket
import struct

GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
TEXT, BINARY, CLOSE, PING, PONG, CONTINUATION = 0x1, 0x2, 0x8, 0x9, 0xA, 0x0


class ConnectionClosed(Exception):
    """The server closed the connection."""


class WebSocketClient:
    def __init__(self, host: str, port: int, subprotocols: tuple[str, ...], timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {', '.join(subprotocols)}\r\n\r\n"
        )
        self.sock.sendall(request.encode())
        response = b""
        while b"\r\n\r\n" not in response:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionClosed("closed during the handshake")
            response += chunk
        head, self.buffer = response.split(b"\r\n\r\n", 1)
        lines = head.decode().split("\r\n")
        if " 101 " not in lines[0]:
            raise ConnectionError(f"handshake refused: {lines[0]}")
        headers = {k.strip().lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
        accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
        if headers.get("sec-websocket-accept") != accept:
            raise ConnectionError("bad Sec-WebSocket-Accept")
        self.subprotocol = headers.get("sec-websocket-protocol")

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    def send(self, payload: bytes | str, opcode: int | None = None) -> None:
        data = payload.encode() if isinstance(payload, str) else payload
        opcode = opcode if opcode is not None else (TEXT if isinstance(payload, str) else BINARY)
        header = bytes([0x80 | opcode])
        if len(data) < 126:
            header += bytes([0x80 | len(data)])
        elif len(data) < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack("!H", len(data))
        else:
            header += bytes([0x80 | 127]) + struct.pack("!Q", len(data))
        mask = os.urandom(4)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _need(self, end: int) -> None:
        while len(self.buffer) < end:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionClosed("connection closed")
            self.buffer += chunk

    def _frame(self, pos: int) -> tuple[bool, int, bytes, int]:
        """The frame at ``pos`` of the buffer (received as needed): fin, opcode, payload, the next frame's pos.
        Nothing is consumed, so a timeout in the middle of a frame loses nothing."""
        self._need(pos + 2)
        first, second = self.buffer[pos], self.buffer[pos + 1]
        pos, length = pos + 2, second & 0x7F
        if length in (126, 127):
            size = 2 if length == 126 else 8
            self._need(pos + size)
            (length,) = struct.unpack("!H" if size == 2 else "!Q", self.buffer[pos : pos + size])
            pos += size
        mask = b""
        if second & 0x80:
            self._need(pos + 4)
            mask, pos = self.buffer[pos : pos + 4], pos + 4
        self._need(pos + length)
        data = self.buffer[pos : pos + length]
        if mask:
            data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
        return bool(first & 0x80), first & 0x0F, data, pos + length

    def receive(self, timeout_s: float) -> tuple[int, bytes] | None:
        """The next text or binary message, or None if none came within ``timeout_s``."""
        self.sock.settimeout(timeout_s)
        try:
            fin, opcode, data, pos = self._frame(0)
            while not fin:
                fin, _, more, pos = self._frame(pos)
                data += more
        except TimeoutError:
            return None
        self.buffer = self.buffer[pos:]
        if opcode == PING:
            self.send(data, PONG)
            return self.receive(timeout_s)
        if opcode == CLOSE:
            raise ConnectionClosed(f"closed by the server: {data[2:].decode(errors='replace')}")
        return opcode, data

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.send(struct.pack("!H", 1000), CLOSE)
        self.sock.close()
