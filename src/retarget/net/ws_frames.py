"""RFC 6455 framing and handshake helpers for :mod:`retarget.net.websocket` (standard library only).

Frames: FIN/opcode byte, mask bit and 7/16/64-bit payload length (minimal forms only), the 4-byte
masking key of client frames, then the payload. :func:`parse_frame` checks every rule a peer can
break (reserved bits, unknown opcodes, non-minimal lengths, fragmented or long control frames,
masking in the wrong direction, size limits) and raises :class:`ProtocolError` with the close code
to answer. :class:`Assembler` joins fragmented messages under a size limit.
"""

from __future__ import annotations

import base64
import hashlib
import secrets
import struct
from dataclasses import dataclass

GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
MAX_CONTROL_PAYLOAD = 125

OP_CONTINUATION, OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG = 0x0, 0x1, 0x2, 0x8, 0x9, 0xA
OPCODES = (OP_CONTINUATION, OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG)
CLOSE_NORMAL, CLOSE_GOING_AWAY, CLOSE_PROTOCOL_ERROR, CLOSE_UNSUPPORTED_DATA = 1000, 1001, 1002, 1003
CLOSE_INVALID_DATA, CLOSE_TOO_BIG, CLOSE_NO_STATUS = 1007, 1009, 1005
CLOSE_NAMES = {
    1000: "normal closure",
    1001: "going away",
    1002: "protocol error",
    1003: "unsupported data",
    1007: "invalid payload data",
    1008: "policy violation",
    1009: "message too big",
    1010: "mandatory extension",
    1011: "internal error",
}


# ---------------------------------------------------------------- framing


class ProtocolError(Exception):
    """The peer broke RFC 6455; ``code`` is the close code to answer with."""

    def __init__(self, code: int, detail: str) -> None:
        self.code = code
        self.detail = detail
        super().__init__(detail)


@dataclass(frozen=True)
class Frame:
    """One frame: final fragment flag, opcode, unmasked payload."""

    fin: bool
    opcode: int
    payload: bytes


def accept_value(key: str) -> str:
    """The ``Sec-WebSocket-Accept`` value for a ``Sec-WebSocket-Key``."""
    digest = hashlib.sha1((key + GUID).encode("ascii"), usedforsecurity=False).digest()
    return base64.b64encode(digest).decode("ascii")


def apply_mask(data: bytes, key: bytes) -> bytes:
    """XOR ``data`` with the repeated 4-byte ``key`` (masking and unmasking are the same)."""
    n = len(data)
    if n == 0:
        return b""
    repeated = (key * (n // 4 + 1))[:n]
    return (int.from_bytes(data, "big") ^ int.from_bytes(repeated, "big")).to_bytes(n, "big")


def encode_frame(opcode: int, payload: bytes, *, mask: bool = False) -> bytes:
    """One final (FIN) frame; masked with a random key when ``mask`` (client to server)."""
    n = len(payload)
    mask_bit = 0x80 if mask else 0
    if n < 126:
        head = struct.pack("!BB", 0x80 | opcode, mask_bit | n)
    elif n < 1 << 16:
        head = struct.pack("!BBH", 0x80 | opcode, mask_bit | 126, n)
    else:
        head = struct.pack("!BBQ", 0x80 | opcode, mask_bit | 127, n)
    if not mask:
        return head + payload
    key = secrets.token_bytes(4)
    return head + key + apply_mask(payload, key)


def parse_frame(buf: bytearray, *, masked: bool, max_payload: int) -> tuple[Frame, int] | None:
    """The first frame in ``buf`` and the bytes it used, or ``None`` while it is incomplete.

    Args:
        buf: received bytes.
        masked: True when frames must be masked (the server reading a client), False when they
            must not be (the client reading the server).
        max_payload: larger data frames raise close code 1009 before their payload is read [bytes].

    Raises:
        ProtocolError: reserved bits, unknown opcode, wrong masking, non-minimal length, bad
            control frame (1002), or a frame over ``max_payload`` (1009).
    """
    if len(buf) < 2:
        return None
    b0, b1 = buf[0], buf[1]
    fin, opcode = bool(b0 & 0x80), b0 & 0x0F
    if b0 & 0x70:
        raise ProtocolError(
            CLOSE_PROTOCOL_ERROR, f"reserved bits {(b0 >> 4) & 7:03b} set, no extension agreed"
        )
    if opcode not in OPCODES:
        raise ProtocolError(CLOSE_PROTOCOL_ERROR, f"unknown opcode {opcode:#x}")
    if bool(b1 & 0x80) != masked:
        detail = "client frames must be masked" if masked else "server frames must not be masked"
        raise ProtocolError(CLOSE_PROTOCOL_ERROR, detail)
    n, pos = b1 & 0x7F, 2
    if n == 126:
        if len(buf) < 4:
            return None
        (n,), pos = struct.unpack_from("!H", buf, 2), 4
        minimal = n >= 126
    elif n == 127:
        if len(buf) < 10:
            return None
        (n,), pos = struct.unpack_from("!Q", buf, 2), 10
        minimal = n >= 1 << 16 and not n >> 63
    else:
        minimal = True
    if not minimal:
        raise ProtocolError(CLOSE_PROTOCOL_ERROR, f"payload length {n} not in its minimal encoding")
    if opcode >= OP_CLOSE:
        if not fin or n > MAX_CONTROL_PAYLOAD:
            raise ProtocolError(CLOSE_PROTOCOL_ERROR, f"control frame fragmented or over 125 bytes ({n})")
    elif n > max_payload:
        raise ProtocolError(CLOSE_TOO_BIG, f"{n}-byte frame, limit {max_payload} bytes")
    key = b""
    if masked:
        if len(buf) < pos + 4:
            return None
        key, pos = bytes(buf[pos : pos + 4]), pos + 4
    if len(buf) < pos + n:
        return None
    payload = bytes(buf[pos : pos + n])
    return Frame(fin, opcode, apply_mask(payload, key) if masked else payload), pos + n


def parse_close(payload: bytes) -> tuple[int, str]:
    """(code, reason) of a close frame; (1005, "") when it has no body."""
    if not payload:
        return CLOSE_NO_STATUS, ""
    if len(payload) == 1:
        raise ProtocolError(CLOSE_PROTOCOL_ERROR, "close frame with a 1-byte body")
    (code,) = struct.unpack_from("!H", payload)
    if code not in CLOSE_NAMES and not 3000 <= code <= 4999:
        raise ProtocolError(CLOSE_PROTOCOL_ERROR, f"invalid close code {code}")
    try:
        return code, payload[2:].decode("utf-8")
    except UnicodeDecodeError as err:
        raise ProtocolError(CLOSE_INVALID_DATA, "close reason is not UTF-8") from err


def close_payload(code: int, reason: str = "") -> bytes:
    """A close frame's payload: the 2-byte code and at most 123 bytes of UTF-8 reason."""
    reason_bytes = reason.encode()[:123].decode("utf-8", "ignore").encode()  # whole characters only
    return struct.pack("!H", CLOSE_NORMAL if code == CLOSE_NO_STATUS else code) + reason_bytes


class Assembler:
    """Joins data frames into messages, checking the fragmentation rules and the size limit."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.opcode: int | None = None
        self.parts: list[bytes] = []
        self.size = 0

    def feed(self, frame: Frame) -> tuple[int, bytes] | None:
        """(opcode, message) once ``frame`` ends a message, else ``None``."""
        if frame.opcode == OP_CONTINUATION:
            if self.opcode is None:
                raise ProtocolError(CLOSE_PROTOCOL_ERROR, "continuation frame outside a fragmented message")
        elif self.opcode is not None:
            raise ProtocolError(CLOSE_PROTOCOL_ERROR, "new message before the fragmented one ended")
        else:
            self.opcode = frame.opcode
        self.size += len(frame.payload)
        if self.size > self.limit:
            raise ProtocolError(CLOSE_TOO_BIG, f"message over {self.limit} bytes")
        self.parts.append(frame.payload)
        if not frame.fin:
            return None
        message = (self.opcode, b"".join(self.parts))
        self.opcode, self.parts, self.size = None, [], 0
        return message


def header_fields(lines: list[str]) -> dict[str, list[str]] | None:
    """Lower-case name -> values of HTTP header lines; ``None`` when a line is malformed."""
    fields: dict[str, list[str]] = {}
    for line in lines:
        name, sep, value = line.partition(":")
        if not sep or not name or name != name.strip() or line[0] in " \t":
            return None
        fields.setdefault(name.lower(), []).append(value.strip())
    return fields


def tokens(fields: dict[str, list[str]], name: str) -> set[str]:
    """The comma-separated, lower-cased tokens of a header (e.g. ``Connection: keep-alive, Upgrade``)."""
    return {t.strip().lower() for value in fields.get(name, []) for t in value.split(",")}
