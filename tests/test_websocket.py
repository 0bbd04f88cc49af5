"""The WebSocket transport against the independent ``websockets`` library, itself, and raw sockets.

Every socket is on 127.0.0.1 with port 0 and every wait has a timeout. The broadcaster is not
thread-safe, so where a blocking client runs in the test thread one :class:`_Pumper` thread owns it.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import os
import random
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from retarget.fba import read_fba
from retarget.net.codec import FbaDecoder, FbaEncoder
from retarget.net.frame import frames_from_animations
from retarget.net.udp import StreamError
from retarget.net.websocket import (
    MAX_HANDSHAKE_BYTES,
    StreamClosedError,
    WebSocketBroadcaster,
    WebSocketReceiver,
)

websockets = pytest.importorskip("websockets", reason="the websockets library is a test extra")
from websockets.exceptions import ConnectionClosed  # noqa: E402
from websockets.sync.client import connect  # noqa: E402
from websockets.sync.server import ServerConnection, serve  # noqa: E402

WAIT_S = 2.0  # longest wait for any one network event [s]
SEND_BUDGET_S = 0.05  # longest a send() may take with a stalled client [s]
GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"


# ---------------------------------------------------------------- helpers


class _Pumper(threading.Thread):
    """Owns a broadcaster: pumps it, and once ``wait_clients`` are open sends ``packets`` once."""

    def __init__(
        self, bc: WebSocketBroadcaster, packets: Sequence[bytes] = (), wait_clients: int = 1
    ) -> None:
        super().__init__(daemon=True)
        self.bc, self.packets, self.wait_clients = bc, list(packets), wait_clients
        self.stop = threading.Event()
        self.sent_to: list[int] = []
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                self.bc.pump(0.005)
                if self.packets and not self.sent_to and self.bc.clients >= self.wait_clients:
                    self.sent_to = [self.bc.send(p) for p in self.packets]
        except BaseException as err:  # reported by finish()
            self.error = err

    def finish(self) -> None:
        self.stop.set()
        self.join(WAIT_S)
        assert not self.is_alive(), "pump thread did not stop"
        if self.error is not None:
            raise self.error


@contextlib.contextmanager
def _pumped(
    bc: WebSocketBroadcaster, packets: Sequence[bytes] = (), wait_clients: int = 1
) -> Iterator[_Pumper]:
    pumper = _Pumper(bc, packets, wait_clients)
    pumper.start()
    try:
        yield pumper
    finally:
        pumper.finish()


@contextlib.contextmanager
def _ws_server(handler: Callable[[ServerConnection], None]) -> Iterator[str]:
    """A ``websockets`` server in a thread; yields its ws:// URL."""
    server = serve(handler, "127.0.0.1", 0, open_timeout=WAIT_S, close_timeout=WAIT_S, ping_interval=None)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"ws://127.0.0.1:{server.socket.getsockname()[1]}/fba"
    finally:
        server.shutdown()
        thread.join(WAIT_S)


def _pump_read(bc: WebSocketBroadcaster, sock: socket.socket, *, until: bytes | None) -> tuple[bytes, bool]:
    """Pump ``bc`` and read ``sock`` until ``until`` is in the data (or EOF when ``None``).

    Returns:
        (data, eof)
    """
    sock.setblocking(False)
    data = bytearray()
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        bc.pump(0.005)
        try:
            chunk = sock.recv(65536)
        except BlockingIOError:
            continue
        if not chunk:
            return bytes(data), True
        data += chunk
        if until is not None and until in data:
            return bytes(data), False
    raise AssertionError(f"timed out waiting for {until!r}; got {bytes(data)[:200]!r}")


def _request(path: str = "/fba", *, key: str | None = None, version: str = "13", extra: str = "") -> bytes:
    key = base64.b64encode(os.urandom(16)).decode() if key is None else key
    lines = [f"GET {path} HTTP/1.1", "Host: 127.0.0.1", "Upgrade: websocket", "Connection: Upgrade"]
    if key:
        lines.append(f"Sec-WebSocket-Key: {key}")
    lines.append(f"Sec-WebSocket-Version: {version}")
    return ("\r\n".join(lines) + "\r\n" + extra + "\r\n").encode()


def _raw_client(bc: WebSocketBroadcaster, *, rcvbuf: int | None = None) -> tuple[socket.socket, bytes]:
    """A raw socket that completed a handshake; returns it and the bytes after the response."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(WAIT_S)
    sock.connect(bc.address)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(_request(key=key))
    data, eof = _pump_read(bc, sock, until=b"\r\n\r\n")
    head, _, rest = data.partition(b"\r\n\r\n")
    accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
    assert head.startswith(b"HTTP/1.1 101 "), head
    assert f"Sec-WebSocket-Accept: {accept}".encode() in head.split(b"\r\n")
    assert not eof
    return sock, rest


def _masked(opcode: int, payload: bytes, *, fin: bool = True) -> bytes:
    """A client frame built here, independently of the module under test."""
    key = os.urandom(4)
    body = bytes(b ^ key[i % 4] for i, b in enumerate(payload))
    n = len(payload)
    length = bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack("!H", n)
    return bytes([(0x80 if fin else 0) | opcode]) + length + key + body


def _close_code(frame: bytes) -> int:
    assert frame[0] == 0x88, f"expected a close frame, got {frame[:8]!r}"
    return struct.unpack_from("!H", frame, 2)[0]


@pytest.fixture
def bc() -> Iterator[WebSocketBroadcaster]:
    with WebSocketBroadcaster() as broadcaster:
        yield broadcaster


# ---------------------------------------------------------------- our server, their client


def test_broadcast_to_two_websockets_clients_arrives_identical_and_in_order() -> None:
    rng = random.Random(6455)
    sizes = [0, 1, 125, 126, 127, 1400, 65535, 65536, 70_000] + [rng.randint(1, 1400) for _ in range(40)]
    packets = [rng.randbytes(n) for n in sizes]
    bc = WebSocketBroadcaster(max_message_bytes=70_000, max_queue=len(packets) + 4)
    try:
        with _pumped(bc, packets, wait_clients=2) as pumper:
            with (
                connect(bc.url, open_timeout=WAIT_S, close_timeout=WAIT_S, ping_interval=None) as c1,
                connect(bc.url, open_timeout=WAIT_S, close_timeout=WAIT_S, ping_interval=None) as c2,
            ):
                got1 = [c1.recv(timeout=WAIT_S) for _ in packets]
                got2 = [c2.recv(timeout=WAIT_S) for _ in packets]
                assert c1.ping(b"still there?").wait(WAIT_S), "no pong for the client's ping"
                pumper.finish()
                bc.close()  # close frames 1001 while the clients are still open
                for client in (c1, c2):
                    with pytest.raises(ConnectionClosed) as info:
                        client.recv(timeout=WAIT_S)
                    assert info.value.rcvd is not None and info.value.rcvd.code == 1001
    finally:
        bc.close()
    assert got1 == packets and got2 == packets
    assert pumper.sent_to == [2] * len(packets)
    assert bc.stats.frames_sent == 2 * len(packets)
    assert bc.stats.opened == 2 and bc.stats.rejected_total == 0
    headers = sum(2 + (2 if 126 <= n < 65536 else 8 if n >= 65536 else 0) for n in sizes)
    assert bc.stats.bytes_sent >= 2 * (sum(sizes) + headers)


def test_client_close_is_answered_and_the_client_leaves(bc: WebSocketBroadcaster) -> None:
    with _pumped(bc):
        with connect(bc.url, open_timeout=WAIT_S, close_timeout=WAIT_S, ping_interval=None) as client:
            client.close()
            assert client.close_code == 1000  # our server echoed the close code
        deadline = time.monotonic() + WAIT_S
        while bc.clients and time.monotonic() < deadline:
            time.sleep(0.005)
    assert bc.clients == 0 and bc.stats.opened == 1


# ---------------------------------------------------------------- their server, our client


def test_receiver_against_websockets_server_fragments_and_ping() -> None:
    def handler(ws: ServerConnection) -> None:
        ws.send(b"\x00first")
        ws.send([b"frag-1,", b"frag-2,", b"frag-3"])  # one message in three frames
        pong = ws.ping(b"ping payload")
        ws.send(b"pong ok" if pong.wait(WAIT_S) else b"no pong")
        ws.close(1000, "done")

    with _ws_server(handler) as url, WebSocketReceiver(url, timeout_s=WAIT_S) as rx:
        assert rx.recv() == b"\x00first"
        assert rx.recv() == b"frag-1,frag-2,frag-3"
        assert rx.stats.frames >= 4 and rx.stats.messages == 2  # 1 + at least 3 (websockets may end
        # a fragmented message with an empty final frame)
        assert rx.recv() == b"pong ok"
        assert rx.stats.pings == 1
        with pytest.raises(StreamClosedError, match="close code 1000, normal closure: 'done'") as info:
            rx.recv()
        assert info.value.code == 1000
        with pytest.raises(StreamError, match="is closed"):
            rx.recv()


@pytest.mark.parametrize(
    ("message", "code", "oversized"),
    [
        (b"x" * 1401, 1009, 1),
        ([b"x" * 1000, b"y" * 1000], 1009, 1),  # fragments within the limit, message over it
        ("text, not binary", 1003, 0),
    ],
    ids=["oversized", "oversized_fragmented", "text"],
)
def test_receiver_refuses_a_bad_message_and_closes_with_its_code(
    message: bytes | list[bytes] | str, code: int, oversized: int
) -> None:
    codes: list[int | None] = []

    def handler(ws: ServerConnection) -> None:
        ws.send(message)
        try:
            ws.recv(timeout=WAIT_S)
        except ConnectionClosed as exc:
            codes.append(exc.rcvd.code if exc.rcvd else None)

    with _ws_server(handler) as url, WebSocketReceiver(url, timeout_s=WAIT_S, max_message_bytes=1400) as rx:
        with pytest.raises(StreamError, match=f"closed with code {code}"):
            rx.recv()
        assert rx.stats.oversized == oversized and rx.stats.messages == 0
        deadline = time.monotonic() + WAIT_S
        while not codes and time.monotonic() < deadline:
            time.sleep(0.005)
    assert codes == [code]


# ---------------------------------------------------------------- our server, our client, real data


def test_real_fba_stream_over_websocket_decodes_like_a_direct_decode(shared_data: Path) -> None:
    bap = read_fba(shared_data / "video" / "comprendpas.bap")
    encoder = FbaEncoder(stream_id=7, intra_interval=10)
    packets = [encoder.encode(frame) for frame in frames_from_animations(bap=bap)]
    direct = FbaDecoder()
    expected = [direct.decode(p) for p in packets]

    with WebSocketBroadcaster(max_queue=len(packets) + 4) as bc, _pumped(bc, packets) as pumper:
        with WebSocketReceiver(bc.url, timeout_s=WAIT_S) as rx:
            received = [rx.recv() for _ in packets]
            assert rx.recv(0.05) is None  # nothing more was sent
        pumper.finish()
        assert pumper.sent_to == [1] * len(packets)
    assert received == packets
    decoder = FbaDecoder()
    decoded = [decoder.decode(p) for p in received]  # type: ignore[arg-type]
    assert len(decoded) == bap.n_frames
    for got, want in zip(decoded, expected, strict=True):
        assert (got.seq, got.timestamp_ms, got.intra) == (want.seq, want.timestamp_ms, want.intra)
        np.testing.assert_array_equal(got.bap_mask, want.bap_mask)
        np.testing.assert_array_equal(got.bap_values, want.bap_values)
    assert sum(f.intra for f in decoded) == -(-bap.n_frames // 10)


def test_receiver_refused_by_our_server_with_wrong_path(bc: WebSocketBroadcaster) -> None:
    with _pumped(bc), pytest.raises(StreamError, match="refused the WebSocket handshake: 'HTTP/1.1 404"):
        WebSocketReceiver(bc.url.replace("/fba", "/nope"), timeout_s=WAIT_S)
    assert bc.stats.rejected["not_found"] == 1


# ---------------------------------------------------------------- handshakes and frames over raw sockets


@pytest.mark.parametrize(
    ("request_bytes", "status", "reason"),
    [
        (b"\x16\x03\x01\x02\x00garbage, maybe TLS\r\n\r\n", b"400", "bad_request"),
        (_request("/nope"), b"404", "not_found"),
        (_request(key=""), b"400", "bad_request"),
        (_request(key="dG9vIHNob3J0"), b"400", "bad_request"),  # not 16 bytes
        (_request(version="8"), b"426", "bad_version"),
        (b"GET /fba HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", b"400", "bad_request"),  # no upgrade
        (_request().replace(b"Host: 127.0.0.1\r\n", b""), b"400", "bad_request"),  # no Host
        (_request(extra="Origin: https://evil.example\r\n"), b"403", "forbidden_origin"),
        (b"GET /fba HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * MAX_HANDSHAKE_BYTES, b"431", "too_large"),
    ],
    ids=[
        "garbage",
        "wrong_path",
        "missing_key",
        "short_key",
        "version_8",
        "no_upgrade",
        "no_host",
        "origin",
        "oversized",
    ],
)
def test_bad_handshake_is_answered_counted_and_the_server_keeps_serving(
    request_bytes: bytes, status: bytes, reason: str
) -> None:
    with WebSocketBroadcaster(allowed_origins=("http://localhost:8000",)) as bc:
        with socket.create_connection(bc.address, timeout=WAIT_S) as bad:
            bad.sendall(request_bytes)
            data, eof = _pump_read(bc, bad, until=None)
        assert eof and data.startswith(b"HTTP/1.1 " + status + b" "), data[:80]
        if status == b"426":
            assert b"\r\nSec-WebSocket-Version: 13\r\n" in data
        assert bc.stats.rejected[reason] == 1 and bc.stats.rejected_total == 1
        assert bc.clients == 0 and bc.stats.opened == 0
        good, rest = _raw_client(bc)
        with good:
            assert bc.clients == 1
            assert bc.send(b"hello") == 1
            frame, _ = _pump_read(bc, good, until=b"hello")
            assert rest + frame == b"\x82\x05hello"


def test_allowed_origin_and_no_origin_are_let_in() -> None:
    with WebSocketBroadcaster(allowed_origins=("http://localhost:8000",)) as bc:
        with socket.create_connection(bc.address, timeout=WAIT_S) as sock:
            sock.sendall(_request(extra="Origin: http://localhost:8000\r\n"))
            data, _ = _pump_read(bc, sock, until=b"\r\n\r\n")
            assert data.startswith(b"HTTP/1.1 101 ")
        sock2, _ = _raw_client(bc)  # no Origin header
        sock2.close()
    assert bc.stats.opened == 2 and bc.stats.rejected_total == 0


def test_server_full_refuses_with_503() -> None:
    with WebSocketBroadcaster(max_clients=1) as bc:
        first, _ = _raw_client(bc)
        with first, socket.create_connection(bc.address, timeout=WAIT_S) as second:
            data, eof = _pump_read(bc, second, until=None)
            assert eof and data.startswith(b"HTTP/1.1 503 ")
            assert bc.stats.rejected["full"] == 1 and bc.clients == 1


def test_stalled_handshake_times_out() -> None:
    with WebSocketBroadcaster(handshake_timeout_s=0.1) as bc:
        with socket.create_connection(bc.address, timeout=WAIT_S) as sock:
            sock.sendall(b"GET /fba HTTP/1.1\r\n")  # and never the rest
            data, eof = _pump_read(bc, sock, until=None)
        assert eof and data == b""
        assert bc.stats.rejected["timeout"] == 1


@pytest.mark.parametrize(
    ("frame", "code"),
    [
        (b"\x82\x05hello", 1002),  # unmasked
        (b"\x82\xff" + struct.pack("!Q", 1 << 20) + os.urandom(4), 1009),  # announces 1 MiB
        (_masked(0x2, b"x" * 5000), 1009),
        (_masked(0x9, b"ping", fin=False), 1002),  # fragmented control frame
        (b"\xc2\x80" + os.urandom(4), 1002),  # RSV1 set
        (_masked(0x0, b"orphan"), 1002),  # continuation without a start
    ],
    ids=["unmasked", "oversized_header", "oversized", "fragmented_ping", "rsv1", "orphan_continuation"],
)
def test_bad_client_frame_closes_that_client_only(bc: WebSocketBroadcaster, frame: bytes, code: int) -> None:
    bad, _ = _raw_client(bc)
    good, _ = _raw_client(bc)
    with bad, good:
        bad.sendall(frame)
        data, eof = _pump_read(bc, bad, until=None)
        assert eof and _close_code(data) == code
        assert bc.stats.protocol_errors == 1 and bc.clients == 1
        assert bc.send(b"ok") == 1
        got, _ = _pump_read(bc, good, until=b"ok")
        assert got == b"\x82\x02ok"


def test_client_ping_data_and_close_are_handled(bc: WebSocketBroadcaster) -> None:
    sock, _ = _raw_client(bc)
    with sock:
        sock.sendall(_masked(0x1, b"ignored text") + _masked(0x2, b"ignored", fin=False) + _masked(0x0, b"!"))
        sock.sendall(_masked(0x9, b"are you there"))
        data, _ = _pump_read(bc, sock, until=b"are you there")
        assert data == b"\x8a\x0dare you there"  # only the pong: client data is discarded
        sock.sendall(_masked(0x8, struct.pack("!H", 1001) + b"bye"))
        data, eof = _pump_read(bc, sock, until=None)
        assert eof and _close_code(data) == 1001
    assert bc.stats.protocol_errors == 0 and bc.clients == 0


# ---------------------------------------------------------------- a slow client


def test_slow_client_is_dropped_without_blocking_and_the_queue_stays_bounded() -> None:
    max_queue = 8
    packet = bytes(range(256)) * 5 + bytes(120)  # 1400 bytes
    with WebSocketBroadcaster(max_queue=max_queue) as bc:
        slow, _ = _raw_client(bc, rcvbuf=4096)  # never reads
        fast, _ = _raw_client(bc)
        fast.setblocking(False)
        received = sends = 0
        with slow, fast:
            while sends < 20_000:
                sends += 1
                start = time.perf_counter()
                bc.send(packet)
                assert time.perf_counter() - start < SEND_BUDGET_S
                assert bc.stats.peak_queue <= max_queue
                with contextlib.suppress(BlockingIOError):
                    while chunk := fast.recv(1 << 20):
                        received += len(chunk)
                if bc.stats.dropped_slow:
                    break
            assert bc.stats.dropped_slow == 1 and bc.clients == 1
            assert bc.stats.peak_queue == max_queue  # the bound was reached, never passed
            deadline = time.monotonic() + WAIT_S
            while received < sends * (len(packet) + 4) and time.monotonic() < deadline:
                bc.pump(0.005)
                with contextlib.suppress(BlockingIOError):
                    while chunk := fast.recv(1 << 20):
                        received += len(chunk)
            assert received == sends * (len(packet) + 4)  # the fast client got every frame
            assert bc.send(packet) == 1


# ---------------------------------------------------------------- errors a user can act on


def test_wss_url_is_refused_as_tls_unsupported() -> None:
    with pytest.raises(
        StreamError, match="wss:// needs TLS, which this WebSocket transport does not support"
    ):
        WebSocketReceiver("wss://127.0.0.1:9001/fba")


@pytest.mark.parametrize("url", ["http://127.0.0.1:9001/fba", "ws:///fba", "ws://127.0.0.1:99999/fba"])
def test_bad_url_is_refused(url: str) -> None:
    with pytest.raises(StreamError, match="is not a ws://HOST:PORT/PATH URL"):
        WebSocketReceiver(url)


def test_unreachable_port_raises_a_clear_error() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # free now, nobody listens once closed
    with pytest.raises(StreamError, match=rf"cannot connect to ws://127.0.0.1:{port}/fba: .*sender running"):
        WebSocketReceiver(f"ws://127.0.0.1:{port}/fba", timeout_s=WAIT_S)


@contextlib.contextmanager
def _fake_server(reply: Callable[[str], bytes], *, hang_up: bool = False) -> Iterator[tuple[str, bytearray]]:
    """A one-connection raw server: answers the handshake with ``reply(key)``; yields (url, what it read)."""
    read = bytearray()
    with socket.create_server(("127.0.0.1", 0)) as server:

        def serve_one() -> None:
            conn, _ = server.accept()
            with conn:
                conn.settimeout(WAIT_S)
                request = conn.recv(4096)
                key = request.split(b"Sec-WebSocket-Key: ", 1)[1].split(b"\r\n", 1)[0].decode()
                conn.sendall(reply(key))
                if hang_up:
                    return
                with contextlib.suppress(OSError):
                    while chunk := conn.recv(4096):  # until the client hangs up
                        read.extend(chunk)

        thread = threading.Thread(target=serve_one, daemon=True)
        thread.start()
        yield f"ws://127.0.0.1:{server.getsockname()[1]}/fba", read
        thread.join(WAIT_S)


def _switching(key: str) -> bytes:
    accept = base64.b64encode(hashlib.sha1((key + GUID).encode()).digest()).decode()
    return (
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Accept: {accept}\r\n\r\n"
    ).encode()


def test_wrong_accept_value_is_refused() -> None:
    def reply(key: str) -> bytes:
        return _switching("not the client's key")

    with _fake_server(reply) as (url, _):
        with pytest.raises(StreamError, match="Sec-WebSocket-Accept is '.*', expected"):
            WebSocketReceiver(url, timeout_s=WAIT_S)


def test_masked_server_frame_is_a_protocol_error_closed_with_1002() -> None:
    def reply(key: str) -> bytes:
        mask = b"\x01\x02\x03\x04"
        return _switching(key) + b"\x82\x85" + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(b"hello"))

    with _fake_server(reply) as (url, read), WebSocketReceiver(url, timeout_s=WAIT_S) as rx:
        with pytest.raises(
            StreamError, match="server frames must not be masked; connection closed with code 1002"
        ):
            rx.recv()
    assert read[0] == 0x88 and read[1] & 0x80  # the client's masked close frame
    key, body = read[2:6], read[6 : 6 + (read[1] & 0x7F)]
    assert struct.unpack("!H", bytes(b ^ key[i % 4] for i, b in enumerate(body[:2])))[0] == 1002


def test_server_hanging_up_without_close_frame_is_a_clear_error() -> None:
    def reply(key: str) -> bytes:
        return _switching(key) + b"\x82\x02hi"

    with _fake_server(reply, hang_up=True) as (url, _), WebSocketReceiver(url, timeout_s=WAIT_S) as rx:
        assert rx.recv() == b"hi"
        with pytest.raises(StreamError, match="closed the connection without a close frame"):
            rx.recv()


def test_broadcaster_bind_failure_and_remote_host_are_clear_errors() -> None:
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        with pytest.raises(StreamError, match=f"cannot listen for WebSocket clients on 127.0.0.1:{port}"):
            WebSocketBroadcaster(port=port)
    with pytest.raises(StreamError, match="refusing to listen on '0.0.0.0': only loopback"):
        WebSocketBroadcaster("0.0.0.0")
    with pytest.raises(StreamError, match="max_queue"):
        WebSocketBroadcaster(max_queue=0)


def test_closed_broadcaster_and_oversized_packet_raise(bc: WebSocketBroadcaster) -> None:
    with pytest.raises(StreamError, match="limit max_message_bytes=1400"):
        bc.send(bytes(1401))
    bc.close()
    with pytest.raises(StreamError, match="is closed"):
        bc.send(b"late")


def test_wait_for_client_returns_when_one_connects_and_times_out_without():
    import threading

    with WebSocketBroadcaster() as server:
        assert server.wait_for_client(0.2) is False
        joined = threading.Event()

        def join() -> None:
            with connect(server.url, open_timeout=WAIT_S):
                joined.set()
                time.sleep(0.5)

        thread = threading.Thread(target=join, daemon=True)
        thread.start()
        assert server.wait_for_client(WAIT_S) is True
        assert server.clients == 1
        thread.join(WAIT_S)
        assert joined.is_set()


def test_pump_counts_each_client_opened_once_with_those_wait_for_client_opened(
    bc: WebSocketBroadcaster,
) -> None:
    """pump()'s return is the streamer's cue for an intra frame: every new client in one pump."""
    assert bc.pump() == 0
    with contextlib.ExitStack() as stack:

        def connect_raw(path: str = "/fba") -> None:
            sock = stack.enter_context(socket.create_connection(bc.address, timeout=WAIT_S))
            sock.sendall(_request(path))

        connect_raw()
        assert bc.wait_for_client(WAIT_S)
        assert bc.pump() == 1  # opened by wait_for_client, counted by the next pump
        assert bc.pump() == 0
        connect_raw()
        connect_raw("/nope")  # refused: not counted
        connect_raw()
        opened = 0
        deadline = time.monotonic() + WAIT_S
        while (bc.clients < 3 or bc.stats.rejected_total < 1) and time.monotonic() < deadline:
            opened += bc.pump(0.005)
        assert opened == 2 and bc.clients == bc.stats.opened == 3
        assert bc.stats.rejected["not_found"] == 1
        assert bc.pump(0.01) == 0
