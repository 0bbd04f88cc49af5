"""Which browser pages may open the WebSocket stream: the ``Origin`` check of the broadcaster.

A browser sends the origin of the page that opens a WebSocket (``scheme://host[:port]``); other
clients send none. Any web page the user opens can reach a loopback port, so without this check any
site could read a loopback stream (cross-site WebSocket hijacking).
"""

from __future__ import annotations

import ipaddress
import urllib.parse
from collections.abc import Collection

from retarget.net.udp import StreamError, bare_host, is_loopback

#: ``allowed_origins`` entry that lets every origin in.
ANY_ORIGIN = "*"


def _origin_key(origin: str) -> tuple[str, str, int | None] | None:
    """(scheme, host, port) of a ``scheme://host[:port]`` origin, ``None`` when it is not one."""
    try:
        parts = urllib.parse.urlsplit(origin)
        port = parts.port
    except ValueError:
        return None
    if not parts.scheme or not parts.hostname or parts.path or parts.query or parts.fragment:
        return None
    if parts.username is not None or parts.password is not None:
        return None
    return parts.scheme.lower(), parts.hostname, port or {"http": 80, "https": 443}.get(parts.scheme.lower())


def _unmapped(address: str) -> str:
    """``address`` as an origin names it: IPv4-mapped IPv6 (a dual-stack socket's) as IPv4, no scope."""
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return address.lower()
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return str(ip.ipv4_mapped)
    return str(ip)


def check_origins(origins: Collection[str]) -> frozenset[str]:
    """Validate the extra origins a broadcaster allows (CLI: ``--ws-allow-origin``).

    Raises:
        StreamError: an entry is not ``*``, ``null`` or ``scheme://host[:port]``.
    """
    for origin in origins:
        if origin not in (ANY_ORIGIN, "null") and _origin_key(origin) is None:
            raise StreamError(
                f"{origin!r} is not a browser origin: give scheme://host[:port] without a path "
                "(e.g. http://192.168.1.20:8000), 'null' (file:// pages) or '*' (any origin)"
            )
    return frozenset(origins)


def origin_allowed(origin: str | None, own: tuple[str, int], allowed: Collection[str] = ()) -> bool:
    """Whether a WebSocket handshake with this ``Origin`` header is let in.

    Allowed: no ``Origin`` (clients that are not browsers: a browser always sends one); loopback
    origins (``http(s)://`` ``localhost``, 127.0.0.0/8 or ``[::1]``, any port: pages of this
    computer); the server's own origin ``http://ADDRESS:PORT`` with the address the client
    connected to (the page at ``/``; an IP literal, so a DNS-rebinding name never matches it);
    and ``allowed`` (exact origins, ``null`` for file:// pages, ``*`` for any). Any other web page
    the user opens is refused: it could otherwise read a loopback stream.

    Args:
        origin: the request's ``Origin`` header, ``None`` when absent.
        own: (address, port) of the server's end of the connection.
        allowed: extra origins, already checked by :func:`check_origins`.
    """
    if origin is None or ANY_ORIGIN in allowed or origin in allowed:
        return True
    key = _origin_key(origin)
    if key is None:
        return False
    scheme, host, port = key
    if scheme in ("http", "https") and is_loopback(host):
        return True
    if key == ("http", _unmapped(bare_host(own[0])), own[1]):
        return True
    return any(_origin_key(other) == key for other in allowed if other != "null")
