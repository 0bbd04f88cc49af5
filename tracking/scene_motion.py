"""What moves in the scene: a running background of the sub-sampled frame, learned outside the person.

A wall, a door, a desk or a chair that has the colour of skin never moves; a hand does, or it joins an
arm. The background is a running average of the sub-sampled frames (the same cells as the blob
map), updated everywhere but under the tracked head and hands, so a hand that stops moving stays
foreground while it is tracked, and the background behind the person keeps learning. A cell is
foreground when one of its channels differs from the background by more than ``threshold``.

At the first frame the background is that frame: nothing moves yet, and only blobs that join an arm
are hands (:func:`tracking.initialisation.is_hand_candidate`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tracking.blobs import Blob, BlobMap
from tracking.box import Box
from tracking.exceptions import ConfigError

__all__ = ["MotionModelConfig", "SceneMotion"]


@dataclass(frozen=True)
class MotionModelConfig:
    """The running background.

    Attributes:
        learn_rate: weight of each new frame in the background, per frame [-] (0.02: a change is
            taken into the background in about 2 s at 25 fps).
        threshold: a cell is foreground when a channel differs by more than this [code value].
        min_moving: a blob moves when at least this fraction of its cells is foreground [-].
    """

    learn_rate: float = 0.02
    threshold: int = 18
    min_moving: float = 0.25

    def __post_init__(self) -> None:
        if not 0 < self.learn_rate <= 1:
            raise ConfigError(f"scene_motion.learn_rate must be in (0, 1], got {self.learn_rate}")
        if not 0 <= self.threshold <= 255:
            raise ConfigError(f"scene_motion.threshold must be in [0, 255], got {self.threshold}")
        if not 0 <= self.min_moving <= 1:
            raise ConfigError(f"scene_motion.min_moving must be in [0, 1], got {self.min_moving}")


class SceneMotion:
    """Foreground cells of the sub-sampled frames against a running background.

    Args:
        config: the settings.
    """

    def __init__(self, config: MotionModelConfig | None = None) -> None:
        self.config = config or MotionModelConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the background: the next frame becomes it."""
        self._background: npt.NDArray[np.float32] | None = None
        self._foreground: npt.NDArray[np.uint8] | None = None
        self._factor = 1

    def update(self, small_bgr: npt.NDArray[np.uint8], factor: int, targets: Sequence[Box]) -> None:
        """Compare a sub-sampled frame with the background, then learn it outside ``targets``.

        Args:
            small_bgr: (h, w, 3) uint8 sub-sampled frame (:attr:`BlobMap.small`).
            factor: its sub-sampling factor [px per cell].
            targets: boxes of the tracked head and hands at full resolution [px], not learned.
        """
        frame = np.asarray(small_bgr, np.float32)
        if self._background is None or self._background.shape != frame.shape or factor != self._factor:
            self._background = frame.copy()
            self._foreground = np.zeros(frame.shape[:2], np.uint8)
            self._factor = factor
            return
        diff = cv2.convertScaleAbs(cv2.absdiff(frame, self._background))
        largest = np.maximum(np.maximum(diff[..., 0], diff[..., 1]), diff[..., 2])
        _, fg = cv2.threshold(largest, self.config.threshold, 255, cv2.THRESH_BINARY)
        self._foreground = np.asarray(fg, np.uint8)
        h, w = small_bgr.shape[:2]
        learn = np.full((h, w), 255, np.uint8)
        for box in targets:
            x0, y0 = max(box.x0 // factor, 0), max(box.y0 // factor, 0)
            x1, y1 = min(-(-box.x1 // factor), w), min(-(-box.y1 // factor), h)
            learn[y0:y1, x0:x1] = 0
        cv2.accumulateWeighted(frame, self._background, self.config.learn_rate, mask=learn)

    @property
    def foreground(self) -> npt.NDArray[np.uint8] | None:
        """(h, w) uint8 foreground cells of the last frame (255 = moved), or None before any."""
        return self._foreground

    def moving_fraction(self, blob_map: BlobMap, blob: Blob) -> float:
        """Fraction of a blob's cells that are foreground [-] (0 before the second frame)."""
        fg = self._foreground
        if fg is None or fg.shape != blob_map.labels.shape:
            return 0.0
        f = blob_map.factor
        x0, y0, x1, y1 = blob.box.x0 // f, blob.box.y0 // f, -(-blob.box.x1 // f), -(-blob.box.y1 // f)
        cells = blob_map.labels[y0:y1, x0:x1] == blob.label
        total = int(np.count_nonzero(cells))
        if total == 0:
            return 0.0
        return int(np.count_nonzero(cells & (fg[y0:y1, x0:x1] > 0))) / total

    def moves(self, blob_map: BlobMap, blob: Blob) -> bool:
        """True when enough of the blob's cells moved."""
        return self.moving_fraction(blob_map, blob) >= self.config.min_moving
