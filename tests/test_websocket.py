"""The WebSocket transport: our broadcaster against the ``websockets`` client and raw sockets, our
receiver against a ``websockets`` server, and the project's own rules (queueing, slow clients,
origins, limits, stats).

Every socket is on loopback with port 0 and every wait has a timeout. The broadcaster is not
thread-safe, so where a blocking client runs in the test thread one :class:`Pumper` thread owns it.
The RFC 6455 framing itself is the ``websockets`` package's and is not re-tested here.
"""

from __future__ import annotations

import base64
import contextlib
import os
import random
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from net_helpers import WAIT_S, FakeClock, pumped
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect
from websockets.sync.server import ServerConnection, serve

from retarget.fba import read_fba
from retarget.net.codec import FbaDecoder, FbaEncoder
from retarget.net.frame import frames_from_animations
from retarget.net.origins import check_origins, origin_allowed
from retarget.net.udp import StreamError
from retarget.net.websocket import MAX_HANDSHAKE_BYTES, WebSocketBroadcaster
from retarget.net.websocket_receiver import StreamClosedError, WebSocketReceiver

#: Generous limit on one send() with a stalled client, for the real-time check only [s].
SEND_BUDGET_S = 0.5


# ---------------------------------------------------------------- helpers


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


def _connect(url: str, **kwargs: object):  # noqa: ANN202 - a websockets ClientConnection
    return connect(url, open_timeout=WAIT_S, close_timeout=WAIT_S, ping_interval=None, proxy=None, **kwargs)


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
        except ConnectionResetError:
            return bytes(data), True
        if not chunk:
            return bytes(data), True
        data += chunk
        if until is not None and until in data:
            return bytes(data), False
    raise AssertionError(f"timed out waiting for {until!r}; got {bytes(data)[:200]!r}")


def _request(path: str = "/fba", *, extra: str = "") -> bytes:
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [f"GET {path} HTTP/1.1", "Host: 127.0.0.1", "Upgrade: websocket", "Connection: Upgrade"]
    lines += [f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13"]
    return ("\r\n".join(lines) + "\r\n" + extra + "\r\n").encode()


def _raw_client(bc: WebSocketBroadcaster, *, rcvbuf: int | None = None) -> socket.socket:
    """A raw socket that completed a handshake (and read exactly the response)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(WAIT_S)
    sock.connect(bc.address)
    sock.sendall(_request())
    data, eof = _pump_read(bc, sock, until=b"\r\n\r\n")
    head, _, rest = data.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 101 ") and not eof and rest == b"", data
    return sock


def _masked(opcode: int, payload: bytes, *, fin: bool = True) -> bytes:
    """A client frame built here, independently of the code under test."""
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


# ---------------------------------------------------------------- our server, the websockets client


def test_broadcast_to_two_websockets_clients_arrives_identical_and_in_order() -> None:
    rng = random.Random(6455)
    sizes = [0, 1, 125, 126, 127, 1400, 65535, 65536, 70_000] + [rng.randint(1, 1400) for _ in range(40)]
    packets = [rng.randbytes(n) for n in sizes]
    bc = WebSocketBroadcaster(max_message_bytes=70_000, max_queue=len(packets) + 4)
    try:
        with pumped(bc, packets, wait_clients=2) as pumper:
            with _connect(bc.url) as c1, _connect(bc.url) as c2:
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
    with pumped(bc):
        with _connect(bc.url) as client:
            client.close()
            assert client.close_code == 1000  # our server echoed the close code
        deadline = time.monotonic() + WAIT_S
        while bc.clients and time.monotonic() < deadline:
            time.sleep(0.005)
    assert bc.clients == 0 and bc.stats.opened == 1


def test_page_at_root_points_at_the_stream_and_is_counted(bc: WebSocketBroadcaster) -> None:
    with socket.create_connection(bc.address, timeout=WAIT_S) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        data, eof = _pump_read(bc, sock, until=None)
    head, _, body = data.partition(b"\r\n\r\n")
    assert eof and head.startswith(b"HTTP/1.1 200 OK\r\n")
    assert b"Content-Type: text/html; charset=utf-8" in head.split(b"\r\n")
    if bc.page_built:  # the browser client (make web); tests/test_web_page.py checks it further
        assert b'<meta name="retarget-stream" content="/fba">' in body and b'src="app.js"' in body
    else:  # the packet-counting page
        assert b'`ws://${location.host}` + "/fba"' in body and b"new WebSocket(url)" in body
    assert bc.stats.pages == 1 and bc.stats.opened == 0 and bc.stats.rejected_total == 0
    assert bc.page_url == f"http://127.0.0.1:{bc.address[1]}/"


# ---------------------------------------------------------------- origins


def test_origin_policy_lets_in_loopback_pages_and_its_own_and_refuses_the_rest() -> None:
    own = ("192.168.1.20", 9001)
    for origin in (
        None,  # not a browser
        "http://localhost",
        "http://localhost:3000",
        "http://127.0.0.1:8000",
        "http://127.0.0.2",
        "https://127.255.0.9:443",
        "http://[::1]:8080",
        "http://192.168.1.20:9001",  # the page the broadcaster serves at /
    ):
        assert origin_allowed(origin, own), origin
    assert origin_allowed("http://192.168.1.20:9001", ("::ffff:192.168.1.20", 9001))  # dual-stack socket
    assert origin_allowed("http://[fe80::7]:9001", ("fe80::7%eth0", 9001))  # link-local, with its scope
    for origin in (
        "http://192.168.1.20:9002",  # same host, another server
        "https://192.168.1.20:9001",  # not what the broadcaster serves
        "http://evil.example",
        "http://localhost.evil.example",
        "http://128.0.0.1",
        "null",  # file:// pages and sandboxed frames of any site
        "",
        "http://127.0.0.1:8000/path",
        "ws://127.0.0.1:9001",
    ):
        assert not origin_allowed(origin, own), origin
    assert origin_allowed("http://evil.example", own, {"*"})
    assert origin_allowed("null", own, {"null"})
    assert origin_allowed("http://EVIL.example:80", own, {"http://evil.example"})  # normalised
    assert not origin_allowed("http://evil.example:81", own, {"http://evil.example"})


def test_bad_allowed_origin_is_refused_with_the_forms_that_work() -> None:
    assert check_origins(["*", "null", "http://10.0.0.2:8000"]) == {"*", "null", "http://10.0.0.2:8000"}
    for bad in ("10.0.0.2:8000", "http://host/page.html", "http://"):
        with pytest.raises(StreamError, match=r"not a browser origin: give scheme://host\[:port\]"):
            WebSocketBroadcaster(allowed_origins=[bad])


@pytest.mark.parametrize(
    ("allowed", "origin", "opened"),
    [
        ((), "http://localhost:5173", True),
        ((), "http://127.0.0.2:8000", True),
        ((), None, True),
        ((), "http://evil.example", False),
        (("http://evil.example",), "http://evil.example", True),
        (("*",), "http://evil.example", True),
    ],
    ids=["localhost", "loopback_127_0_0_2", "no_origin", "foreign", "foreign_allowed", "any"],
)
def test_websockets_client_with_an_origin_is_let_in_or_refused_with_403(
    allowed: tuple[str, ...], origin: str | None, opened: bool
) -> None:
    with WebSocketBroadcaster(allowed_origins=allowed) as bc, pumped(bc, [b"hello"]):
        if opened:
            with _connect(bc.url, origin=origin) as client:
                assert client.recv(timeout=WAIT_S) == b"hello"
        else:
            with pytest.raises(InvalidStatus) as info:
                _connect(bc.url, origin=origin)
            assert info.value.response.status_code == 403
            assert b"--ws-allow-origin" in info.value.response.body
    assert bc.stats.opened == int(opened)
    assert bc.stats.rejected["forbidden_origin"] == int(not opened)


def _non_loopback_address() -> str | None:
    """An address of this machine outside loopback (the route out), or None without one."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: nothing is sent, a route is looked up
        except OSError:
            return None
        address = probe.getsockname()[0]
    return None if address.startswith("127.") or address == "0.0.0.0" else address


def test_remote_broadcaster_lets_in_the_page_it_serves_and_no_other_page() -> None:
    address = _non_loopback_address()
    if address is None:
        pytest.skip("no non-loopback IPv4 address on this machine")
    with WebSocketBroadcaster("0.0.0.0", allow_remote=True) as bc, pumped(bc, [b"hi"]):
        port = bc.address[1]
        url = f"ws://{address}:{port}/fba"
        with _connect(url, origin=f"http://{address}:{port}") as client:  # the page at http://ADDRESS:PORT/
            assert client.recv(timeout=WAIT_S) == b"hi"
        for foreign in (f"http://{address}:{port + 1}", "http://rebound.example:" + str(port)):
            with pytest.raises(InvalidStatus, match="403"):
                _connect(url, origin=foreign)
    assert bc.stats.opened == 1 and bc.stats.rejected["forbidden_origin"] == 2


# ---------------------------------------------------------------- their server, our receiver


def test_receiver_against_websockets_server_joins_fragments_and_reports_the_close() -> None:
    def handler(ws: ServerConnection) -> None:
        ws.send(b"\x00first")
        ws.send([b"frag-1,", b"frag-2,", b"frag-3"])  # one message in three frames
        ws.close(1000, "done")

    with _ws_server(handler) as url, WebSocketReceiver(url, timeout_s=WAIT_S) as rx:
        assert rx.recv() == b"\x00first"
        assert rx.recv() == b"frag-1,frag-2,frag-3"
        assert rx.stats.messages == 2 and rx.stats.bytes == 6 + 20
        with pytest.raises(StreamClosedError, match="close code 1000, OK: 'done'") as info:
            rx.recv()
        assert info.value.code == 1000 and info.value.normal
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
    done = threading.Event()

    def handler(ws: ServerConnection) -> None:
        try:
            ws.send(message)  # the client may close while a fragmented message is still going out
            ws.recv(timeout=WAIT_S)
        except ConnectionClosed as exc:
            codes.append(exc.rcvd.code if exc.rcvd else None)
        finally:
            done.set()

    with _ws_server(handler) as url, WebSocketReceiver(url, timeout_s=WAIT_S, max_message_bytes=1400) as rx:
        with pytest.raises(StreamError, match=f"closed with code {code}"):
            rx.recv()
        assert rx.stats.oversized == oversized and rx.stats.messages == 0
        assert done.wait(WAIT_S)
    assert codes == [code]


def test_server_hanging_up_without_close_frame_is_a_clear_error() -> None:
    def handler(ws: ServerConnection) -> None:
        ws.send(b"hi")
        ws.socket.shutdown(socket.SHUT_RDWR)  # no close frame

    with _ws_server(handler) as url, WebSocketReceiver(url, timeout_s=WAIT_S) as rx:
        assert rx.recv() == b"hi"
        with pytest.raises(StreamError, match="closed the connection without a close frame"):
            rx.recv()


# ---------------------------------------------------------------- our server, our receiver, real data


def test_real_fba_stream_over_websocket_decodes_like_a_direct_decode(shared_data: Path) -> None:
    bap = read_fba(shared_data / "video" / "comprendpas.bap")
    encoder = FbaEncoder(stream_id=7, intra_interval=10)
    packets = [encoder.encode(frame) for frame in frames_from_animations(bap=bap)]
    direct = FbaDecoder()
    expected = [direct.decode(p) for p in packets]

    with WebSocketBroadcaster(max_queue=len(packets) + 4) as bc, pumped(bc, packets) as pumper:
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
    with pumped(bc), pytest.raises(StreamError, match="refused the WebSocket handshake: HTTP 404 Not Found"):
        WebSocketReceiver(bc.url.replace("/fba", "/nope"), timeout_s=WAIT_S)
    assert bc.stats.rejected["not_found"] == 1


# ---------------------------------------------------------------- refusals over raw sockets


@pytest.mark.parametrize(
    ("request_bytes", "status", "reason"),
    [
        (b"\x16\x03\x01\x02\x00garbage, maybe TLS\r\n\r\n", None, "bad_request"),  # hung up, no reply
        (_request("/nope"), b"404", "not_found"),
        (b"GET /fba HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", b"426", "bad_request"),  # not an upgrade
        (_request(extra="Origin: https://evil.example\r\n"), b"403", "forbidden_origin"),
        (b"GET /fba HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * MAX_HANDSHAKE_BYTES, b"431", "too_large"),
    ],
    ids=["garbage", "wrong_path", "no_upgrade", "origin", "oversized"],
)
def test_bad_handshake_is_answered_counted_and_the_server_keeps_serving(
    request_bytes: bytes, status: bytes | None, reason: str
) -> None:
    with WebSocketBroadcaster() as bc:
        with socket.create_connection(bc.address, timeout=WAIT_S) as bad:
            bad.sendall(request_bytes)
            data, eof = _pump_read(bc, bad, until=None)
        assert eof
        if status is None:
            assert data == b""
        else:
            assert data.startswith(b"HTTP/1.1 " + status + b" "), data[:80]
        assert bc.stats.rejected[reason] == 1 and bc.stats.rejected_total == 1
        assert bc.clients == 0 and bc.stats.opened == 0
        with _raw_client(bc) as good:
            assert bc.clients == 1
            assert bc.send(b"hello") == 1
            frame, _ = _pump_read(bc, good, until=b"hello")
            assert frame == b"\x82\x05hello"


def test_server_full_refuses_with_503() -> None:
    with WebSocketBroadcaster(max_clients=1) as bc:
        first = _raw_client(bc)
        with first, socket.create_connection(bc.address, timeout=WAIT_S) as second:
            data, eof = _pump_read(bc, second, until=None)
            assert eof and data.startswith(b"HTTP/1.1 503 ")
            assert bc.stats.rejected["full"] == 1 and bc.clients == 1


def test_stalled_handshake_times_out_on_the_broadcasters_clock() -> None:
    clock = FakeClock()
    with WebSocketBroadcaster(handshake_timeout_s=5.0, clock=clock) as bc:
        with socket.create_connection(bc.address, timeout=WAIT_S) as sock:
            sock.sendall(b"GET /fba HTTP/1.1\r\n")  # and never the rest
            deadline = time.monotonic() + WAIT_S
            while bc.stats.accepted == 0 and time.monotonic() < deadline:
                bc.pump(0.005)
            clock.now += 4.999
            for _ in range(3):
                bc.pump(0.01)
            assert bc.stats.rejected["timeout"] == 0 and bc.stats.accepted == 1
            clock.now += 0.001
            data, eof = _pump_read(bc, sock, until=None)
        assert eof and data == b""
        assert bc.stats.rejected["timeout"] == 1 and bc.stats.rejected_total == 1


@pytest.mark.parametrize(
    ("frame", "code"),
    [
        (b"\x82\x05hello", 1002),  # unmasked: a protocol error
        (_masked(0x2, b"x" * 5000), 1009),  # over the 4 KiB a client may send
    ],
    ids=["unmasked", "oversized"],
)
def test_bad_client_frame_closes_that_client_only(bc: WebSocketBroadcaster, frame: bytes, code: int) -> None:
    bad, good = _raw_client(bc), _raw_client(bc)
    with bad, good:
        bad.sendall(frame)
        data, eof = _pump_read(bc, bad, until=None)
        assert eof and _close_code(data) == code
        assert bc.stats.protocol_errors == 1 and bc.clients == 1
        assert bc.send(b"ok") == 1
        got, _ = _pump_read(bc, good, until=b"ok")
        assert got == b"\x82\x02ok"


def test_client_messages_are_discarded_and_its_ping_and_close_answered(bc: WebSocketBroadcaster) -> None:
    sock = _raw_client(bc)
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


def _fill_until_dropped(
    bc: WebSocketBroadcaster, fast: socket.socket, packet: bytes
) -> tuple[int, int, list[float]]:
    """Send ``packet`` until the stalled client is dropped.

    Returns:
        (sends, bytes the fast client read, the duration of each send [s])
    """
    received = sends = 0
    durations: list[float] = []
    while sends < 20_000 and not bc.stats.dropped_slow:
        sends += 1
        start = time.perf_counter()
        bc.send(packet)
        durations.append(time.perf_counter() - start)
        assert bc.stats.peak_queue <= bc.max_queue
        with contextlib.suppress(BlockingIOError):
            while chunk := fast.recv(1 << 20):
                received += len(chunk)
    return sends, received, durations


def test_slow_client_is_dropped_at_its_queue_bound_and_the_others_get_everything() -> None:
    max_queue = 8
    packet = bytes(range(256)) * 5 + bytes(120)  # 1400 bytes
    with WebSocketBroadcaster(max_queue=max_queue) as bc:
        slow, fast = _raw_client(bc, rcvbuf=4096), _raw_client(bc)  # the slow one never reads
        fast.setblocking(False)
        with slow, fast:
            sends, received, _ = _fill_until_dropped(bc, fast, packet)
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


@pytest.mark.timing
def test_send_with_a_stalled_client_stays_within_a_generous_time_budget() -> None:
    packet = bytes(1400)
    with WebSocketBroadcaster(max_queue=64) as bc:
        slow, fast = _raw_client(bc, rcvbuf=4096), _raw_client(bc)
        fast.setblocking(False)
        with slow, fast:
            _, _, durations = _fill_until_dropped(bc, fast, packet)
    assert bc.stats.dropped_slow == 1
    assert max(durations) < SEND_BUDGET_S, f"slowest send {max(durations) * 1e3:.1f} ms"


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


def test_broadcaster_bind_failure_and_remote_host_are_clear_errors() -> None:
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        with pytest.raises(StreamError, match=f"cannot listen for WebSocket clients on 127.0.0.1:{port}"):
            WebSocketBroadcaster(port=port)
    with pytest.raises(StreamError, match=r"refusing to listen on '0.0.0.0': only loopback \(localhost, 127"):
        WebSocketBroadcaster("0.0.0.0")
    with pytest.raises(StreamError, match="max_queue"):
        WebSocketBroadcaster(max_queue=0)


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.parametrize("host", ["127.0.0.2", "localhost", "::1", "[::1]"])
def test_broadcaster_listens_on_any_loopback_address(host: str) -> None:
    if "::1" in host and not _ipv6_loopback():
        pytest.skip("no IPv6 loopback here")
    with WebSocketBroadcaster(host) as bc, pumped(bc, [b"hi"]):
        with WebSocketReceiver(bc.url, timeout_s=WAIT_S) as rx:
            assert rx.recv() == b"hi"
    assert bc.url.startswith("ws://[::1]:" if "::1" in host else "ws://127.0.0.")


def test_closed_broadcaster_and_oversized_packet_raise(bc: WebSocketBroadcaster) -> None:
    with pytest.raises(StreamError, match="limit max_message_bytes=1400"):
        bc.send(bytes(1401))
    bc.close()
    for pump in (True, False):
        with pytest.raises(StreamError, match="is closed"):
            bc.send(b"late", pump=pump)


def test_wait_for_client_returns_when_one_connects_and_times_out_without() -> None:
    with WebSocketBroadcaster() as server:
        assert server.wait_for_client(0.2) is False
        joined = threading.Event()

        def join() -> None:
            with _connect(server.url):
                joined.set()
                time.sleep(0.5)

        thread = threading.Thread(target=join, daemon=True)
        thread.start()
        assert server.wait_for_client(WAIT_S) is True
        assert server.clients == 1
        deadline = time.monotonic() + WAIT_S
        while thread.is_alive() and time.monotonic() < deadline:
            server.pump()  # answers the client's close (unanswered, it waits its close timeout)
            thread.join(0.01)
        assert joined.is_set() and not thread.is_alive()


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
