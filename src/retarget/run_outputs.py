"""``retarget run``'s own outputs, written frame by frame: tracks, the side-by-side video, the angle plot.

- :class:`TracksSink`: ``tracks.csv``, by the tracker's own writer (:func:`tracking.write_tracks_csv`),
  fed row by row;
- :class:`SideBySideSink`: ``side_by_side.mp4``, the input with the paper's overlays beside the
  avatar panel that an :class:`~retarget.sinks.AvatarVideoSink` rendered for the same frame;
- :class:`AnglesPlotSink`: ``angles.png``, head nick and turn over time (the paper's figure 6),
  from a bounded series (:class:`BoundedSeries`).

This module is one of the edges allowed to use OpenCV (drawing the overlay and the plot).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from retarget.exceptions import RetargetError
from retarget.frame_loop import LoopFrame, Sink
from retarget.render import Mp4Writer, write_png
from retarget.sinks import AvatarVideoSink

#: Samples per curve kept for ``angles.png`` (a 900-px plot; an hour at 25 fps is 90,000 frames).
PLOT_SAMPLES = 8192

_QUEUE_FRAMES = 64  # rows handed to the tracks.csv writer and not yet written
_END = object()
_DISCARD = object()


class _Discarded(Exception):
    """Raised inside the tracks.csv writer to make it remove its temporary file."""


class TracksSink(Sink):
    """``tracks.csv``: one row per observation, written as the frames come.

    The tracker's writer (:func:`tracking.write_tracks_csv`) takes an iterable and writes under a
    temporary name until it ends; here it runs in a thread that reads the rows from a bounded
    queue, so the file is the tracker's own format, row by row, with nothing kept per frame.

    Args:
        path: the ``tracks.csv`` to write.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._queue: queue.Queue[object] = queue.Queue(maxsize=_QUEUE_FRAMES)
        self._error: BaseException | None = None
        self._frames = 0
        self._thread = threading.Thread(target=self._write_file, name="tracks.csv", daemon=True)
        self._thread.start()

    def _rows(self) -> Iterator[object]:
        while True:
            item = self._queue.get()
            if item is _END:
                return
            if item is _DISCARD:
                raise _Discarded
            yield item

    def _write_file(self) -> None:
        from tracking import write_tracks_csv

        try:
            write_tracks_csv(self.path, self._rows())  # type: ignore[arg-type]
        except _Discarded:
            pass
        except BaseException as err:  # reported by the next write() or finish()
            self._error = err

    @property
    def frames(self) -> int:
        """Rows written (or queued to be)."""
        return self._frames

    def _put(self, item: object) -> None:
        while True:
            if self._error is not None:
                raise RetargetError(f"cannot write {self.path}: {self._error}") from self._error
            if not self._thread.is_alive():
                raise RetargetError(f"the writer of {self.path} has stopped")
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def write(self, frame: LoopFrame) -> None:
        """Hand the frame's observation to the writer."""
        if frame.observation is None:
            raise RetargetError(f"frame {frame.index} carries no observation for {self.path.name}")
        self._put(frame.observation)
        self._frames += 1

    def finish(self) -> dict[Path, int]:
        """Let the writer end the file and rename it (nothing is written for no rows)."""
        if not self._frames:
            self.discard()
            return {}
        self._put(_END)
        self._thread.join()
        if self._error is not None:
            raise RetargetError(f"cannot write {self.path}: {self._error}") from self._error
        return {self.path: self._frames}

    def discard(self) -> None:
        """Make the writer remove its temporary file."""
        if self._thread.is_alive():
            try:
                self._queue.put(_DISCARD, timeout=5.0)
            except queue.Full:  # the writer is stuck: it is a daemon thread, its file goes with it
                return
            self._thread.join()


class SideBySideSink(Sink):
    """``side_by_side.mp4``: the input with overlays, resized to the panel's height, left of the avatar.

    Args:
        path: the ``.mp4`` to write.
        fps: frame rate [Hz].
        input_size: (width, height) of the input frames [px].
        avatar: the sink that renders the avatar panel of each frame (written before this one).
        overlay: draws a frame's overlays on its input image (BGR in, BGR out).
    """

    group = "render"

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float,
        input_size: tuple[int, int],
        avatar: AvatarVideoSink,
        overlay: Callable[[LoopFrame], npt.NDArray[np.uint8]],
    ) -> None:
        width, height = input_size
        panel_w, panel_h = avatar.size
        self._avatar = avatar
        self._overlay = overlay
        self._frame: npt.NDArray[np.uint8] | None = None
        self._writer: Mp4Writer | None = Mp4Writer(
            path, fps=fps, size=(left_panel_width(width, height, panel_h) + panel_w, panel_h)
        )

    @property
    def frames(self) -> int:
        """Frames written."""
        return self._writer.frames if self._writer is not None else 0

    def write(self, frame: LoopFrame) -> None:
        """Compose the frame beside the panel just rendered and write it."""
        panel = self._avatar.panel
        if panel is None or frame.image is None or self._writer is None:
            raise RetargetError(f"frame {frame.index}: no input image or avatar panel to put side by side")
        self._frame = side_by_side(self._overlay(frame), panel, self._frame)
        self._writer.write(self._frame)

    def finish(self) -> dict[Path, int]:
        """Finish the video."""
        if self._writer is None:
            return {}
        writer, self._writer = self._writer, None
        if not writer.frames:
            writer.close(keep=False)
            return {}
        return {writer.close(): writer.frames}

    def discard(self) -> None:
        """Remove the partial video."""
        if self._writer is not None:
            self._writer.close(keep=False)
            self._writer = None


class BoundedSeries:
    """A time series of any length in at most ``capacity`` samples, evenly spaced in frames.

    Every frame is kept until the series is full; then every other sample is dropped and only
    every 2nd (then 4th, ...) frame is taken from then on.

    Args:
        capacity: samples kept at most (even).
    """

    def __init__(self, capacity: int = PLOT_SAMPLES) -> None:
        if capacity < 2 or capacity % 2:
            raise ValueError(f"capacity must be even and >= 2; got {capacity}")
        self.capacity = capacity
        self._index = np.empty(capacity, np.int64)
        self._values = np.empty((capacity, 0))
        self._n = 0
        self._stride = 1
        self.frames = 0

    def add(self, values: npt.ArrayLike) -> None:
        """Record the next frame's values (the same number each frame)."""
        row = np.asarray(values, dtype=np.float64).ravel()
        if self._values.shape[1] != row.size:
            if self.frames:
                raise ValueError(f"a series of {self._values.shape[1]} values got {row.size}")
            self._values = np.empty((self.capacity, row.size))
        frame, self.frames = self.frames, self.frames + 1
        if frame % self._stride:
            return
        if self._n == self.capacity:
            self._index[: self._n // 2] = self._index[: self._n : 2]
            self._values[: self._n // 2] = self._values[: self._n : 2]
            self._n //= 2
            self._stride *= 2
            if frame % self._stride:
                return
        self._index[self._n] = frame
        self._values[self._n] = row
        self._n += 1

    @property
    def index(self) -> npt.NDArray[np.int64]:
        """(n,) the frame index of each sample kept (a copy)."""
        return self._index[: self._n].copy()

    @property
    def values(self) -> npt.NDArray[np.float64]:
        """(n, k) the samples kept (a copy)."""
        return self._values[: self._n].copy()


class AnglesPlotSink(Sink):
    """``angles.png``: head nick (FAP 48) and turn (FAP 49) of the frames written, plotted at the end.

    Args:
        path: the PNG to write.
        fps: frame rate [Hz].
    """

    def __init__(self, path: str | Path, *, fps: float) -> None:
        self.path = Path(path)
        self.fps = fps
        self._series: BoundedSeries | None = BoundedSeries()

    @property
    def frames(self) -> int:
        """Frames recorded."""
        return self._series.frames if self._series is not None else 0

    def write(self, frame: LoopFrame) -> None:
        """Record the frame's head angles."""
        if frame.fba is None or frame.fba.fap_values is None or self._series is None:
            raise RetargetError(f"frame {frame.index} carries no FAPs for {self.path.name}")
        self._series.add(frame.fba.fap_values[47:49])

    def finish(self) -> dict[Path, int]:
        """Draw and write the plot."""
        series, self._series = self._series, None
        if series is None or not series.frames:
            return {}
        values = series.values
        plot = plot_angles(
            values[:, 0], values[:, 1], fps=self.fps, frame_index=series.index, n_frames=series.frames
        )
        return {write_png(self.path, plot): series.frames}

    def discard(self) -> None:
        """Drop the series."""
        self._series = None


def avatar_size(height: int) -> tuple[int, int]:
    """An even 4:3 render size for the avatar panel, within the 1280x720 offscreen buffer."""
    h = min(720, max(120, height - height % 2))
    w = min(1280, (h * 4 // 3) // 2 * 2)
    return w, h


def left_panel_width(width: int, height: int, panel_height: int) -> int:
    """Width [px] of a width x height input resized to ``panel_height``, rounded, then down to even.

    The one formula for the side-by-side video's writer size and for each frame it is given.
    """
    return int(round(width * (panel_height / height))) // 2 * 2


def side_by_side(
    overlay_bgr: npt.NDArray[np.uint8],
    panel_rgb: npt.NDArray[np.uint8],
    out: npt.NDArray[np.uint8] | None = None,
) -> npt.NDArray[np.uint8]:
    """The input with overlays (resized to the avatar panel's height) left, the avatar right [RGB].

    ``out``: a frame of the right size to fill (reused from frame to frame), else a new one.
    """
    h = panel_rgb.shape[0]
    w = left_panel_width(overlay_bgr.shape[1], overlay_bgr.shape[0], h)
    if out is None or out.shape != (h, w + panel_rgb.shape[1], 3):
        out = np.empty((h, w + panel_rgb.shape[1], 3), np.uint8)
    left = cv2.resize(overlay_bgr, (w, h), interpolation=cv2.INTER_LINEAR)
    out[:, :w] = cv2.cvtColor(left, cv2.COLOR_BGR2RGB)
    out[:, w:] = panel_rgb
    return out


def plot_angles(
    head_pitch: npt.ArrayLike,
    head_yaw: npt.ArrayLike,
    *,
    fps: float,
    size: tuple[int, int] = (900, 360),
    frame_index: npt.ArrayLike | None = None,
    n_frames: int | None = None,
) -> npt.NDArray[np.uint8]:
    """An RGB plot of head nick (FAP 48, head_pitch) and turn (FAP 49, head_yaw) over time [AU].

    Args:
        head_pitch: FAP 48 per sample [1e-5 rad].
        head_yaw: FAP 49 per sample [1e-5 rad].
        fps: frame rate [Hz].
        size: (width, height) of the plot [px].
        frame_index: the frame of each sample (default: 0, 1, 2, ...: every frame).
        n_frames: frames the time axis spans (default: one per sample).
    """
    width, height = size
    img = np.full((height, width, 3), 255, np.uint8)
    pitch, yaw = np.asarray(head_pitch, float), np.asarray(head_yaw, float)
    samples = len(pitch)
    index = np.arange(samples) if frame_index is None else np.asarray(frame_index)
    n = samples if n_frames is None else int(n_frames)
    left, right, top, bottom = 70, 20, 30, 40
    vmax = max(1000.0, float(np.max(np.abs(np.concatenate([pitch, yaw])))) if samples else 1000.0) * 1.1

    def xy(k: float, v: float) -> tuple[int, int]:
        x = left + (width - left - right) * (k / max(n - 1, 1))
        y = top + (height - top - bottom) * (0.5 - 0.5 * v / vmax)
        return int(round(x)), int(round(y))

    grey, black = (200, 200, 200), (0, 0, 0)
    cv2.line(img, xy(0, 0), xy(max(n - 1, 1), 0), grey, 1)
    cv2.rectangle(img, (left, top), (width - right, height - bottom), black, 1)
    for value in (-vmax / 1.1, vmax / 1.1):
        cv2.putText(img, f"{value:+.0f}", (5, xy(0, value)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1)
    for seconds in range(0, int(n / fps) + 1, max(1, int(n / fps / 10) or 1)):
        x = xy(seconds * fps, 0)[0]
        cv2.putText(
            img, f"{seconds}s", (x - 8, height - bottom + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1
        )
    curves = (
        (pitch, (200, 30, 30), "nick: FAP 48 head_pitch [1e-5 rad]", left + 5),
        (yaw, (30, 30, 200), "turn: FAP 49 head_yaw [1e-5 rad]", left + 330),
    )
    for values, colour, label, label_x in curves:
        if samples > 1:
            pts = np.array([xy(int(k), v) for k, v in zip(index, values, strict=True)], np.int32)
            cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        cv2.putText(img, label, (label_x, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
    return img
