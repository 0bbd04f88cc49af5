"""``retarget send`` and ``retarget receive``: only animation parameters travel (the paper's point).

The sender runs the whole pipeline and sends one FBA packet per frame (:mod:`retarget.net`), and
optionally the pose as VMC over OSC for VTuber apps. The receiver listens (loopback unless told
otherwise), decodes, and writes ``animation.bap``/``animation.fap`` and ``avatar.mp4``: the same
chain as ``retarget play`` from FBA frames onward; nothing on this side needs the tracker.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import RetargetError
from retarget.fba import write_bap, write_fap
from retarget.fba.conversion import animation_to_poses, fba_map
from retarget.net import FbaFrame, FbaReceiver, FbaSender, StreamStats, VmcSender, animations_from_frames

logger = logging.getLogger(__name__)


def parse_address(text: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT`` or ``:PORT`` -> (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise RetargetError(f"an address is HOST:PORT (e.g. 127.0.0.1:9000); got {text!r}")
    return host or default_host, int(port)


class FrameStreamer:
    """A ``run(on_frame=...)`` callback sending each frame as FBA (and, optionally, VMC)."""

    def __init__(self, avatar: Avatar, fba_to: tuple[str, int] | None, vmc_to: tuple[str, int] | None):
        self.avatar = avatar
        self._map = fba_map(avatar)
        self.sender = FbaSender(*fba_to) if fba_to else None
        self.vmc = VmcSender(vmc_to[0], vmc_to[1], avatar) if vmc_to else None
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
        if self.sender is not None:
            self.bytes += self.sender.send(frame)
        if self.vmc is not None:
            self.vmc.send(qpos, fap=frame, time_s=time_s)
        self.frames += 1

    def close(self) -> None:
        """Close the sockets."""
        for item in (self.sender, self.vmc):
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
    listen: tuple[str, int],
    out_dir: str | Path,
    *,
    allow_remote: bool = False,
    fps: float = 25.0,
    duration_s: float | None = None,
    idle_timeout_s: float = 3.0,
    render: bool = True,
    avatar: Avatar | None = None,
    on_ready: Callable[[int], None] | None = None,
) -> ReceiveResult:
    """Receive an FBA stream until ``duration_s`` passes or the sender is quiet for ``idle_timeout_s``.

    Args:
        listen: (host, port) to bind; port 0 picks a free one (reported through ``on_ready``).
        out_dir: where ``animation.bap``, ``animation.fap`` and ``avatar.mp4`` go.
        allow_remote: bind a non-loopback address.
        fps: frame rate of the written files [Hz].
        duration_s: stop after this long (``None``: only the idle timeout stops it).
        idle_timeout_s: stop when nothing arrived for this long after the first packet [s].
        render: write ``avatar.mp4``.
        avatar: the avatar.
        on_ready: called with the bound port once listening.
    """
    from retarget.playback import play

    avatar = avatar or load_avatar()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames: list[FbaFrame] = []
    with FbaReceiver(listen[0], listen[1], allow_remote=allow_remote) as receiver:
        if on_ready is not None:
            on_ready(receiver.port)
        start = time.monotonic()
        last = None
        while True:
            got = receiver.poll(0.05)
            now = time.monotonic()
            if got:
                frames += got
                last = now
            if duration_s is not None and now - start >= duration_s:
                break
            if last is not None and now - last >= idle_timeout_s:
                break
        frames += receiver.flush()
        stats = receiver.stats
    if not frames:
        raise RetargetError(f"no FBA frames arrived on {listen[0]}:{listen[1]}")
    bap, fap = animations_from_frames(frames, fps=fps, name="received")
    files: list[Path] = []
    if bap is not None:
        files.append(write_bap(bap, out / "animation.bap", version="3.2"))
    if fap is not None:
        files.append(write_fap(fap, out / "animation.fap"))
    if render:
        animation_to_poses(avatar, bap=bap, fap=fap)  # validates before rendering
        result = play(files, out=out / "avatar.mp4", avatar=avatar)
        files.append(result.video)  # type: ignore[arg-type]
    return ReceiveResult(frames=len(frames), stats=stats, files=tuple(files))
