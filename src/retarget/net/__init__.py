"""Sending animation, not video: the FBA packet codec, UDP transport, VMC output and bandwidth."""

from __future__ import annotations

from retarget.net.codec import (
    FbaDecoder,
    FbaEncoder,
    FbaFrame,
    MissingReferenceError,
    PacketError,
    animations_from_frames,
    frames_from_animations,
)
from retarget.net.udp import FbaReceiver, FbaSender, StreamError, StreamStats
from retarget.net.vmc import VmcError, VmcPoser, VmcSender

__all__ = [
    "FbaDecoder",
    "FbaEncoder",
    "FbaFrame",
    "FbaReceiver",
    "FbaSender",
    "MissingReferenceError",
    "PacketError",
    "StreamError",
    "StreamStats",
    "VmcError",
    "VmcPoser",
    "VmcSender",
    "animations_from_frames",
    "frames_from_animations",
]
