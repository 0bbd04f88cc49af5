"""A headless Chromium (Debian's ``chromium``) driven over the DevTools protocol, for the browser
client's tests and ``scripts/bench_web.py``: open a page, evaluate expressions, take screenshots,
and collect every console message and uncaught exception the page produced.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import queue
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

from websockets.sync.client import ClientConnection, connect

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

#: Flags that let Chromium run headless as root in a container, quietly and without a profile,
#: with WebGL on the CPU (SwiftShader).
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-timer-throttling",
    "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows",
)
#: Longest wait for Chromium to start or answer [s].
BROWSER_WAIT_S = 30.0


class Chromium:
    """A headless Chromium and one DevTools connection to it (thread-safe calls).

    Args:
        profile: an empty folder for the browser profile.
        size: (width, height) of the window and of every page's viewport [px].
        extra_flags: more command-line flags.
    """

    def __init__(
        self, profile: Path, *, size: tuple[int, int] = (640, 480), extra_flags: tuple[str, ...] = ()
    ):
        if CHROMIUM is None:
            raise RuntimeError("chromium is not installed (apt-get install chromium)")
        self.size = size
        self._proc = subprocess.Popen(
            [
                CHROMIUM,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={size[0]},{size[1]}",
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
        self._stack = contextlib.ExitStack()
        self._cdp: ClientConnection = self._stack.enter_context(
            connect(endpoint, max_size=None, proxy=None, open_timeout=BROWSER_WAIT_S)
        )
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._replies: dict[int, dict[str, Any]] = {}
        self._arrived = threading.Condition()
        self.events: list[dict[str, Any]] = []
        self._targets: dict[str, str] = {}
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        with contextlib.suppress(Exception):
            for text in self._cdp:
                message = json.loads(text)
                with self._arrived:
                    if "id" in message:
                        self._replies[message["id"]] = message
                    else:
                        self.events.append(message)
                    self._arrived.notify_all()

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """One DevTools command; its result."""
        with self._lock:
            message_id = next(self._ids)
        message: dict[str, Any] = {"id": message_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self._cdp.send(json.dumps(message))
        deadline = time.monotonic() + BROWSER_WAIT_S
        with self._arrived:
            while message_id not in self._replies:
                if not self._arrived.wait(max(0.0, deadline - time.monotonic())):
                    raise AssertionError(f"{method}: no answer within {BROWSER_WAIT_S} s")
            reply = self._replies.pop(message_id)
        if "error" in reply:
            raise AssertionError(f"{method}: {reply['error']}")
        return reply["result"]

    def open(self, url: str) -> str:
        """Open ``url`` in a new tab of :attr:`size`; returns its DevTools session.

        Console messages, log entries and exceptions of the tab are collected from the start.
        """
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self._targets[session] = target
        width, height = self.size
        self.call(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        for domain in ("Runtime", "Log", "Page"):
            self.call(f"{domain}.enable", session)
        self.call("Page.navigate", session, url=url)
        return session

    def close_tab(self, session: str) -> None:
        """Close the tab of a session (its page's sockets close with it)."""
        self.call("Target.closeTarget", targetId=self._targets.pop(session))

    def evaluate(self, session: str, expression: str) -> Any:
        """The JSON value of a JavaScript expression in a tab (promises awaited)."""
        result = self.call(
            "Runtime.evaluate", session, expression=expression, returnByValue=True, awaitPromise=True
        )
        if "exceptionDetails" in result:
            raise AssertionError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, session: str, expression: str, what: str, timeout_s: float = BROWSER_WAIT_S) -> Any:
        """Poll ``expression`` until it is truthy; its value. Fails with what it was last."""
        deadline = time.monotonic() + timeout_s
        value = None
        while time.monotonic() < deadline:
            try:
                value = self.evaluate(session, expression)
            except AssertionError as err:  # e.g. the page's script has not run yet
                value = str(err)
            else:
                if value:
                    return value
            time.sleep(0.05)
        raise AssertionError(f"the page never got {what}: {value}")

    def screenshot(self, session: str) -> bytes:
        """A PNG of the tab's viewport."""
        return base64.b64decode(self.call("Page.captureScreenshot", session, format="png")["data"])

    def problems(self, session: str) -> list[str]:
        """Uncaught exceptions and ``console.error`` calls of a tab so far, as text."""
        found = []
        with self._arrived:
            events = [e for e in self.events if e.get("sessionId") == session]
        for event in events:
            params = event.get("params", {})
            if event["method"] == "Runtime.exceptionThrown":
                found.append("uncaught: " + json.dumps(params.get("exceptionDetails", {}))[:500])
            elif event["method"] == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                found.append(f"console.{params['type']}: " + json.dumps(params.get("args", []))[:500])
        return found

    def log_entries(self, session: str) -> list[dict[str, Any]]:
        """The browser's own log entries of a tab (network errors and the like)."""
        with self._arrived:
            return [
                e["params"]["entry"]
                for e in self.events
                if e.get("sessionId") == session and e["method"] == "Log.entryAdded"
            ]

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
