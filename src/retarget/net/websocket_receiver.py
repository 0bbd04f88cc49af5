"""The WebSocket client side of the FBA stream: :class:`WebSocketReceiver`, on ``websockets.sync``.

It connects to a :class:`~retarget.net.websocket.WebSocketBroadcaster` (``retarget receive --from
ws://HOST:PORT/fba``) and returns its binary messages, one FBA packet each. The ``websockets``
package does the handshake and the framing (pings answered, fragments joined, close frames
echoed); this class turns its outcomes into :class:`~retarget.net.udp.StreamError` s with the
project's messages, refuses text messages (close 1003) and messages above ``max_message_bytes``
(close 1009), and counts what it returned. No TLS: ``wss://`` is refused (a TLS-terminating proxy
in front of the sender serves remote browsers).
"""

from __future__ import annotations

import contextlib
import urllib.parse
from dataclasses import dataclass

from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus, InvalidURI
from websockets.frames import CLOSE_CODE_EXPLANATIONS, CloseCode
from websockets.sync.client import ClientConnection, connect

from retarget.net.defaults import DEFAULT_MAX_PACKET_BYTES
from retarget.net.udp import StreamError

#: How long closing waits for the server's close frame at most [s].
_CLOSE_TIMEOUT_S = 1.0


@dataclass
class ReceiverStats:
    """Counters of one :class:`WebSocketReceiver` (they only ever grow).

    Attributes:
        messages: binary messages returned.
        bytes: payload bytes of those messages [bytes].
        oversized: messages refused for exceeding ``max_message_bytes``.
    """

    messages: int = 0
    bytes: int = 0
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
        name = CLOSE_CODE_EXPLANATIONS.get(code, "application code")
        said = f": {reason!r}" if reason else ""
        super().__init__(f"{url}: the server closed the stream (close code {code}, {name}{said})")

    @property
    def normal(self) -> bool:
        """True for the end of a stream: normal closure (1000) or the sender going away (1001)."""
        return self.code in (CloseCode.NORMAL_CLOSURE, CloseCode.GOING_AWAY)


def parse_url(url: str) -> tuple[str, int, str]:
    """(host, port, resource) of a ``ws://`` URL.

    Raises:
        StreamError: not a ``ws://HOST[:PORT]/PATH`` URL, or ``wss://`` (no TLS here).
    """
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
        timeout_s: time limit of the connection and handshake, of closing, and :meth:`recv`'s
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
        parse_url(url)
        self.url = url
        self.timeout_s = timeout_s
        self.max_message_bytes = max_message_bytes
        self.stats = ReceiverStats()
        self._stack = contextlib.ExitStack()
        try:
            # entered as a context manager, as websockets >= 17 asks (a no-op before)
            self._ws: ClientConnection = self._stack.enter_context(
                connect(
                    url,
                    open_timeout=timeout_s,
                    close_timeout=min(timeout_s, _CLOSE_TIMEOUT_S),
                    max_size=max_message_bytes,
                    compression=None,
                    proxy=None,
                    ping_interval=None,  # the stream itself shows the connection is alive
                )
            )
        except InvalidStatus as err:
            status = err.response.status_code
            body = err.response.body.decode("utf-8", "replace").strip() if err.response.body else ""
            raise StreamError(
                f"{url}: the server refused the WebSocket handshake: HTTP {status} "
                f"{err.response.reason_phrase}" + (f" ({body[:200]})" if body else "")
            ) from err
        except (InvalidHandshake, InvalidURI) as err:
            raise StreamError(f"{url}: WebSocket handshake failed: {err}") from err
        except TimeoutError as err:
            raise StreamError(f"{url}: no handshake response within {timeout_s} s") from err
        except OSError as err:
            raise StreamError(f"cannot connect to {url}: {err} (is the sender running?)") from err
        self._closed = False

    def recv(self, timeout_s: float | None = None) -> bytes | None:
        """The next binary message, or ``None`` when none arrived within ``timeout_s``.

        Args:
            timeout_s: longest wait [s]; ``None`` = the constructor's ``timeout_s``; 0 = no wait.

        Raises:
            StreamClosedError: the server closed the stream (a close frame).
            StreamError: the connection broke, or an oversized or text message (the connection
                is then closed with 1009 / 1003).
        """
        if self._closed:
            raise StreamError(f"the WebSocket connection to {self.url} is closed")
        try:
            message = self._ws.recv(timeout=self.timeout_s if timeout_s is None else max(0.0, timeout_s))
        except TimeoutError:
            return None
        except ConnectionClosed as err:
            self._closed = True
            raise self._closed_error(err) from None
        if isinstance(message, str):
            self.close(CloseCode.UNSUPPORTED_DATA, "text message; the FBA stream is binary")
            raise StreamError(
                f"{self.url}: text message; the FBA stream is binary; connection closed with code 1003"
            )
        self.stats.messages += 1
        self.stats.bytes += len(message)
        return message

    def close(self, code: int = CloseCode.NORMAL_CLOSURE, reason: str = "") -> None:
        """Send a close frame (1000 by default), wait briefly for the server's reply, and hang up."""
        if not hasattr(self, "_ws"):
            return
        self._closed = True
        self._ws.close(code, reason)
        self._stack.close()

    def __enter__(self) -> WebSocketReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _closed_error(self, err: ConnectionClosed) -> StreamError:
        sent, rcvd = err.sent, err.rcvd
        if sent is not None and sent.code == CloseCode.MESSAGE_TOO_BIG and not err.rcvd_then_sent:
            self.stats.oversized += 1
            return StreamError(
                f"{self.url}: message over {self.max_message_bytes} bytes; connection closed with code 1009"
            )
        if sent is not None and not err.rcvd_then_sent and sent.code != CloseCode.NORMAL_CLOSURE:
            return StreamError(f"{self.url}: {sent.reason}; connection closed with code {sent.code}")
        if rcvd is not None:
            return StreamClosedError(self.url, rcvd.code, rcvd.reason)
        return StreamError(f"{self.url}: the server closed the connection without a close frame")
