"""The browser client's server side: the page and ``/avatar.json`` on the WebSocket port, long
answers to slow readers, ``retarget serve``, and the wheel carrying the built page.

Real sockets on loopback throughout; the page's own behaviour in a browser is in
``test_web_browser.py``.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from net_helpers import WAIT_S, FakeClock, pumped

from retarget import cli
from retarget.avatar import load_avatar
from retarget.fba import read_fba, write_bap
from retarget.fba.conversion import fba_map
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import BAPS
from retarget.net import FbaDecoder, WebSocketBroadcaster
from retarget.net.page import WebSite
from retarget.net.udp import StreamError
from retarget.net.websocket_receiver import StreamClosedError, WebSocketReceiver
from retarget.serve import serve
from retarget.web_avatar import avatar_scene, avatar_scene_json

REPO = Path(__file__).resolve().parents[1]
GESTURES = REPO / "src" / "retarget" / "gestures"
BUILT = WebSite("/fba").built
needs_built_page = pytest.mark.skipif(
    not BUILT, reason="the browser client is not built (make web needs npm)"
)


def _get(bc: WebSocketBroadcaster, path: str) -> tuple[int, dict[str, str], bytes]:
    """GET ``path`` over a raw socket while a pumper thread serves; (status, headers, body)."""
    with socket.create_connection(bc.address, timeout=WAIT_S) as sock:
        sock.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
        data = bytearray()
        while chunk := sock.recv(65536):
            data += chunk
    head, _, body = bytes(data).partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    headers = dict(line.split(": ", 1) for line in lines[1:])
    return int(lines[0].split()[1]), headers, body


@needs_built_page
def test_the_port_serves_the_client_its_files_and_the_avatar_beside_the_stream() -> None:
    avatar = load_avatar()
    with WebSocketBroadcaster() as bc, pumped(bc):
        status, headers, page = _get(bc, "/?camera=operator")
        js = _get(bc, "/app.js")
        css = _get(bc, "/app.css")
        doc = _get(bc, "/avatar.json")
        missing = [_get(bc, p)[0] for p in ("/index.html", "/../pyproject.toml", "/app.js/x", "/favicon.ico")]
        with WebSocketReceiver(bc.url, timeout_s=WAIT_S):  # the stream still opens on the same port
            deadline = time.monotonic() + WAIT_S
            while bc.clients < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            opened = bc.clients
    assert status == 200 and headers["Content-Type"] == "text/html; charset=utf-8"
    assert b'<meta name="retarget-stream" content="/fba">' in page and b"__STREAM_PATH__" not in page
    csp = headers["Content-Security-Policy"]
    assert "script-src 'self'" in csp and "unsafe" not in csp and "connect-src 'self'" in csp
    assert headers["X-Content-Type-Options"] == "nosniff"
    assert js[0] == 200 and js[1]["Content-Type"].startswith("text/javascript") and len(js[2]) > 100_000
    assert b"Three.js Authors" in js[2]  # three.js is bundled, licence kept: no CDN
    assert css[0] == 200 and css[1]["Content-Type"].startswith("text/css")
    assert doc[0] == 200 and doc[1]["Content-Type"] == "application/json"
    assert json.loads(doc[2]) == json.loads(avatar_scene_json(avatar))
    assert missing == [404, 404, 404, 404]
    assert opened == 1
    assert bc.stats.pages == 1 and bc.stats.files == 3 and bc.stats.rejected["not_found"] == 4


def test_without_a_built_client_the_root_is_the_packet_counting_page(tmp_path: Path) -> None:
    site = WebSite("/fba", page_dir=tmp_path)  # an empty folder: not built
    answer = site.answer("/")
    assert answer is not None and not site.built
    assert b"make web" in answer.body and b'+ "/fba"' in answer.body
    assert site.answer("/app.js") is None and site.paths == ("/", "/avatar.json")


def test_the_avatar_document_is_made_once_and_a_failure_is_a_500_not_a_crash() -> None:
    calls: list[int] = []

    def broken() -> bytes:
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("no model today")
        return b'{"format": "retarget-avatar"}'

    site = WebSite("/fba", avatar_json=broken)
    first = site.answer("/avatar.json")
    assert first is not None and first.status == 500 and b"no model today" in first.body
    assert [site.answer("/avatar.json").body for _ in range(3)] == [b'{"format": "retarget-avatar"}'] * 3  # type: ignore[union-attr]
    assert len(calls) == 2
    with pytest.raises(StreamError, match="taken by the browser client"):
        WebSocketBroadcaster(path="/avatar.json")


@needs_built_page
def test_a_long_answer_goes_on_while_the_client_reads_and_ends_when_it_stops() -> None:
    """app.js is larger than the socket buffers: a slow reader gets all of it; a client that
    stops reading is dropped a second after its last progress, not held forever."""
    clock = FakeClock()
    with WebSocketBroadcaster(clock=clock) as bc:
        # accepted sockets inherit the listener's small send buffer: app.js takes many writes
        bc._listener.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 8192)
        size = len(WebSite("/fba").answer("/app.js").body)  # type: ignore[union-attr]

        def request() -> socket.socket:
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(bc.address)
            sock.sendall(b"GET /app.js HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            sock.setblocking(False)
            return sock

        def pump_for(steps: int, read: socket.socket | None = None) -> bytes:
            data = bytearray()
            for _ in range(steps):
                bc.pump(0.002)
                clock.now += 0.3  # far slower than real time: 0.3 s between writes
                if read is not None:
                    try:
                        while chunk := read.recv(65536):
                            data += chunk
                    except BlockingIOError:
                        pass
            return bytes(data)

        slow = request()
        received = pump_for(400, read=slow)
        stalled = request()
        pump_for(20)  # never read: 6 s of fake time
        stalled.setblocking(True)
        stalled.settimeout(WAIT_S)
        got = bytearray()
        try:
            while chunk := stalled.recv(65536):
                got += chunk
        except ConnectionResetError:
            pass
        slow.close()
        stalled.close()
    body = received.partition(b"\r\n\r\n")[2]
    assert len(body) == size, f"the slow reader got {len(body)} of {size} bytes"
    assert 0 < len(got) < size, "the client that stopped reading was not dropped"


def _short_bap(tmp_path: Path, frames: int) -> Path:
    greeting = read_fba(GESTURES / "greeting.bap")
    short = FbaAnimation(
        kind="bap",
        version=greeting.version,
        name="short",
        fps=greeting.fps,
        values=greeting.values[20 : 20 + frames],
        mask=greeting.mask[20 : 20 + frames],
    )
    return write_bap(short, tmp_path / "short.bap", version="3.2")


def test_serve_streams_a_file_on_a_loop_paced_by_its_frame_rate(tmp_path: Path) -> None:
    path = _short_bap(tmp_path, 8)
    bap = read_fba(path)
    ready = threading.Event()
    box: dict = {}

    def on_ready(bc: WebSocketBroadcaster) -> None:
        box["url"] = bc.url
        ready.set()

    thread = threading.Thread(
        target=lambda: box.update(
            result=serve([path], ("127.0.0.1", 0), loops=4, quant_scale=1, on_ready=on_ready)
        ),
        daemon=True,
    )
    started = time.monotonic()
    thread.start()
    assert ready.wait(WAIT_S)
    decoder = FbaDecoder()
    frames = []
    with WebSocketReceiver(box["url"], timeout_s=WAIT_S) as client:
        while True:
            try:
                packet = client.recv(WAIT_S)
            except StreamClosedError as err:
                assert err.normal
                break
            if packet is not None:
                frames.append(decoder.decode(packet))
    thread.join(WAIT_S)
    elapsed = time.monotonic() - started
    result = box["result"]
    assert result.frames == 32 and result.loops == 4 and result.clients == 1
    assert 31 / bap.fps <= elapsed < 31 / bap.fps + 3.0  # paced at 25 fps, not as fast as possible
    assert frames[0].intra and 20 <= len(frames) <= 32  # joined during the first pass
    stamps = [f.timestamp_ms for f in frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # on across the loop's seam
    steps = np.array([b.quant_step for b in BAPS])
    for frame in frames:
        k = round(frame.timestamp_ms * bap.fps / 1000) % bap.n_frames
        assert frame.bap_values is not None and np.array_equal(frame.bap_mask, bap.mask[k])
        assert np.all(np.abs(frame.bap_values - bap.values[k]) <= steps / 2)


def test_serve_command_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["serve", str(tmp_path / "missing.bap"), "--ws", "127.0.0.1:0"]) == 1
    path = _short_bap(tmp_path, 2)
    assert cli.main(["serve", str(path), "--ws", "0.0.0.0:0"]) == 1
    assert cli.main(["serve", str(path), "--ws", "127.0.0.1:0", "--loops", "0"]) == 1
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith("retarget: error: ") for line in errors)
    assert (
        "missing.bap" in errors[0] and "refusing to listen on '0.0.0.0'" in errors[1] and "loops" in errors[2]
    )
    assert cli.main(["serve", str(path), "--ws", "127.0.0.1:0", "--loops", "1"]) == 0
    out = capsys.readouterr()
    assert "open http://127.0.0.1:" in out.err and "served 2 frames (1 loops" in out.out


def test_the_avatar_document_is_the_models_and_the_maps() -> None:
    avatar = load_avatar()
    doc = avatar_scene(avatar)
    model = avatar.model
    assert (len(doc["bodies"]), len(doc["joints"]), len(doc["geoms"])) == (
        model.nbody,
        model.njnt,
        model.ngeom,
    )
    assert [c["name"] for c in doc["cameras"]] == ["front", "operator"] and doc["name"] == "retarget_avatar"
    fmap = fba_map(avatar)
    assert {e["joint"] for e in doc["map"]["bap"]} == {j.name for j in fmap.bap_joints}
    capsule = next(g for g in doc["geoms"] if g["name"] == "r_upperarm")
    assert capsule["type"] == "capsule" and capsule["size"][:2] == pytest.approx(
        [0.0385, 0.1365]
    )  # fromto resolved
    taller = avatar_scene(load_avatar(1.9))  # another avatar: the same document, other numbers
    assert taller["height_m"] == 1.9 and taller["bodies"][1]["pos"][2] > doc["bodies"][1]["pos"][2]


@needs_built_page
def test_the_wheel_carries_the_built_page(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "hatchling", "build", "-t", "wheel", "-d", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("retarget-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("index.html", "app.js", "app.css"):
        assert f"retarget/net/web_page/{name}" in names, name
    assert "retarget/net/page.py" in names and "retarget/web_avatar.py" in names
