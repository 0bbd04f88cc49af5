"""FBA packets over WebSocket: :class:`WebSocketBroadcaster`, a server on ``websockets``' sans-I/O protocol.

What for: a browser can receive the animation stream that :mod:`retarget.net.udp` carries to
native receivers (``new WebSocket("ws://127.0.0.1:PORT/fba")`` with ``binaryType = "arraybuffer"``).
The sender is the server: clients connect, and every :meth:`~WebSocketBroadcaster.send` goes to all
of them as one binary message per FBA packet (opaque bytes, see :mod:`retarget.net.codec`).
:class:`~retarget.net.websocket_receiver.WebSocketReceiver` is the client side.

The server runs in the caller's frame loop, without a thread or asyncio: a non-blocking
:mod:`selectors` loop moves the bytes, and one :class:`websockets.server.ServerProtocol` per
connection does the handshake and the RFC 6455 framing (pings answered, close frames echoed,
protocol errors closed with their code). Plain HTTP ``GET`` requests of other paths are answered
by a :class:`~retarget.net.page.WebSite`: ``/`` is the browser client (it decodes the stream and
renders the avatar; it counts the packets in ``window.fbaStream``), ``/avatar.json`` the avatar
it draws; other paths get ``404``. A response may take as long as the client keeps reading: a
connection is dropped once nothing of it could be written for a second.

Limits: a handshake request of at most 8 KiB (``431``), complete within ``handshake_timeout_s``; at
most ``max_clients`` connections (``503``); at most ``max_queue`` writes waiting per client: a
client that falls further behind is dropped, so :meth:`~WebSocketBroadcaster.send` never blocks.
Memory is bounded per client by ``max_queue`` frames of at most ``max_message_bytes + 10`` bytes.
Client messages (at most 4 KiB, else close 1009) are discarded: the stream is one way.

Safety: loopback unless ``allow_remote=True``; the ``Origin`` of browsers is checked
(:func:`~retarget.net.origins.origin_allowed`: loopback pages and the page at ``/`` are let in,
other origins get ``403`` unless listed in ``allowed_origins``). No TLS: put a TLS-terminating proxy
in front for remote browsers. Not thread-safe: call one broadcaster from one thread.
"""

from __future__ import annotations

import email.utils
import logging
import os
import selectors
import socket
import time
import urllib.parse
from collections import deque
from collections.abc import Callable, Collection
from dataclasses import dataclass, field

from websockets.datastructures import Headers, MultipleValuesError
from websockets.frames import CloseCode
from websockets.http11 import Request, Response
from websockets.protocol import CONNECTING, OPEN
from websockets.server import ServerProtocol

from retarget.net.defaults import DEFAULT_MAX_PACKET_BYTES
from retarget.net.origins import check_origins, origin_allowed
from retarget.net.page import HttpAnswer, WebSite
from retarget.net.udp import StreamError, bare_host, check_listen_host

logger = logging.getLogger(__name__)

#: Largest handshake request the broadcaster reads [bytes].
MAX_HANDSHAKE_BYTES = 8192
#: Largest message a client may send to the broadcaster (it is discarded) [bytes].
MAX_CLIENT_MESSAGE_BYTES = 4096
_READ_CHUNK = 65536
_LINGER_S = 1.0

#: Every reason :attr:`BroadcastStats.rejected` counts.
REJECT_REASONS = ("bad_request", "not_found", "forbidden_origin", "too_large", "full", "timeout")
_REASON_OF_STATUS = {403: "forbidden_origin", 404: "not_found", 431: "too_large", 503: "full"}

# What a queued write is: an HTTP response, a control frame, a packet, or the end of our side.
_HTTP, _CONTROL, _DATA, _EOF = 0, 1, 2, 3
#: websockets logs every connection at INFO; the broadcaster logs what matters itself (set this
#: logger to DEBUG to trace handshakes and frames).
_PROTOCOL_LOGGER = logging.getLogger(f"{__name__}.protocol")
_PROTOCOL_LOGGER.setLevel(logging.WARNING)


@dataclass
class BroadcastStats:
    """Counters of one :class:`WebSocketBroadcaster` (they only ever grow).

    Attributes:
        accepted: TCP connections accepted.
        opened: WebSocket handshakes completed.
        rejected: reason -> connections refused before or during the handshake (see
            :data:`REJECT_REASONS`).
        pages: ``GET /`` requests answered with the stream's page.
        files: other plain HTTP requests answered (the page's scripts, ``/avatar.json``).
        dropped_slow: clients dropped because their outgoing queue was full.
        protocol_errors: clients closed for a protocol error (close code 1002, 1007 or 1009).
        frames_sent: binary (packet) frames completely written to client sockets, per client.
        bytes_sent: WebSocket frame bytes written to client sockets (headers included) [bytes].
        peak_queue: most writes ever waiting for one client (at most ``max_queue``).
    """

    accepted: int = 0
    opened: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))
    pages: int = 0
    files: int = 0
    dropped_slow: int = 0
    protocol_errors: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0
    peak_queue: int = 0

    @property
    def rejected_total(self) -> int:
        """All refused connections."""
        return sum(self.rejected.values())


# ---------------------------------------------------------------- server


class _Client:
    """One connection: its socket, its protocol state machine, and the bytes waiting to be written."""

    def __init__(self, sock: socket.socket, peer: str, deadline: float) -> None:
        self.sock = sock
        self.peer = peer
        self.own: tuple[str, int] = sock.getsockname()[:2]
        self.protocol = ServerProtocol(max_size=MAX_CLIENT_MESSAGE_BYTES, logger=_PROTOCOL_LOGGER)
        self.deadline = deadline  # end of the handshake, then of the wait for the peer to close
        self.handshake_bytes = 0
        self.answered = False  # an HTTP response (101 or a refusal) was queued, or the request was garbage
        self.is_open = False  # counted in WebSocketBroadcaster.clients
        self.draining = False  # closing: waiting for the peer's EOF until ``deadline``
        self.failed = False  # counted in protocol_errors
        self.out: deque[tuple[bytes, int]] = deque()
        self.offset = 0
        self.events = selectors.EVENT_READ
        self.closed = False


class WebSocketBroadcaster:
    """A WebSocket server sending every FBA packet to all connected clients, without blocking.

    Args:
        host: address to listen on; loopback unless ``allow_remote``.
        port: port to listen on (0 = any free port, see :attr:`address`).
        max_clients: connections served at once (handshaking or open); more are refused with 503.
        max_queue: writes waiting per client at most; a client that needs more is dropped.
        path: the URL path clients must request (others get 404, ``/`` the stream's page).
        max_message_bytes: largest packet :meth:`send` accepts [bytes].
        allow_remote: allow listening on a non-loopback address.
        allowed_origins: browser origins allowed beyond the default ones (see
            :func:`~retarget.net.origins.origin_allowed`): ``scheme://host[:port]``, ``null``,
            or ``*`` for any.
        handshake_timeout_s: a connection must complete its handshake within this [s].
        clock: the time [s] handshake and closing deadlines are measured with (monotonic).
        avatar_json: the avatar document served at ``/avatar.json`` for the browser client, or a
            function making it on the first request (:func:`retarget.web_avatar.avatar_scene_json`);
            ``None``: the shipped avatar's.

    Raises:
        StreamError: bad option or origin, non-loopback host without ``allow_remote``, or the
            bind failed.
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
        allowed_origins: Collection[str] = (),
        handshake_timeout_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
        avatar_json: bytes | Callable[[], bytes] | None = None,
    ) -> None:
        check_listen_host(host, allow_remote=allow_remote)
        if max_clients < 1 or max_queue < 1 or max_message_bytes < 1 or handshake_timeout_s <= 0:
            raise StreamError(
                "max_clients, max_queue and max_message_bytes must be >= 1 and handshake_timeout_s > 0; "
                f"got {max_clients}, {max_queue}, {max_message_bytes}, {handshake_timeout_s}"
            )
        if not path.startswith("/") or path == "/" or any(c in path for c in " ?#\"'<>\\`\r\n"):
            raise StreamError(f"path must start with '/' and hold no space, quote, '?' or '#', got {path!r}")
        self._site = WebSite(path, avatar_json=avatar_json)
        if path in self._site.paths:
            raise StreamError(
                f"path {path!r} is taken by the browser client's files: {list(self._site.paths)}"
            )
        self.allowed_origins = check_origins(allowed_origins)
        name = bare_host(host)
        listener = socket.socket(socket.AF_INET6 if ":" in name else socket.AF_INET, socket.SOCK_STREAM)
        try:
            if os.name != "nt":  # on Windows SO_REUSEADDR lets another process take the port
                listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((name, int(port)))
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
        self.handshake_timeout_s = handshake_timeout_s
        self.stats = BroadcastStats()
        self._clock = clock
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
    def page_url(self) -> str:
        """``http://host:port/``: the browser client (it decodes the stream and renders the avatar)."""
        return "http" + self.url[2 : -len(self.path)] + "/"

    @property
    def page_built(self) -> bool:
        """Whether ``/`` serves the built browser client (else the small packet-counting page)."""
        return self._site.built

    @property
    def clients(self) -> int:
        """Clients with an open WebSocket (handshake done, not closing)."""
        return self._open

    def send(self, packet: bytes, *, pump: bool = True) -> int:
        """Service the sockets, then queue ``packet`` as one binary message to every open client.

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
        elif self._closed:
            raise StreamError(f"the WebSocket broadcaster on {self.url} is closed")
        queued = 0
        for conn in [c for c in self._conns if c.is_open]:
            conn.protocol.send_binary(packet)
            queued += self._transmit(conn, _DATA)
        return queued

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
        deadline = self._clock() + timeout_s
        while self.clients < 1:
            remaining = deadline - self._clock()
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
        self._closed = True
        self._selector.unregister(self._listener)
        self._listener.close()
        for conn in list(self._conns):
            if conn.is_open:
                conn.protocol.send_close(CloseCode.GOING_AWAY, "sender closed")
                self._transmit(conn, _CONTROL)
            elif not conn.answered:
                self._discard(conn, "sender closed")
        deadline = self._clock() + max(0.0, timeout_s)
        while self._conns and (remaining := deadline - self._clock()) > 0:
            self._service(min(remaining, 0.05))
        for conn in list(self._conns):
            self._discard(conn, "sender closed")
        self._selector.close()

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
        now = self._clock()
        for conn in [c for c in self._conns if not c.is_open and now >= c.deadline]:
            if not conn.answered:
                self.stats.rejected["timeout"] += 1
            self._discard(conn, "closing timed out" if conn.answered else "handshake timed out")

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
                conn = _Client(sock, f"{addr[0]}:{addr[1]}", self._clock() + self.handshake_timeout_s)
            except OSError as err:  # the peer is already gone
                logger.debug("WebSocket connection from %s lost at once: %s", addr, err)
                sock.close()
                continue
            self.stats.accepted += 1
            busy = sum(not c.draining for c in self._conns)
            self._conns.append(conn)
            self._selector.register(sock, selectors.EVENT_READ, conn)
            if busy >= self.max_clients:
                self._refuse(conn, 503, f"server full ({self.max_clients} clients)")
            lingering = [c for c in self._conns if c.draining]
            if len(lingering) > self.max_clients:  # bound the connections waiting to close
                self._discard(lingering[0], "too many closing connections")

    def _read(self, conn: _Client) -> None:
        try:
            data = conn.sock.recv(_READ_CHUNK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as err:
            self._discard(conn, f"read failed: {err}")
            return
        if not data:
            self._discard(conn, "peer closed the connection")
            return
        protocol = conn.protocol
        connecting = protocol.state is CONNECTING
        if connecting and not conn.answered:
            conn.handshake_bytes += len(data)
            if conn.handshake_bytes > MAX_HANDSHAKE_BYTES:
                self._refuse(conn, 431, f"handshake request over {MAX_HANDSHAKE_BYTES} bytes")
                return
        protocol.receive_data(data)
        for event in protocol.events_received():
            if isinstance(event, Request):
                self._handshake(conn, event)
            # client frames: pings are answered and closes echoed by the protocol; data is discarded
        if connecting and protocol.handshake_exc is not None and not conn.answered:
            conn.answered = True  # not an HTTP request at all: the protocol hangs up without a reply
            self.stats.rejected["bad_request"] += 1
            logger.debug("WebSocket handshake from %s refused: %s", conn.peer, protocol.handshake_exc)
        failure = protocol.parser_exc
        if conn.is_open and failure is not None and not isinstance(failure, EOFError) and not conn.failed:
            conn.failed = True
            self.stats.protocol_errors += 1
            code = protocol.close_sent.code if protocol.close_sent is not None else None
            logger.info("WebSocket client %s: %s; closing with %s", conn.peer, failure, code)
        self._transmit(conn, _HTTP if connecting else _CONTROL)

    def _handshake(self, conn: _Client, request: Request) -> None:
        protocol = conn.protocol
        path = urllib.parse.urlsplit(request.path).path
        if path != self.path:
            answer = self._site.answer(path)
            if answer is None:
                self._refuse(conn, 404, f"no WebSocket stream at this path; the stream is at {self.path}")
                return
            if path == "/":
                self.stats.pages += 1
            else:
                self.stats.files += 1
            self._answer(conn, _http_response(answer))
            return
        try:
            origin = request.headers.get("Origin")
        except MultipleValuesError:
            self._refuse(conn, 400, "more than one Origin header")
            return
        if not origin_allowed(origin, conn.own, self.allowed_origins):
            self._refuse(
                conn,
                403,
                f"origin {str(origin)[:80]!r} not allowed (retarget send --ws-allow-origin lets it in)",
            )
            return
        response = protocol.accept(request)
        if response.status_code != 101:
            self._count_refusal(conn, response.status_code, protocol.handshake_exc)
        self._answer(conn, response)
        if protocol.state is OPEN:
            conn.is_open = True
            self._open += 1
            self.stats.opened += 1
            logger.info("WebSocket client %s connected (%d open)", conn.peer, self._open)

    def _refuse(self, conn: _Client, status: int, message: str) -> None:
        self._count_refusal(conn, status, message)
        self._answer(conn, conn.protocol.reject(status, message + "\n"))
        self._transmit(conn, _HTTP)

    def _count_refusal(self, conn: _Client, status: int, why: object) -> None:
        self.stats.rejected[_REASON_OF_STATUS.get(status, "bad_request")] += 1
        logger.debug("WebSocket handshake from %s refused (%d): %s", conn.peer, status, why)

    def _answer(self, conn: _Client, response: Response) -> None:
        conn.answered = True
        conn.protocol.send_response(response)

    def _transmit(self, conn: _Client, kind: int) -> int:
        """Queue what the protocol has to send, then track its state; 1 if the client is still there."""
        protocol = conn.protocol
        for data in protocol.data_to_send():
            if not self._queue(conn, data, _EOF if not data else kind):
                return 0
        if conn.is_open and protocol.state is not OPEN:
            conn.is_open = False
            self._open -= 1
            logger.info("WebSocket client %s closing (%d open)", conn.peer, self._open)
        if not conn.draining and (protocol.close_expected() or protocol.state > OPEN):
            conn.draining = True
            conn.deadline = self._clock() + _LINGER_S
        return int(not conn.closed)

    def _queue(self, conn: _Client, data: bytes, kind: int) -> bool:
        """Queue and try to write ``data``; drop the client when its queue is full. True if queued."""
        if conn.closed:
            return False
        if len(conn.out) >= self.max_queue:
            self.stats.dropped_slow += 1
            logger.warning("WebSocket client %s dropped: %d writes waiting", conn.peer, len(conn.out))
            self._discard(conn, "too slow")
            return False
        conn.out.append((data, kind))
        self.stats.peak_queue = max(self.stats.peak_queue, len(conn.out))
        self._flush(conn)
        return not conn.closed

    def _flush(self, conn: _Client) -> None:
        while conn.out:
            data, kind = conn.out[0]
            if kind == _EOF:
                conn.out.popleft()
                try:
                    conn.sock.shutdown(socket.SHUT_WR)
                except OSError:
                    pass
                continue
            try:
                n = conn.sock.send(memoryview(data)[conn.offset :])
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                self._discard(conn, f"write failed: {err}")
                return
            if kind != _HTTP:
                self.stats.bytes_sent += n
            if conn.draining and n:  # a long answer may take as long as the client keeps reading
                conn.deadline = self._clock() + _LINGER_S
            conn.offset += n
            if conn.offset < len(data):
                break
            conn.out.popleft()
            conn.offset = 0
            if kind == _DATA:
                self.stats.frames_sent += 1
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if conn.out else 0)
        if events != conn.events:
            self._selector.modify(conn.sock, events, conn)
            conn.events = events

    def _discard(self, conn: _Client, why: str) -> None:
        if conn.closed:
            return
        if conn.is_open:
            conn.is_open = False
            self._open -= 1
            logger.info("WebSocket client %s gone: %s", conn.peer, why)
        conn.closed = True
        self._conns.remove(conn)
        self._selector.unregister(conn.sock)
        conn.sock.close()
        conn.out.clear()


def _http_response(answer: HttpAnswer) -> Response:
    headers = Headers(
        [
            ("Date", email.utils.formatdate(usegmt=True)),
            ("Connection", "close"),
            ("Content-Length", str(len(answer.body))),
            ("Content-Type", answer.content_type),
            ("Cache-Control", "no-store"),
            *answer.headers,
        ]
    )
    reason = {200: "OK", 500: "Internal Server Error"}.get(answer.status, "")
    return Response(answer.status, reason, headers, answer.body)
