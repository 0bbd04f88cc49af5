"""The WebSocket stream in a real browser: Debian's headless Chromium, driven over the DevTools protocol.

Chromium loads the page the broadcaster serves at ``/`` (it connects to the stream and counts the
packets in ``window.fbaStream``), or a page of another origin served here. The test reads the page's
counters with ``Runtime.evaluate``. Skipped with a reason where ``chromium`` is not installed
(``.ci/run`` installs it with apt-get).
"""

from __future__ import annotations

import contextlib
import http.server
import itertools
import json
import queue
import shutil
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from net_helpers import WAIT_S, pumped
from websockets.sync.client import ClientConnection, connect

from retarget.avatar import load_avatar
from retarget.fba import read_fba
from retarget.net.codec import FbaEncoder
from retarget.net.frame import frames_from_animations
from retarget.net.websocket import WebSocketBroadcaster
from retarget.streaming import FrameStreamer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)"
)

#: Flags that let Chromium run headless as root in a container, quietly and without a profile.
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
#: Longest wait for Chromium to start or a page to reach a state [s].
BROWSER_WAIT_S = 30.0
#: A name that is not this computer's: Chromium resolves it to 127.0.0.1 (a DNS-rebinding page).
FOREIGN_HOST = "viewer.example"


class Chromium:
    """A headless Chromium and a DevTools protocol connection to it."""

    def __init__(self, profile: Path, *extra_flags: str) -> None:
        self._proc = subprocess.Popen(
            [
                str(CHROMIUM),
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                "--remote-debugging-port=0",
                *extra_flags,
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []

        def read_stderr() -> None:
            assert self._proc.stderr is not None
            for line in self._proc.stderr:  # read it all, so a chatty Chromium never blocks on the pipe
                self.log.append(line)
                lines.put(line)

        threading.Thread(target=read_stderr, daemon=True).start()
        deadline = time.monotonic() + BROWSER_WAIT_S
        endpoint = None
        while endpoint is None:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                self.close()
                raise AssertionError("Chromium did not start:\n" + "".join(self.log[-20:])) from None
            if line.startswith("DevTools listening on "):
                endpoint = line.split()[-1]
        self._stack = contextlib.ExitStack()  # a context manager, as websockets >= 17 asks
        self._cdp: ClientConnection = self._stack.enter_context(
            connect(endpoint, max_size=None, proxy=None, open_timeout=WAIT_S)
        )
        self._ids = itertools.count(1)

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """One DevTools command; its result (events in between are skipped)."""
        message_id = next(self._ids)
        message: dict[str, Any] = {"id": message_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self._cdp.send(json.dumps(message))
        while True:
            reply = json.loads(self._cdp.recv(timeout=BROWSER_WAIT_S))
            if reply.get("id") == message_id:
                if "error" in reply:
                    raise AssertionError(f"{method}: {reply['error']}")
                return reply["result"]

    def open(self, url: str) -> str:
        """Open ``url`` in a new tab; returns the DevTools session of that tab."""
        target = self.call("Target.createTarget", url=url)["targetId"]
        return self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]

    def evaluate(self, session: str, expression: str) -> Any:
        """The JSON value of a JavaScript expression in a tab."""
        result = self.call("Runtime.evaluate", session, expression=expression, returnByValue=True)
        return result["result"].get("value")

    def stream(self, session: str) -> dict[str, Any] | None:
        """The page's ``window.fbaStream`` counters (None before its script ran)."""
        return self.evaluate(session, "window.fbaStream ?? null")

    def close(self) -> None:
        """Close the DevTools connection and end Chromium."""
        with contextlib.suppress(Exception):
            self._stack.close()
        self._proc.terminate()
        try:
            self._proc.wait(10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(10)


@pytest.fixture
def chromium(tmp_path: Path) -> Iterator[Chromium]:
    browser = Chromium(tmp_path / "profile", f"--host-resolver-rules=MAP {FOREIGN_HOST} 127.0.0.1")
    try:
        yield browser
    finally:
        browser.close()


def _wait_for(chromium: Chromium, session: str, done: Any, what: str) -> dict[str, Any]:
    """Poll the page's counters until ``done(counters)``; fail with what the page shows."""
    deadline = time.monotonic() + BROWSER_WAIT_S
    counters = None
    while time.monotonic() < deadline:
        counters = chromium.stream(session)
        if counters is not None and done(counters):
            return counters
        time.sleep(0.05)
    raise AssertionError(f"the page never got {what}: {counters}")


def test_chromium_on_the_page_the_broadcaster_serves_receives_every_packet(
    chromium: Chromium, shared_data: Path
) -> None:
    bap = read_fba(shared_data / "video" / "comprendpas.bap")
    encoder = FbaEncoder(intra_interval=10)
    packets = [encoder.encode(frame) for frame in frames_from_animations(bap=bap)]
    with WebSocketBroadcaster(max_queue=len(packets) + 4) as bc, pumped(bc, packets) as pumper:
        session = chromium.open(bc.page_url)
        counters = _wait_for(chromium, session, lambda c: c["packets"] >= len(packets), "every packet")
        time.sleep(0.2)  # nothing more may come
        counters = chromium.stream(session)
        pumper.finish()
        bc.close()  # close frame 1001: the page sees the end of the stream
        closed = _wait_for(chromium, session, lambda c: c["state"].startswith("closed"), "the close")
    assert counters is not None
    assert counters["packets"] == len(packets) and counters["bytes"] == sum(map(len, packets))
    assert counters["intra"] == -(-len(packets) // 10) and counters["first"] == "intra"
    assert closed["state"] == "closed 1001"
    assert bc.stats.pages == 1 and bc.stats.opened == 1 and bc.stats.rejected_total == 0


def test_chromium_joining_a_running_stream_gets_an_intra_frame_first(chromium: Chromium) -> None:
    """FrameStreamer forces an intra frame when a client joins; a browser decodes from its first packet."""
    avatar = load_avatar()
    streamer = FrameStreamer(avatar, None, None, ws_listen=("127.0.0.1", 0), intra_interval=1000)
    assert streamer.websocket is not None
    joint = avatar.joint("r_shoulder_flexion").qpos_index

    def send(k: int) -> None:
        qpos = avatar.rest_qpos.copy()
        qpos[joint] = 0.3 * np.sin(0.2 * k)
        streamer(k / 25.0, qpos)  # pumps the broadcaster: a page's handshake completes here

    try:
        for k in range(10):  # an intra frame, then P frames: nobody listens yet
            send(k)
        session = chromium.open(streamer.websocket.page_url)
        deadline = time.monotonic() + BROWSER_WAIT_S
        counters: dict[str, Any] | None = None
        while time.monotonic() < deadline:
            k += 1
            send(k)
            counters = chromium.stream(session)
            if counters is not None and counters["packets"] >= 20:
                break
            time.sleep(0.01)
    finally:
        streamer.close()
    assert counters is not None and counters["packets"] >= 20, counters
    assert counters["first"] == "intra" and counters["intra"] == 1  # the join's, then P frames only
    assert (
        streamer.encoder.seq == k + 1 and k + 1 - counters["packets"] >= 10
    )  # it joined at frame 10 or later


class _PageHandler(http.server.BaseHTTPRequestHandler):
    """Serves one page that opens the stream at ``self.server.stream_url`` (another origin's page)."""

    def do_GET(self) -> None:  # noqa: N802 - the http.server name
        stream_url = self.server.stream_url  # type: ignore[attr-defined]
        body = f"""<!doctype html><script>
window.fbaStream = {{state: "connecting", packets: 0}};
const ws = new WebSocket({json.dumps(stream_url)});
ws.onopen = () => {{ window.fbaStream.state = "open"; }};
ws.onmessage = () => {{ window.fbaStream.packets += 1; }};
ws.onclose = (event) => {{ window.fbaStream.state = `closed ${{event.code}}`; }};
</script>""".encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: object) -> None:
        pass


@contextlib.contextmanager
def _foreign_page() -> Iterator[tuple[http.server.ThreadingHTTPServer, str]]:
    """An HTTP server on loopback; yields it and its page's URL under the foreign host name.

    Set the server's ``stream_url`` before the page is loaded.
    """
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _PageHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server, f"http://{FOREIGN_HOST}:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(WAIT_S)


@pytest.mark.parametrize("allowed", [False, True], ids=["refused", "allowed_by_flag"])
def test_chromium_on_a_foreign_page_is_refused_unless_its_origin_is_allowed(
    chromium: Chromium, allowed: bool
) -> None:
    """A page of another site (here one whose name resolves to 127.0.0.1, as in DNS rebinding)
    must not read a loopback stream; ``--ws-allow-origin`` lets a chosen one in."""
    with _foreign_page() as (server, origin):
        with WebSocketBroadcaster(allowed_origins=[origin] if allowed else []) as bc:
            server.stream_url = bc.url  # type: ignore[attr-defined]
            with pumped(bc, [b"\xa9packet"]):
                session = chromium.open(origin + "/")
                if allowed:
                    counters = _wait_for(chromium, session, lambda c: c["packets"] >= 1, "the packet")
                else:
                    counters = _wait_for(
                        chromium, session, lambda c: c["state"].startswith("closed"), "a refusal"
                    )
    if allowed:
        assert counters["state"] == "open" and bc.stats.opened == 1 and bc.stats.rejected_total == 0
    else:
        assert counters == {"state": "closed 1006", "packets": 0}  # the browser's "handshake failed"
        assert bc.stats.rejected["forbidden_origin"] == 1 and bc.stats.opened == 0
