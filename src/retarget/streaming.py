"""``retarget send`` and ``retarget receive``: only animation parameters travel (the paper's point).

The sender runs the whole pipeline and sends one FBA packet per frame (:mod:`retarget.net`) over
UDP and/or serves it to WebSocket clients (browsers; a client joining gets an intra frame at
once), and optionally the pose as VMC over OSC for VTuber apps. The receiver listens for UDP
(loopback unless told otherwise) or connects to a sender's WebSocket, decodes, and writes
``animation.bap``/``animation.fap`` and ``avatar.mp4`` frame by frame as they arrive: the same
frame loop and sinks as ``retarget play`` from FBA frames onward; nothing on this side needs the
tracker.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Collection, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import RetargetError
from retarget.fba.conversion import FbaPoser, fba_map
from retarget.frame_loop import LoopFrame, LoopOutcome, Sink, drive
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
)
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE
from retarget.net.udp import bare_host
from retarget.net.websocket_receiver import parse_url
from retarget.render import RenderSettings
from retarget.sinks import AvatarVideoSink, FbaFileSink, output_folder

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
    clock: Callable[[], float] = time.monotonic,
) -> ReceiveResult:
    """Receive an FBA stream until ``duration_s`` passes or the sender is quiet for ``idle_timeout_s``.

    Each frame is written as it arrives (:func:`retarget.frame_loop.drive`): ``animation.bap`` /
    ``animation.fap`` with the frame's parameters as received, ``avatar.mp4`` (and PNG frames) with
    the avatar in its pose. Memory stays flat however long the stream; stopped midway (Ctrl-C), the
    files hold the frames received. The address is bound (or the sender connected) before anything
    is made, and every output is opened before the first frame: a refused address or a bad path
    leaves nothing behind.

    Args:
        listen: (host, port) to bind for UDP (port 0 picks a free one, reported through
            ``on_ready``), or a ``ws://HOST:PORT/fba`` URL of a sender serving WebSocket clients.
        out_dir: where ``animation.bap``, ``animation.fap`` and ``avatar.mp4`` go (created).
        allow_remote: bind a non-loopback address.
        fps: frame rate of the written files [Hz].
        duration_s: stop after this long (``None``: only the idle timeout stops it) [s].
        idle_timeout_s: stop when nothing arrived for this long after the first packet [s].
        render: write ``avatar.mp4``.
        png_dir: also write the rendered frames as ``frame_00000.png`` ... into this folder.
        avatar: the avatar.
        on_ready: called once listening (or connected) with every output open: with the bound
            port (UDP; packets that arrived before it are kept) or the sender's port (WebSocket).
        clock: the clock of ``duration_s`` and ``idle_timeout_s`` [s].

    Raises:
        RetargetError: no frame arrived (nothing is left behind), the address is refused, or an
            output path is a file or cannot be written.
    """
    avatar = avatar or load_avatar()
    out = Path(out_dir)
    for path, what in ((out, "output folder"), (png_dir, "PNG folder")):
        if path is not None and Path(path).exists() and not Path(path).is_dir():
            raise RetargetError(f"the {what} {path} is a file; expected a folder (created if missing)")
    with ExitStack() as stack:
        stats: StreamStats
        flush: Callable[[], list[FbaFrame]] = list
        if isinstance(listen, str):
            client = stack.enter_context(WebSocketReceiver(listen))
            stats = StreamStats()
            poll = _websocket_poll(client, stats)
            where = listen
        else:
            receiver = stack.enter_context(FbaReceiver(listen[0], listen[1], allow_remote=allow_remote))
            stats = receiver.stats
            poll, flush = (lambda: receiver.poll(0.05)), receiver.flush
            where = f"{listen[0]}:{receiver.port}"
        folder = output_folder(stack, out)
        sinks: list[Sink] = [stack.enter_context(FbaFileSink(folder, name="received", fps=fps))]
        poser = None
        if render or png_dir is not None:
            video = AvatarVideoSink(
                avatar.model,
                RenderSettings(),
                camera="front",
                video=folder / "avatar.mp4" if render else None,
                png_dir=png_dir,
                fps=fps,
            )
            sinks.append(stack.enter_context(video))
            poser = FbaPoser(avatar)

        def check(outcome: LoopOutcome) -> None:
            if not outcome.frames:
                raise RetargetError(f"no FBA frames arrived from {where}")

        if on_ready is not None:  # every output is open: what arrives from now on is written
            on_ready(receiver.port if not isinstance(listen, str) else parse_url(listen)[1])

        frames = _arrivals(
            poll,
            flush,
            duration_s=duration_s,
            idle_timeout_s=idle_timeout_s,
            clock=clock,
            fps=fps,
            poser=poser,
        )
        outcome = drive(frames, sinks, check=check)
    names = ("animation.bap", "animation.fap", "avatar.mp4")
    files = tuple(folder / name for name in names if name in outcome.outputs)
    return ReceiveResult(frames=outcome.frames, stats=stats, files=files)


def _arrivals(
    poll: Callable[[], list[FbaFrame] | None],
    flush: Callable[[], list[FbaFrame]],
    *,
    duration_s: float | None,
    idle_timeout_s: float,
    clock: Callable[[], float],
    fps: float,
    poser: FbaPoser | None,
) -> Iterator[LoopFrame]:
    """The frames as they arrive; then what the receiver still holds (``flush``).

    The stream ends after ``duration_s``, ``idle_timeout_s`` after the last frame, or when ``poll``
    says so (``None``). ``poser`` turns each frame into the avatar's pose (for a video), or is
    ``None``.
    """
    index = 0

    def loop_frame(frame: FbaFrame) -> LoopFrame:
        qpos = None
        if poser is not None:
            qpos = poser.pose(
                bap_values=frame.bap_values,
                bap_mask=frame.bap_mask,
                fap_values=frame.fap_values,
                fap_mask=frame.fap_mask,
            )
        return LoopFrame(
            index=index, time_s=index / fps, qpos=qpos, fba=frame, input_at_s=time.perf_counter()
        )

    start = clock()
    last = None
    while True:
        got = poll()
        if got is None:
            break
        now = clock()
        for frame in got:
            yield loop_frame(frame)
            index += 1
        if got:
            last = now
        if duration_s is not None and now - start >= duration_s:
            break
        if last is not None and now - last >= idle_timeout_s:
            break
    for frame in flush():
        yield loop_frame(frame)
        index += 1


def _websocket_poll(client: WebSocketReceiver, stats: StreamStats) -> Callable[[], list[FbaFrame] | None]:
    """TCP neither loses nor reorders: decode in arrival order; skip P frames until the first intra."""
    decoder = FbaDecoder()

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

    return poll
