"""``retarget send`` and ``retarget receive``: only animation parameters travel (the paper's point).

The sender runs the whole pipeline and sends one FBA packet per frame (:mod:`retarget.net`) over
UDP and/or serves it to WebSocket clients (browsers; a client joining gets an intra frame at
once), and optionally the pose as VMC over OSC for VTuber apps. The receiver listens for UDP
(loopback unless told otherwise) or connects to a sender's WebSocket, decodes, and writes
``animation.bap``/``animation.fap`` and ``avatar.mp4``: the same chain as ``retarget play`` from
FBA frames onward; nothing on this side needs the tracker.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import RetargetError
from retarget.fba import write_bap, write_fap
from retarget.fba.conversion import animation_to_poses, fba_map
from retarget.net import (
    FbaDecoder,
    FbaEncoder,
    FbaFrame,
    FbaReceiver,
    FbaSender,
    StreamClosedError,
    StreamStats,
    VmcSender,
    WebSocketBroadcaster,
    WebSocketReceiver,
    animations_from_frames,
)
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE
from retarget.net.udp import bare_host

logger = logging.getLogger(__name__)


def parse_address(text: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT``, ``[IPV6]:PORT`` or ``:PORT`` -> (host, port); IPv6 hosts without brackets.

    Raises:
        RetargetError: not one of those forms, or the port is not 0-65535.
    """
    host, sep, port = text.rpartition(":")
    host = bare_host(host)
    if not (sep and port.isascii() and port.isdigit() and int(port) <= 65535) or "[" in host or "]" in host:
        raise RetargetError(
            f"an address is HOST:PORT (e.g. 127.0.0.1:9000, [::1]:9000, localhost:9000); got {text!r}"
        )
    return host or default_host, int(port)


class FrameStreamer:
    """A ``run(on_frame=...)`` callback sending each frame as FBA (UDP and/or WebSocket) and VMC.

    Args:
        avatar: the avatar.
        fba_to: UDP destination of the FBA stream, or ``None``.
        vmc_to: UDP destination of VMC (OSC), or ``None``.
        ws_listen: serve the FBA stream to WebSocket clients (browsers) on this (host, port).
        allow_remote: let ``ws_listen`` bind a non-loopback address.
        ws_allowed_origins: browser origins let in beyond loopback pages and the server's own
            page (see :func:`retarget.net.origins.origin_allowed`; ``*`` for any).
        quant_scale, intra_interval: the FBA encoder's settings (see :class:`~retarget.net.FbaEncoder`).
    """

    def __init__(
        self,
        avatar: Avatar,
        fba_to: tuple[str, int] | None,
        vmc_to: tuple[str, int] | None,
        *,
        ws_listen: tuple[str, int] | None = None,
        allow_remote: bool = False,
        ws_allowed_origins: Collection[str] = (),
        quant_scale: int = DEFAULT_QUANT_SCALE,
        intra_interval: int = DEFAULT_INTRA_INTERVAL,
    ):
        self.avatar = avatar
        self._map = fba_map(avatar)
        self.sender = None
        if fba_to:
            self.sender = FbaSender(*fba_to, quant_scale=quant_scale, intra_interval=intra_interval)
        self.vmc = VmcSender(vmc_to[0], vmc_to[1], avatar) if vmc_to else None
        # One encoder for every FBA transport: each frame is encoded once. A WebSocket client
        # joining forces an intra frame, which UDP receivers take as well.
        self.encoder = (
            self.sender.encoder
            if self.sender is not None
            else FbaEncoder(quant_scale=quant_scale, intra_interval=intra_interval)
        )
        self.websocket = None
        if ws_listen is not None:
            self.websocket = WebSocketBroadcaster(
                ws_listen[0], ws_listen[1], allow_remote=allow_remote, allowed_origins=ws_allowed_origins
            )
        self.frames = 0
        self.bytes = 0

    def __call__(self, time_s: float, qpos: npt.NDArray[np.float64]) -> None:
        """Send one frame's pose."""
        frame = FbaFrame(
            bap_values=self._map.pose_to_baps(qpos),
            bap_mask=self._map.bap_mask.copy(),
            fap_values=self._map.pose_to_faps(qpos),
            fap_mask=self._map.fap_mask.copy(),
            timestamp_ms=int(round(time_s * 1e3)) & 0xFFFFFFFF,
        )
        if self.websocket is not None:
            if self.websocket.pump():  # before encoding: a client that just joined gets an intra frame
                self.encoder.force_intra()
        if self.sender is not None or self.websocket is not None:
            packet = self.encoder.encode(frame)
            self.bytes += len(packet)
            if self.sender is not None:
                self.sender.send_packet(packet)
            if self.websocket is not None:
                self.websocket.send(packet, pump=False)  # no handshake between force_intra and here
        if self.vmc is not None:
            self.vmc.send(qpos, fap=frame, time_s=time_s)
        self.frames += 1

    def close(self) -> None:
        """Close the sockets."""
        for item in (self.sender, self.vmc, self.websocket):
            if item is not None:
                item.close()


@dataclass(frozen=True)
class ReceiveResult:
    """What a receive session got and wrote.

    Attributes:
        frames: frames decoded.
        stats: the receiver's counters (received, lost, dropped by reason, ...).
        files: the files written.
    """

    frames: int
    stats: StreamStats
    files: tuple[Path, ...]


def receive(
    listen: tuple[str, int] | str,
    out_dir: str | Path,
    *,
    allow_remote: bool = False,
    fps: float = 25.0,
    duration_s: float | None = None,
    idle_timeout_s: float = 3.0,
    render: bool = True,
    png_dir: str | Path | None = None,
    avatar: Avatar | None = None,
    on_ready: Callable[[int], None] | None = None,
) -> ReceiveResult:
    """Receive an FBA stream until ``duration_s`` passes or the sender is quiet for ``idle_timeout_s``.

    Args:
        listen: (host, port) to bind for UDP (port 0 picks a free one, reported through
            ``on_ready``), or a ``ws://HOST:PORT/fba`` URL of a sender serving WebSocket clients.
        out_dir: where ``animation.bap``, ``animation.fap`` and ``avatar.mp4`` go.
        allow_remote: bind a non-loopback address.
        fps: frame rate of the written files [Hz].
        duration_s: stop after this long (``None``: only the idle timeout stops it).
        idle_timeout_s: stop when nothing arrived for this long after the first packet [s].
        render: write ``avatar.mp4``.
        png_dir: also write the rendered frames as ``frame_00000.png`` ... into this folder.
        avatar: the avatar.
        on_ready: called with the bound port once listening.
    """
    from retarget.playback import play

    avatar = avatar or load_avatar()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(listen, str):
        frames, stats = _receive_websocket(listen, duration_s, idle_timeout_s)
        where = listen
    else:
        frames, stats = _receive_udp(listen, allow_remote, duration_s, idle_timeout_s, on_ready)
        where = f"{listen[0]}:{listen[1]}"
    if not frames:
        raise RetargetError(f"no FBA frames arrived from {where}")
    bap, fap = animations_from_frames(frames, fps=fps, name="received")
    files: list[Path] = []
    if bap is not None:
        files.append(write_bap(bap, out / "animation.bap", version="3.2"))
    if fap is not None:
        files.append(write_fap(fap, out / "animation.fap"))
    if render or png_dir is not None:
        animation_to_poses(avatar, bap=bap, fap=fap)  # validates before rendering
        result = play(files, out=out / "avatar.mp4" if render else None, png_dir=png_dir, avatar=avatar)
        if result.video is not None:
            files.append(result.video)
    return ReceiveResult(frames=len(frames), stats=stats, files=tuple(files))


def _until(
    duration_s: float | None, idle_timeout_s: float, poll: Callable[[], list[FbaFrame] | None]
) -> list[FbaFrame]:
    """Poll until ``duration_s``, ``idle_timeout_s`` after the last frame, or ``poll`` says the end (None)."""
    frames: list[FbaFrame] = []
    start = time.monotonic()
    last = None
    while True:
        got = poll()
        if got is None:
            return frames
        now = time.monotonic()
        if got:
            frames += got
            last = now
        if duration_s is not None and now - start >= duration_s:
            return frames
        if last is not None and now - last >= idle_timeout_s:
            return frames


def _receive_udp(
    listen: tuple[str, int],
    allow_remote: bool,
    duration_s: float | None,
    idle_timeout_s: float,
    on_ready: Callable[[int], None] | None,
) -> tuple[list[FbaFrame], StreamStats]:
    with FbaReceiver(listen[0], listen[1], allow_remote=allow_remote) as receiver:
        if on_ready is not None:
            on_ready(receiver.port)
        frames = _until(duration_s, idle_timeout_s, lambda: receiver.poll(0.05))
        return frames + receiver.flush(), receiver.stats


def _receive_websocket(
    url: str, duration_s: float | None, idle_timeout_s: float
) -> tuple[list[FbaFrame], StreamStats]:
    """TCP neither loses nor reorders: decode in arrival order; skip P frames until the first intra."""
    stats = StreamStats()
    decoder = FbaDecoder()

    with WebSocketReceiver(url) as client:

        def poll() -> list[FbaFrame] | None:
            try:
                packet = client.recv(0.05)
            except StreamClosedError as err:
                if err.normal:  # normal end / sender going away
                    return None
                raise
            if packet is None:
                return []
            stats.received += 1
            stats.bytes += len(packet)
            frame = stats.decode(decoder, packet)
            return [] if frame is None else [frame]

        frames = _until(duration_s, idle_timeout_s, poll)
    return frames, stats
