"""Sending animation, not video: the FBA packet codec, UDP and WebSocket transports, VMC, bandwidth.

The names below are imported on first use (PEP 562), so ``import retarget.net.defaults`` (what
``retarget --help`` needs) does not load numpy, the sockets or the ``websockets`` package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from retarget.net.codec import FbaDecoder, FbaEncoder
    from retarget.net.frame import (
        FbaFrame,
        MissingReferenceError,
        PacketError,
        animations_from_frames,
        frames_from_animations,
    )
    from retarget.net.udp import FbaReceiver, FbaSender, StreamError, StreamStats
    from retarget.net.vmc import VmcError, VmcPoser, VmcSender
    from retarget.net.websocket import WebSocketBroadcaster
    from retarget.net.websocket_receiver import StreamClosedError, WebSocketReceiver

_HOMES = {
    "FbaDecoder": "codec",
    "FbaEncoder": "codec",
    "FbaFrame": "frame",
    "MissingReferenceError": "frame",
    "PacketError": "frame",
    "animations_from_frames": "frame",
    "frames_from_animations": "frame",
    "FbaReceiver": "udp",
    "FbaSender": "udp",
    "StreamError": "udp",
    "StreamStats": "udp",
    "VmcError": "vmc",
    "VmcPoser": "vmc",
    "VmcSender": "vmc",
    "StreamClosedError": "websocket_receiver",
    "WebSocketBroadcaster": "websocket",
    "WebSocketReceiver": "websocket_receiver",
}

__all__ = [
    "FbaDecoder",
    "FbaEncoder",
    "FbaFrame",
    "FbaReceiver",
    "FbaSender",
    "MissingReferenceError",
    "PacketError",
    "StreamClosedError",
    "StreamError",
    "StreamStats",
    "VmcError",
    "VmcPoser",
    "VmcSender",
    "WebSocketBroadcaster",
    "WebSocketReceiver",
    "animations_from_frames",
    "frames_from_animations",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted((*globals(), *_HOMES))
