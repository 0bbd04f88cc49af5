"""The plain-HTTP side of the WebSocket port: the browser client, the avatar document, refusals.

:class:`~retarget.net.websocket.WebSocketBroadcaster` answers every request that is not the
WebSocket upgrade of its stream path through a :class:`WebSite`:

- ``GET /``: the browser client (``index.html``), built by ``make`` from ``web/`` (npm: three.js,
  bundled by esbuild) into ``retarget/net/web_page/``, which the wheel carries. It connects to the
  stream, decodes every packet and renders the avatar. Where the client was not built (no npm when
  ``make`` ran), ``/`` is the small stream-counting page ``stream_page.html`` with a note.
- ``GET /app.js``, ``/app.css``, ...: the client's other files (the built folder's, by exact name).
- ``GET /avatar.json``: the avatar as data (:mod:`retarget.web_avatar`), made on first request.
- anything else: ``None`` (the broadcaster answers 404).

The built page is served with a Content-Security-Policy that allows only its own scripts and
styles and connections to its own origin: no inline script, no ``eval``.
"""

from __future__ import annotations

import html
import importlib.resources
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from importlib.resources.abc import Traversable

logger = logging.getLogger(__name__)

#: The folder (inside :mod:`retarget.net`) that ``make`` builds the browser client into.
WEB_PAGE_DIR = "web_page"
#: The path of the avatar document.
AVATAR_PATH = "/avatar.json"
#: What the built ``index.html`` holds where the stream's path goes.
STREAM_PATH_MARK = "__STREAM_PATH__"
_FALLBACK_PAGE = "stream_page.html"
_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".txt": "text/plain; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
}
#: Headers of every answer of the built page: its own scripts and origin only.
SECURITY_HEADERS = (
    (
        "Content-Security-Policy",
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    ),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
)


@dataclass(frozen=True)
class HttpAnswer:
    """One HTTP response body with its type.

    Attributes:
        status: HTTP status code.
        body: the bytes.
        content_type: the ``Content-Type`` header.
        headers: further headers.
    """

    status: int
    body: bytes
    content_type: str
    headers: tuple[tuple[str, str], ...] = ()


def built_page_dir() -> Traversable:
    """Where the built browser client lives (it may be missing: see :attr:`WebSite.built`)."""
    return importlib.resources.files("retarget.net").joinpath(WEB_PAGE_DIR)


def _default_avatar_json() -> bytes:
    from retarget.avatar import load_avatar
    from retarget.web_avatar import avatar_scene_json

    return avatar_scene_json(load_avatar())


class WebSite:
    """What the broadcaster answers to plain HTTP ``GET`` requests (see the module docstring).

    Args:
        stream_path: the WebSocket stream's path (written into the page).
        avatar_json: the avatar document, or a function making it (called on the first request
            of ``/avatar.json``, then kept); ``None``: the shipped avatar's.
        page_dir: the built client's folder (default :func:`built_page_dir`); a folder without
            ``index.html`` means "not built".
    """

    def __init__(
        self,
        stream_path: str,
        *,
        avatar_json: bytes | Callable[[], bytes] | None = None,
        page_dir: Traversable | None = None,
    ) -> None:
        self.stream_path = stream_path
        self._avatar: bytes | None = avatar_json if isinstance(avatar_json, bytes) else None
        self._make_avatar = None if isinstance(avatar_json, bytes) else (avatar_json or _default_avatar_json)
        folder = built_page_dir() if page_dir is None else page_dir
        self._files: dict[str, HttpAnswer] = {}
        index = folder.joinpath("index.html")
        self.built = index.is_file()
        if self.built:
            for item in folder.iterdir():
                suffix = "." + item.name.rpartition(".")[2]
                if not item.is_file() or item.name.startswith(".") or suffix not in _CONTENT_TYPES:
                    continue
                body = item.read_bytes()
                path = "/" if item.name == "index.html" else "/" + item.name
                if path == "/":
                    body = body.replace(STREAM_PATH_MARK.encode(), html.escape(stream_path).encode())
                self._files[path] = HttpAnswer(200, body, _CONTENT_TYPES[suffix], SECURITY_HEADERS)
        else:
            page = (
                importlib.resources.files("retarget.net").joinpath(_FALLBACK_PAGE).read_text(encoding="utf-8")
            )
            body = page.replace("__PATH__", json.dumps(stream_path))  # the broadcaster checked the path
            self._files["/"] = HttpAnswer(200, body.encode(), _CONTENT_TYPES[".html"])
            logger.info(
                "the browser client is not built (%s has no index.html): / serves %s", folder, _FALLBACK_PAGE
            )

    @property
    def paths(self) -> tuple[str, ...]:
        """Every path answered (the avatar document's included)."""
        return (*self._files, AVATAR_PATH)

    def answer(self, path: str) -> HttpAnswer | None:
        """The answer to ``GET path`` (the query already removed), ``None`` for an unknown path."""
        if path == AVATAR_PATH:
            return self._avatar_answer()
        return self._files.get(path)

    def _avatar_answer(self) -> HttpAnswer:
        if self._avatar is None:
            assert self._make_avatar is not None  # set whenever _avatar is not
            try:
                self._avatar = self._make_avatar()
            except Exception as err:  # a broken avatar must not take the stream down
                logger.error("cannot make %s: %s", AVATAR_PATH, err)
                return HttpAnswer(
                    500, f"cannot make the avatar document: {err}\n".encode(), _CONTENT_TYPES[".txt"]
                )
        return HttpAnswer(200, self._avatar, _CONTENT_TYPES[".json"], SECURITY_HEADERS)
