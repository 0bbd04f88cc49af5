"""Sending animation, not video: the FBA packet codec, UDP and WebSocket transports, VMC, bandwidth."""

from __future__ import annotations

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
