"""``retarget serve``: stream BAP/FAP files on a loop to browsers, for reviewing a take offline.

The files' frames are encoded once per loop pass and sent at the files' frame rate over the
WebSocket of a :class:`~retarget.net.WebSocketBroadcaster`, which also serves the browser client
at ``/`` and the avatar at ``/avatar.json``. A client joining gets an intra frame at once.
Timestamps keep counting across loops, so a page's latency reading stays meaningful; the
sequence numbers run on too (the encoder's P frames predict across the loop's seam).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import RetargetError
from retarget.net import FbaEncoder, FbaFrame, WebSocketBroadcaster, frames_from_animations
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE
from retarget.net.frame import SEQ_MODULO
from retarget.playback import load_animations
from retarget.web_avatar import avatar_scene_json

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServeResult:
    """What one serve session sent.

    Attributes:
        frames: frames sent.
        loops: complete passes over the files.
        bytes: FBA bytes encoded [bytes].
        clients: WebSocket clients that joined.
    """

    frames: int
    loops: int
    bytes: int
    clients: int


def _restamped(frame: FbaFrame, timestamp_ms: int) -> FbaFrame:
    return FbaFrame(
        bap_values=frame.bap_values,
        bap_mask=frame.bap_mask,
        fap_values=frame.fap_values,
        fap_mask=frame.fap_mask,
        viseme=frame.viseme,
        expression=frame.expression,
        timestamp_ms=timestamp_ms % SEQ_MODULO,
    )


def serve(
    paths: Sequence[str | Path],
    listen: tuple[str, int],
    *,
    allow_remote: bool = False,
    allowed_origins: Collection[str] = (),
    quant_scale: int = DEFAULT_QUANT_SCALE,
    intra_interval: int = DEFAULT_INTRA_INTERVAL,
    source_unit: str | None = None,
    loops: int | None = None,
    duration_s: float | None = None,
    avatar: Avatar | None = None,
    clock: Callable[[], float] = time.monotonic,
    on_ready: Callable[[WebSocketBroadcaster], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> ServeResult:
    """Stream one ``.bap`` and/or one ``.fap`` file on a loop to WebSocket clients.

    Args:
        paths: the files (see :func:`retarget.playback.load_animations`).
        listen: (host, port) of the WebSocket and the page; loopback unless ``allow_remote``.
        allow_remote: let ``listen`` be a non-loopback address.
        allowed_origins: browser origins let in beyond loopback pages and the server's own page.
        quant_scale: the FBA quantiser, 1-31 (see :class:`~retarget.net.FbaEncoder`).
        intra_interval: an intra frame every this many frames.
        source_unit: the BAP file's angle unit where it cannot be told (``"deg*555.6"``).
        loops: stop after this many passes (``None``: until ``duration_s`` or an interrupt).
        duration_s: stop after this long [s].
        avatar: the avatar the page draws (default: the shipped one).
        clock: the time [s] frames are paced by (monotonic).
        on_ready: called with the broadcaster once it listens (e.g. to print its URL).
        should_stop: asked before every frame; True ends the session (e.g. a
            ``threading.Event().is_set`` of a caller running this in a thread).

    Raises:
        RetargetError: a file cannot be read, the files have no frames, or the address cannot
            be listened on.
    """
    if loops is not None and loops < 1:
        raise RetargetError(f"loops must be >= 1, got {loops}")
    bap, fap = load_animations(paths, source_unit=source_unit)
    frames = list(frames_from_animations(bap=bap, fap=fap))
    if not frames:
        raise RetargetError(f"no frames in {', '.join(str(p) for p in paths)}")
    fps = (bap or fap).fps  # type: ignore[union-attr]
    if not fps > 0:
        raise RetargetError(f"the files' frame rate must be positive, got {fps}")
    avatar = avatar or load_avatar()
    encoder = FbaEncoder(quant_scale=quant_scale, intra_interval=intra_interval)
    broadcaster = WebSocketBroadcaster(
        listen[0],
        listen[1],
        allow_remote=allow_remote,
        allowed_origins=allowed_origins,
        avatar_json=lambda: avatar_scene_json(avatar),
    )
    sent = size = 0
    start = clock()
    try:
        if on_ready is not None:
            on_ready(broadcaster)
        while loops is None or sent < loops * len(frames):
            due = start + sent / fps
            if (duration_s is not None and due - start >= duration_s) or (should_stop and should_stop()):
                break
            while (wait := due - clock()) > 0:
                if broadcaster.pump(min(wait, 0.05)):
                    encoder.force_intra()
            if broadcaster.pump(0.0):  # before encoding: a client that just joined gets an intra frame
                encoder.force_intra()
            packet = encoder.encode(_restamped(frames[sent % len(frames)], round(sent * 1000.0 / fps)))
            broadcaster.send(packet, pump=False)
            sent += 1
            size += len(packet)
    finally:
        clients = broadcaster.stats.opened
        broadcaster.close()
    logger.info("served %d frames (%d loops) to %d clients", sent, sent // len(frames), clients)
    return ServeResult(frames=sent, loops=sent // len(frames), bytes=size, clients=clients)
