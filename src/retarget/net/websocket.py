"""FBA packets over WebSocket (RFC 6455): a broadcasting server and a client, standard library only.

What for: a browser can receive the animation stream that :mod:`retarget.net.udp` carries to
native receivers (``new WebSocket("ws://127.0.0.1:PORT/fba")`` with ``binaryType = "arraybuffer"``).
The sender is the server: :class:`WebSocketBroadcaster` listens, clients connect, and every
:meth:`~WebSocketBroadcaster.send` goes to all of them. :class:`WebSocketReceiver` is the client side,
for ``retarget receive`` and the tests.

Wire format: the HTTP/1.1 Upgrade handshake (``Sec-WebSocket-Accept`` = base64(SHA-1(key + GUID))),
version 13, no extension, no subprotocol. Each FBA packet (opaque bytes, see
:mod:`retarget.net.codec`) is one binary frame, unmasked from the server::

    byte 0     0x82: FIN | opcode 0x2 (binary)
    byte 1     payload length 0-125, or 126 + 2-byte / 127 + 8-byte big-endian length (minimal form)
    ...        the packet

Client frames carry the mask bit and a 4-byte masking key. Control frames: close (0x8: 2-byte code +
UTF-8 reason), ping (0x9, answered with a pong carrying its payload), pong (0xA, ignored). The receiver
also reassembles fragmented messages (0x0 continuation frames).

Limits: a handshake request of at most 8 KiB (``431``), complete within ``handshake_timeout_s``; at
most ``max_clients`` connections (``503``); at most ``max_queue`` frames waiting per client: a client
that falls further behind is dropped, so :meth:`~WebSocketBroadcaster.send` never blocks. Memory is
bounded per client by ``max_queue`` frames of at most ``max_message_bytes + 10`` bytes (one frame
object is shared by all clients) and a read buffer under 72 KiB. Packets above ``max_message_bytes``
are refused. Client messages (at most 4 KiB, else close 1009) are checked for framing and
discarded (text is not checked for UTF-8). The receiver refuses messages above its
``max_message_bytes`` (close 1009).

Safety: the broadcaster listens on loopback unless ``allow_remote=True``. Any web page open in a local
browser can connect to a loopback port; ``allowed_origins`` limits the ``Origin`` that browsers send
(clients without one, such as :class:`WebSocketReceiver`, are let in). The stream is one way: nothing a
client sends is interpreted beyond the framing, and payloads are opaque bytes that
:class:`~retarget.net.codec.FbaDecoder` checks (length, CRC, fields); no pickle, no eval. No TLS:
``wss://`` is refused; put a TLS-terminating proxy in front for remote browsers. Neither class is
thread-safe: call one object from one thread.
"""

from __future__ import annotations

import base64
import logging
import os
import secrets
import selectors
import socket
import time
import urllib.parse
from collections import deque
from collections.abc import Collection
from dataclasses import dataclass, field

from retarget.net.codec import DEFAULT_MAX_PACKET_BYTES
from retarget.net.udp import StreamError, check_listen_host
from retarget.net.ws_frames import (
    CLOSE_GOING_AWAY,
    CLOSE_NAMES,
    CLOSE_NO_STATUS,
    CLOSE_NORMAL,
    CLOSE_TOO_BIG,
    CLOSE_UNSUPPORTED_DATA,
    OP_BINARY,
    OP_CLOSE,
    OP_PING,
    OP_PONG,
    Assembler,
    ProtocolError,
    accept_value,
    close_payload,
    encode_frame,
    header_fields,
    parse_close,
    parse_frame,
    tokens,
)

logger = logging.getLogger(__name__)

#: Largest handshake request (server) or response (client) [bytes].
MAX_HANDSHAKE_BYTES = 8192
#: Largest message a client may send to the broadcaster (it is discarded) [bytes].
MAX_CLIENT_MESSAGE_BYTES = 4096
_READ_CHUNK = 65536
_LINGER_S = 1.0
_HTTP_REASONS = {
    400: "Bad Request",
    403: "Forbidden",
    404: "Not Found",
    426: "Upgrade Required",
    431: "Request Header Fields Too Large",
    503: "Service Unavailable",
}

#: Every reason :attr:`BroadcastStats.rejected` counts.
REJECT_REASONS = (
    "bad_request",
    "not_found",
    "forbidden_origin",
    "bad_version",
    "too_large",
    "full",
    "timeout",
)


@dataclass
class BroadcastStats:
    """Counters of one :class:`WebSocketBroadcaster` (they only ever grow).

    Attributes:
        accepted: TCP connections accepted.
        opened: WebSocket handshakes completed.
        rejected: reason -> connections refused before or during the handshake (see
            :data:`REJECT_REASONS`).
        dropped_slow: clients dropped because their outgoing queue was full.
        protocol_errors: clients closed for a protocol error (close code 1002, 1007 or 1009).
        frames_sent: binary (packet) frames completely written to client sockets, per client.
        bytes_sent: WebSocket frame bytes written to client sockets (headers included) [bytes].
        peak_queue: most frames ever waiting for one client (at most ``max_queue``).
    """

    accepted: int = 0
    opened: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))
    dropped_slow: int = 0
    protocol_errors: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0
    peak_queue: int = 0

    @property
    def rejected_total(self) -> int:
        """All refused connections."""
        return sum(self.rejected.values())


@dataclass
class ReceiverStats:
    """Counters of one :class:`WebSocketReceiver` (they only ever grow).

    Attributes:
        messages: binary messages returned.
        bytes: payload bytes of those messages [bytes].
        frames: data frames read (a fragmented message counts each fragment).
        pings: pings answered.
        oversized: messages refused for exceeding ``max_message_bytes``.
    """

    messages: int = 0
    bytes: int = 0
    frames: int = 0
    pings: int = 0
    oversized: int = 0


class StreamClosedError(StreamError):
    """The server closed the WebSocket stream with a close frame.

    Args:
        url: the stream's URL.
        code: the close code (1000 normal closure, 1001 going away, ...; 1005 when none was given).
        reason: the close reason the server gave (may be empty).
    """

    def __init__(self, url: str, code: int, reason: str) -> None:
        self.code = code
        self.reason = reason
        name = CLOSE_NAMES.get(code, "no status" if code == CLOSE_NO_STATUS else "application code")
        said = f": {reason!r}" if reason else ""
        super().__init__(f"{url}: the server closed the stream (close code {code}, {name}{said})")


# ---------------------------------------------------------------- server

_HANDSHAKE, _OPEN, _DRAINING, _CLOSED = "handshake", "open", "draining", "closed"
_HTTP, _CONTROL, _DATA = 0, 1, 2


class _Rejection(Exception):
    def __init__(self, status: int, reason: str, message: str, extra: str = "") -> None:
        self.status, self.reason, self.message, self.extra = status, reason, message, extra
        super().__init__(message)


class _Client:
    """One connection: handshaking, open, or draining (close sent, waiting for the peer's EOF)."""

    def __init__(self, sock: socket.socket, peer: str, deadline: float) -> None:
        self.sock = sock
        self.peer = peer
        self.state = _HANDSHAKE
        self.deadline = deadline
        self.inbuf = bytearray()
        self.out: deque[tuple[bytes, int]] = deque()
        self.offset = 0
        self.events = selectors.EVENT_READ
        self.shut = False
        self.closed = False
        self.assembler = Assembler(MAX_CLIENT_MESSAGE_BYTES)


class WebSocketBroadcaster:
    """A WebSocket server sending every FBA packet to all connected clients, without blocking.

    Args:
        host: address to listen on; loopback unless ``allow_remote``.
        port: port to listen on (0 = any free port, see :attr:`address`).
        max_clients: connections served at once (handshaking or open); more are refused with 503.
        max_queue: frames waiting per client at most; a client that needs more is dropped.
        path: the URL path clients must request (others get 404), e.g. ``/fba``.
        max_message_bytes: largest packet :meth:`send` accepts [bytes].
        allow_remote: allow listening on a non-loopback address.
        allowed_origins: browser origins allowed (e.g. ``("http://localhost:8000",)``); ``None``
            allows any. Requests without an ``Origin`` header are always allowed.
        handshake_timeout_s: a connection must complete its handshake within this [s].

    Raises:
        StreamError: bad option, non-loopback host without ``allow_remote``, or the bind failed.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        max_clients: int = 16,
        max_queue: int = 64,
        path: str = "/fba",
        max_message_bytes: int = DEFAULT_MAX_PACKET_BYTES,
        allow_remote: bool = False,
        allowed_origins: Collection[str] | None = None,
        handshake_timeout_s: float = 5.0,
    ) -> None:
        check_listen_host(host, allow_remote=allow_remote)
        if max_clients < 1 or max_queue < 1 or max_message_bytes < 1 or handshake_timeout_s <= 0:
            raise StreamError(
                "max_clients, max_queue and max_message_bytes must be >= 1 and handshake_timeout_s > 0; "
                f"got {max_clients}, {max_queue}, {max_message_bytes}, {handshake_timeout_s}"
            )
        if not path.startswith("/") or any(c in path for c in " ?#\r\n"):
            raise StreamError(f"path must start with '/' and hold no space, '?' or '#', got {path!r}")
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        listener = socket.socket(family, socket.SOCK_STREAM)
        try:
            if os.name != "nt":  # on Windows SO_REUSEADDR lets another process take the port
                listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((host, int(port)))
            listener.listen(max_clients)
            listener.setblocking(False)
        except (OSError, OverflowError) as err:
            listener.close()
            raise StreamError(f"cannot listen for WebSocket clients on {host}:{port}: {err}") from err
        self._listener = listener
        self.address: tuple[str, int] = tuple(listener.getsockname()[:2])  # type: ignore[assignment]
        self.path = path
        self.max_clients = max_clients
        self.max_queue = max_queue
        self.max_message_bytes = max_message_bytes
        self.allowed_origins = None if allowed_origins is None else frozenset(allowed_origins)
        self.handshake_timeout_s = handshake_timeout_s
        self.stats = BroadcastStats()
        self._selector = selectors.DefaultSelector()
        self._selector.register(listener, selectors.EVENT_READ, None)
        self._conns: list[_Client] = []
        self._open = 0
        self._reported_opened = 0  # stats.opened when pump() last returned
        self._closed = False

    # ------------------------------------------------------------ public API

    @property
    def url(self) -> str:
        """``ws://host:port/path`` of this server."""
        host = f"[{self.address[0]}]" if ":" in self.address[0] else self.address[0]
        return f"ws://{host}:{self.address[1]}{self.path}"

    @property
    def clients(self) -> int:
        """Clients with an open WebSocket (handshake done, not closing)."""
        return self._open

    def send(self, packet: bytes, *, pump: bool = True) -> int:
        """Service the sockets, then queue ``packet`` as one binary frame to every open client.

        ``pump=False`` skips the servicing, for a caller that has just called :meth:`pump` and
        encoded ``packet`` after it: :class:`~retarget.streaming.FrameStreamer` forces an intra frame
        when :meth:`pump` reports a new client, and a client completing its handshake inside this
        call's own pump would instead get a P frame whose reference it never had.

        Never blocks: what a socket does not take now waits in the client's queue; a client whose
        queue is full is dropped (:attr:`BroadcastStats.dropped_slow`).

        Returns:
            The number of clients the packet was queued to.

        Raises:
            StreamError: the broadcaster is closed, or the packet exceeds ``max_message_bytes``.
        """
        if len(packet) > self.max_message_bytes:
            raise StreamError(
                f"packet of {len(packet)} bytes, limit max_message_bytes={self.max_message_bytes}"
            )
        if pump:
            self.pump(0.0)
        frame = encode_frame(OP_BINARY, bytes(packet))
        return sum(self._queue(c, frame, _DATA) for c in list(self._conns) if c.state == _OPEN)

    def pump(self, timeout_s: float = 0.0) -> int:
        """Accept connections, complete handshakes, read client frames and write queued data.

        Args:
            timeout_s: wait up to this long for socket activity [s] (0 = only what is ready now).

        Returns:
            The number of clients whose WebSocket handshake completed during this call, or during
            a :meth:`wait_for_client` since the previous call: each new client is counted by one
            pump. They receive from the next :meth:`send` on, so a stream of predictive frames
            should send an intra frame next.

        Raises:
            StreamError: the broadcaster is closed.
        """
        self._pump(timeout_s)
        opened = self.stats.opened - self._reported_opened
        self._reported_opened = self.stats.opened
        return opened

    def wait_for_client(self, timeout_s: float) -> bool:
        """Serve connections until a client is open or ``timeout_s`` [s] passed; True if one is.

        The clients it opens are counted by the next :meth:`pump`'s return.
        """
        deadline = time.monotonic() + timeout_s
        while self.clients < 1:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._pump(min(0.1, remaining))
        return True

    def close(self, timeout_s: float = 0.5) -> None:
        """Stop listening, send close frames (1001 going away) and close every connection.

        Args:
            timeout_s: how long to wait for the queued data and the clients' close replies [s].
        """
        if self._closed:
            return
        self._selector.unregister(self._listener)
        self._listener.close()
        for conn in list(self._conns):
            if conn.state == _OPEN:
                self._start_close(conn, CLOSE_GOING_AWAY, "sender closed")
            elif conn.state == _HANDSHAKE:
                self._discard(conn, "sender closed")
        deadline = time.monotonic() + max(0.0, timeout_s)
        while self._conns and (remaining := deadline - time.monotonic()) > 0:
            self._service(min(remaining, 0.05))
        for conn in list(self._conns):
            self._discard(conn, "sender closed")
        self._selector.close()
        self._closed = True

    def __enter__(self) -> WebSocketBroadcaster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ internals

    def _pump(self, timeout_s: float) -> None:
        if self._closed:
            raise StreamError(f"the WebSocket broadcaster on {self.url} is closed")
        self._service(timeout_s)

    def _service(self, timeout_s: float) -> None:
        for key, events in self._selector.select(max(0.0, timeout_s)):
            conn = key.data
            if conn is None:
                self._accept()
                continue
            if events & selectors.EVENT_READ and not conn.closed:
                self._read(conn)
            if events & selectors.EVENT_WRITE and not conn.closed:
                self._flush(conn)
        now = time.monotonic()
        for conn in list(self._conns):
            if conn.state != _OPEN and now >= conn.deadline:
                if conn.state == _HANDSHAKE:
                    self.stats.rejected["timeout"] += 1
                self._discard(conn, f"{conn.state} timed out")

    def _accept(self) -> None:
        for _ in range(self.max_clients + 1):
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:  # e.g. out of file descriptors: try again next pump
                logger.warning("WebSocket accept failed: %s", err)
                return
            sock.setblocking(False)
            try:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                pass
            self.stats.accepted += 1
            conn = _Client(sock, f"{addr[0]}:{addr[1]}", time.monotonic() + self.handshake_timeout_s)
            busy = sum(c.state != _DRAINING for c in self._conns)
            self._conns.append(conn)
            self._selector.register(sock, selectors.EVENT_READ, conn)
            if busy >= self.max_clients:
                self._reject(conn, _Rejection(503, "full", f"server full ({self.max_clients} clients)"))
            lingering = [c for c in self._conns if c.state == _DRAINING]
            if len(lingering) > self.max_clients:  # bound the connections waiting to close
                self._discard(lingering[0], "too many closing connections")

    def _read(self, conn: _Client) -> None:
        size = MAX_HANDSHAKE_BYTES + 1 - len(conn.inbuf) if conn.state == _HANDSHAKE else _READ_CHUNK
        try:
            data = conn.sock.recv(size)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as err:
            self._discard(conn, f"read failed: {err}")
            return
        if not data:
            self._discard(conn, "peer closed the connection")
            return
        if conn.state == _DRAINING:
            return  # discarded while waiting for the peer to close
        conn.inbuf += data
        if conn.state == _HANDSHAKE:
            self._handshake(conn)
        if conn.state == _OPEN:
            self._frames(conn)

    def _handshake(self, conn: _Client) -> None:
        end = conn.inbuf.find(b"\r\n\r\n")
        try:
            if end < 0 and len(conn.inbuf) > MAX_HANDSHAKE_BYTES or end + 4 > MAX_HANDSHAKE_BYTES:
                raise _Rejection(431, "too_large", f"handshake request over {MAX_HANDSHAKE_BYTES} bytes")
            if end < 0:
                return
            accept = self._check_request(bytes(conn.inbuf[:end]))
        except _Rejection as rejection:
            self._reject(conn, rejection)
            return
        del conn.inbuf[: end + 4]
        response = (
            "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Accept: {accept}\r\n\r\n"
        )
        conn.state = _OPEN
        self._open += 1
        self.stats.opened += 1
        logger.info("WebSocket client %s connected (%d open)", conn.peer, self._open)
        self._queue(conn, response.encode("ascii"), _HTTP)

    def _check_request(self, head: bytes) -> str:
        """The accept value for a valid request head; raises :class:`_Rejection` otherwise."""
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ")
        if len(parts) != 3 or parts[0] != "GET" or parts[2] != "HTTP/1.1":
            raise _Rejection(
                400, "bad_request", f"expected 'GET {self.path} HTTP/1.1', got {lines[0][:80]!r}"
            )
        fields = header_fields(lines[1:])
        if fields is None:
            raise _Rejection(400, "bad_request", "malformed header line")
        if urllib.parse.urlsplit(parts[1]).path != self.path:
            raise _Rejection(
                404, "not_found", f"no WebSocket stream at this path; the stream is at {self.path}"
            )
        if len(fields.get("host", [])) != 1:
            raise _Rejection(400, "bad_request", "exactly one Host header is required")
        if "websocket" not in tokens(fields, "upgrade") or "upgrade" not in tokens(fields, "connection"):
            raise _Rejection(
                400, "bad_request", "not a WebSocket upgrade (Upgrade: websocket, Connection: Upgrade)"
            )
        if fields.get("sec-websocket-version") != ["13"]:
            raise _Rejection(
                426, "bad_version", "WebSocket version 13 required", extra="Sec-WebSocket-Version: 13\r\n"
            )
        keys = fields.get("sec-websocket-key", [])
        try:
            valid_key = len(keys) == 1 and len(base64.b64decode(keys[0], validate=True)) == 16
        except ValueError:
            valid_key = False
        if not valid_key:
            raise _Rejection(400, "bad_request", "Sec-WebSocket-Key must be one base64 value of 16 bytes")
        origins = fields.get("origin", [])
        if self.allowed_origins is not None and origins and origins[0] not in self.allowed_origins:
            raise _Rejection(403, "forbidden_origin", f"origin {origins[0][:80]!r} not allowed")
        return accept_value(keys[0])

    def _reject(self, conn: _Client, rejection: _Rejection) -> None:
        self.stats.rejected[rejection.reason] += 1
        logger.debug("WebSocket handshake from %s refused: %s", conn.peer, rejection.message)
        body = (rejection.message + "\n").encode("latin-1", "replace")
        head = (
            f"HTTP/1.1 {rejection.status} {_HTTP_REASONS[rejection.status]}\r\n"
            f"Content-Type: text/plain; charset=utf-8\r\nContent-Length: {len(body)}\r\n"
            f"Connection: close\r\n{rejection.extra}\r\n"
        )
        conn.state, conn.deadline = _DRAINING, time.monotonic() + _LINGER_S
        conn.inbuf.clear()
        self._queue(conn, head.encode("latin-1") + body, _HTTP)

    def _frames(self, conn: _Client) -> None:
        while conn.state == _OPEN:
            try:
                parsed = parse_frame(conn.inbuf, masked=True, max_payload=MAX_CLIENT_MESSAGE_BYTES)
                if parsed is None:
                    return
                frame, used = parsed
                del conn.inbuf[:used]
                if frame.opcode == OP_PING:
                    self._queue(conn, encode_frame(OP_PONG, frame.payload), _CONTROL)
                elif frame.opcode == OP_CLOSE:
                    code, _ = parse_close(frame.payload)
                    self._start_close(conn, code, "")
                elif frame.opcode != OP_PONG:
                    conn.assembler.feed(frame)  # client messages are checked, then discarded
            except ProtocolError as err:
                self.stats.protocol_errors += 1
                logger.info("WebSocket client %s: %s; closing with %d", conn.peer, err.detail, err.code)
                self._start_close(conn, err.code, err.detail)

    def _start_close(self, conn: _Client, code: int, reason: str) -> None:
        """Queue a close frame, then shut the socket down once it is written; wait for EOF."""
        if conn.state == _OPEN:
            self._open -= 1
            logger.info("WebSocket client %s closing (code %d)", conn.peer, code)
        conn.state, conn.deadline = _DRAINING, time.monotonic() + _LINGER_S
        conn.inbuf.clear()
        self._queue(conn, encode_frame(OP_CLOSE, close_payload(code, reason)), _CONTROL)

    def _queue(self, conn: _Client, data: bytes, kind: int) -> bool:
        """Queue and try to write ``data``; drop the client when its queue is full. True if queued."""
        if len(conn.out) >= self.max_queue:
            self.stats.dropped_slow += 1
            logger.warning("WebSocket client %s dropped: %d frames waiting", conn.peer, len(conn.out))
            self._discard(conn, "too slow")
            return False
        conn.out.append((data, kind))
        self.stats.peak_queue = max(self.stats.peak_queue, len(conn.out))
        self._flush(conn)
        return not conn.closed

    def _flush(self, conn: _Client) -> None:
        while conn.out:
            data, kind = conn.out[0]
            try:
                n = conn.sock.send(memoryview(data)[conn.offset :])
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                self._discard(conn, f"write failed: {err}")
                return
            if kind != _HTTP:
                self.stats.bytes_sent += n
            conn.offset += n
            if conn.offset < len(data):
                break
            conn.out.popleft()
            conn.offset = 0
            if kind == _DATA:
                self.stats.frames_sent += 1
        if not conn.out and conn.state == _DRAINING and not conn.shut:
            conn.shut = True
            try:
                conn.sock.shutdown(socket.SHUT_WR)
            except OSError:
                pass
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if conn.out else 0)
        if events != conn.events:
            self._selector.modify(conn.sock, events, conn)
            conn.events = events

    def _discard(self, conn: _Client, why: str) -> None:
        if conn.closed:
            return
        if conn.state == _OPEN:
            self._open -= 1
            logger.info("WebSocket client %s gone: %s", conn.peer, why)
        conn.closed, conn.state = True, _CLOSED
        self._conns.remove(conn)
        self._selector.unregister(conn.sock)
        conn.sock.close()
        conn.out.clear()


# ---------------------------------------------------------------- client


def parse_url(url: str) -> tuple[str, int, str]:
    """(host, port, resource) of a ``ws://`` URL."""
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port
    except ValueError as err:
        raise StreamError(f"{url!r} is not a ws://HOST:PORT/PATH URL: {err}") from err
    scheme = parts.scheme.lower()
    if scheme == "wss":
        raise StreamError(
            f"{url!r}: wss:// needs TLS, which this WebSocket transport does not support; use ws:// "
            "(loopback), or a TLS-terminating proxy in front of the sender"
        )
    if scheme != "ws" or not parts.hostname:
        raise StreamError(f"{url!r} is not a ws://HOST:PORT/PATH URL (e.g. ws://127.0.0.1:9001/fba)")
    resource = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    return parts.hostname, port or 80, resource


class WebSocketReceiver:
    """A WebSocket client returning the binary messages (FBA packets) a server sends.

    Args:
        url: ``ws://host:port/path`` of the stream.
        timeout_s: time limit of the connection, the handshake, each write, and :meth:`recv`'s
            default wait [s].
        max_message_bytes: larger messages close the connection (1009) and raise [bytes].

    Raises:
        StreamError: bad or ``wss://`` URL, connection failed, or the handshake was refused or wrong.
    """

    def __init__(
        self, url: str, *, timeout_s: float = 5.0, max_message_bytes: int = DEFAULT_MAX_PACKET_BYTES
    ) -> None:
        if timeout_s <= 0 or max_message_bytes < 1:
            raise StreamError(
                f"timeout_s must be > 0 and max_message_bytes >= 1, got {timeout_s}, {max_message_bytes}"
            )
        host, port, resource = parse_url(url)
        self.url = url
        self.timeout_s = timeout_s
        self.max_message_bytes = max_message_bytes
        self.stats = ReceiverStats()
        self._buf = bytearray()
        self._assembler = Assembler(max_message_bytes)
        self._closed = False
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as err:
            raise StreamError(f"cannot connect to {url}: {err} (is the sender running?)") from err
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._handshake(host, port, resource)
        except BaseException:
            self._sock.close()
            self._closed = True
            raise

    def recv(self, timeout_s: float | None = None) -> bytes | None:
        """The next binary message, or ``None`` when none arrived within ``timeout_s``.

        Pings are answered on the way.

        Args:
            timeout_s: longest wait [s]; ``None`` = the constructor's ``timeout_s``; 0 = no wait.

        Raises:
            StreamClosedError: the server closed the stream (a close frame).
            StreamError: the connection broke, or a protocol error or an oversized message (the
                connection is then closed with 1002 / 1003 / 1009).
        """
        if self._closed:
            raise StreamError(f"the WebSocket connection to {self.url} is closed")
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else max(0.0, timeout_s))
        while True:
            message = self._next_message()
            if message is not None:
                return message
            self._sock.settimeout(max(0.0, deadline - time.monotonic()))
            try:
                chunk = self._sock.recv(_READ_CHUNK)
            except (TimeoutError, BlockingIOError):
                return None
            except OSError as err:
                self._abort()
                raise StreamError(f"{self.url}: connection failed: {err}") from err
            if not chunk:
                self._abort()
                raise StreamError(f"{self.url}: the server closed the connection without a close frame")
            self._buf += chunk

    def close(self) -> None:
        """Send a close frame (1000), wait briefly for the server's reply, and close the socket."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send_frame(OP_CLOSE, close_payload(CLOSE_NORMAL))
            deadline = time.monotonic() + min(self.timeout_s, _LINGER_S)
            while (remaining := deadline - time.monotonic()) > 0:  # until the server closes its side
                self._sock.settimeout(remaining)
                if not self._sock.recv(_READ_CHUNK):
                    break
        except OSError:
            pass
        self._sock.close()

    def __enter__(self) -> WebSocketReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ internals

    def _handshake(self, host: str, port: int, resource: str) -> None:
        key = base64.b64encode(secrets.token_bytes(16)).decode("ascii")
        host_field = (f"[{host}]" if ":" in host else host) + ("" if port == 80 else f":{port}")
        request = (
            f"GET {resource} HTTP/1.1\r\nHost: {host_field}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        deadline = time.monotonic() + self.timeout_s
        buf = bytearray()
        try:
            self._sock.sendall(request.encode("ascii"))
            while (end := buf.find(b"\r\n\r\n")) < 0:
                if len(buf) > MAX_HANDSHAKE_BYTES:
                    raise StreamError(f"{self.url}: handshake response over {MAX_HANDSHAKE_BYTES} bytes")
                self._sock.settimeout(max(1e-3, deadline - time.monotonic()))
                chunk = self._sock.recv(4096)
                if not chunk:
                    raise StreamError(f"{self.url}: the server closed the connection during the handshake")
                buf += chunk
        except TimeoutError as err:
            raise StreamError(f"{self.url}: no handshake response within {self.timeout_s} s") from err
        except OSError as err:
            raise StreamError(f"{self.url}: handshake failed: {err}") from err
        lines = buf[:end].decode("latin-1").split("\r\n")
        self._buf = bytearray(buf[end + 4 :])
        status = lines[0].split(" ", 2)
        if len(status) < 2 or status[1] != "101":
            raise StreamError(f"{self.url}: the server refused the WebSocket handshake: {lines[0][:120]!r}")
        fields = header_fields(lines[1:]) or {}
        expected = accept_value(key)
        got = fields.get("sec-websocket-accept", [])
        if "websocket" not in tokens(fields, "upgrade") or "upgrade" not in tokens(fields, "connection"):
            raise StreamError(
                f"{self.url}: handshake response lacks 'Upgrade: websocket, Connection: Upgrade'"
            )
        if got != [expected]:
            raise StreamError(
                f"{self.url}: Sec-WebSocket-Accept is {got[0] if got else None!r}, expected {expected!r} "
                "(not a WebSocket server, or a broken one)"
            )
        if fields.get("sec-websocket-extensions") or fields.get("sec-websocket-protocol"):
            raise StreamError(f"{self.url}: the server chose an extension or subprotocol none was offered")

    def _next_message(self) -> bytes | None:
        while True:
            try:
                parsed = parse_frame(self._buf, masked=False, max_payload=self.max_message_bytes)
                if parsed is None:
                    return None
                frame, used = parsed
                del self._buf[:used]
                if frame.opcode == OP_PING:
                    self.stats.pings += 1
                    self._send_frame(OP_PONG, frame.payload)
                elif frame.opcode == OP_CLOSE:
                    code, reason = parse_close(frame.payload)
                    self._abort(close_payload(code))
                    raise StreamClosedError(self.url, code, reason)
                elif frame.opcode != OP_PONG:
                    self.stats.frames += 1
                    message = self._assembler.feed(frame)
                    if message is None:
                        continue
                    if message[0] != OP_BINARY:
                        raise ProtocolError(CLOSE_UNSUPPORTED_DATA, "text message; the FBA stream is binary")
                    self.stats.messages += 1
                    self.stats.bytes += len(message[1])
                    return message[1]
            except ProtocolError as err:
                if err.code == CLOSE_TOO_BIG:
                    self.stats.oversized += 1
                self._abort(close_payload(err.code, err.detail))
                raise StreamError(
                    f"{self.url}: {err.detail}; connection closed with code {err.code}"
                ) from None

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        self._sock.settimeout(self.timeout_s)
        try:
            self._sock.sendall(encode_frame(opcode, payload, mask=True))
        except OSError as err:
            self._abort()
            raise StreamError(f"{self.url}: cannot write: {err}") from err

    def _abort(self, close_payload: bytes | None = None) -> None:
        """Close the connection, sending a close frame first when ``close_payload`` is given."""
        if self._closed:
            return
        self._closed = True
        if close_payload is not None:
            try:
                self._sock.settimeout(min(self.timeout_s, _LINGER_S))
                self._sock.sendall(encode_frame(OP_CLOSE, close_payload, mask=True))
            except OSError:
                pass
        self._sock.close()
