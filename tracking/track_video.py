"""One call from a video (file, camera or image folder) to per-frame observations."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tracking.config import TrackerConfig
from tracking.observation import Observation
from tracking.sources import VideoSource, open_source
from tracking.tracker import Tracker
from tracking.tracks_csv import write_tracks_csv

__all__ = ["track_video"]


def track_video(
    source: str | Path | int | VideoSource,
    *,
    config: TrackerConfig | None = None,
    max_frames: int | None = None,
    tracks_csv: str | Path | None = None,
    on_frame: Callable[[npt.NDArray[np.uint8], Observation, Tracker], None] | None = None,
) -> list[Observation]:
    """Track every frame of a video.

    Args:
        source: a video file, an image folder, a camera index, or an open :class:`VideoSource`
            (which is then closed at the end too).
        config: tracker settings (defaults: the paper's fixed-threshold mode).
        max_frames: stop after this many frames (needed for a camera).
        tracks_csv: also write the observations to this ``tracks.csv``.
        on_frame: called after each frame with ``(frame_bgr, observation, tracker)``, e.g. to draw
            :func:`tracking.overlay.draw_overlay` with ``tracker.debug``.

    Returns:
        One :class:`Observation` per frame, in order.

    Raises:
        VideoSourceError: the source cannot be opened or read.
    """
    tracker = Tracker(config)
    observations: list[Observation] = []
    src = source if isinstance(source, VideoSource) else open_source(source)
    with src:
        for frame in src:
            if max_frames is not None and frame.index >= max_frames:
                break
            obs = tracker.process(frame.image, frame.timestamp_s)
            observations.append(obs)
            if on_frame is not None:
                on_frame(frame.image, obs, tracker)
    if tracks_csv is not None:
        write_tracks_csv(tracks_csv, observations)
    return observations
