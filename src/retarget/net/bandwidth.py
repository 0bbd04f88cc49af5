"""Bandwidth of an animation sent as the FBA stream, as VMC bundles, and of its video as H.264.

Rates are payload bits per second of the UDP datagrams (the FBA packets with their header and CRC,
or the OSC bundles); add 28 bytes of IPv4 + UDP header per packet for the wire rate.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from retarget.avatar import Avatar
from retarget.exceptions import RetargetError
from retarget.fba.conversion import animation_to_poses
from retarget.fba.io import FbaAnimation
from retarget.net.codec import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE, FbaEncoder
from retarget.net.frame import frames_from_animations
from retarget.net.vmc import VmcPoser
from retarget.render import transcode_h264

#: IPv4 (20) + UDP (8) header bytes per datagram.
UDP_IP_OVERHEAD_BYTES = 28


@dataclass(frozen=True)
class StreamRate:
    """Size of a stream.

    Attributes:
        packets: datagrams.
        payload_bytes: datagram payload bytes.
        duration_s: the clip's length [s].
    """

    packets: int
    payload_bytes: int
    duration_s: float

    @property
    def kbit_s(self) -> float:
        """Payload rate [kbit/s]."""
        return 8e-3 * self.payload_bytes / self.duration_s

    @property
    def wire_kbit_s(self) -> float:
        """Rate with the IPv4 + UDP headers [kbit/s]."""
        return 8e-3 * (self.payload_bytes + UDP_IP_OVERHEAD_BYTES * self.packets) / self.duration_s


def _duration_s(bap: FbaAnimation | None, fap: FbaAnimation | None) -> float:
    return max(a.duration_s for a in (bap, fap) if a is not None)


def fba_stream_rate(
    bap: FbaAnimation | None = None,
    fap: FbaAnimation | None = None,
    *,
    intra_interval: int = DEFAULT_INTRA_INTERVAL,
    quant_scale: int = DEFAULT_QUANT_SCALE,
) -> StreamRate:
    """Encode a clip as the FBA stream (one packet per frame at the clip's fps) and measure it."""
    encoder = FbaEncoder(intra_interval=intra_interval, quant_scale=quant_scale, stream_id=0)
    sizes = [len(encoder.encode(frame)) for frame in frames_from_animations(bap, fap)]
    return StreamRate(len(sizes), sum(sizes), _duration_s(bap, fap))


def vmc_rate(avatar: Avatar, bap: FbaAnimation | None = None, fap: FbaAnimation | None = None) -> StreamRate:
    """Play a clip on the avatar and measure its VMC bundles (one per frame)."""
    poses, _ = animation_to_poses(avatar, bap=bap, fap=fap)
    poser = VmcPoser(avatar)
    frames = list(frames_from_animations(bap, fap))
    fps = (bap or fap).fps  # type: ignore[union-attr]
    sizes = [
        poser.bundle(q, fap=frames[k] if k < len(frames) else None, time_s=k / fps).size
        for k, q in enumerate(poses)
    ]
    return StreamRate(len(sizes), sum(sizes), _duration_s(bap, fap))


def h264_rate(video: str | Path, *, crf: int = 23, max_frames: int | None = None) -> StreamRate:
    """Encode ``video`` as H.264 (libx264, no audio) with imageio-ffmpeg's ffmpeg and measure the file.

    ``max_frames`` encodes and measures only the first N frames (None: the whole clip).
    """
    try:
        import imageio_ffmpeg
    except ImportError as err:
        raise RetargetError("h264_rate needs imageio-ffmpeg (pip install imageio-ffmpeg)") from err
    n_frames, duration_s = imageio_ffmpeg.count_frames_and_secs(str(video))
    if max_frames is not None and 0 < max_frames < n_frames:
        duration_s *= max_frames / n_frames
        n_frames = max_frames
    with tempfile.TemporaryDirectory() as tmp:
        size = transcode_h264(video, Path(tmp) / "clip.mp4", crf=crf, max_frames=max_frames).stat().st_size
    return StreamRate(n_frames, size, duration_s)
