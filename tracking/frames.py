"""Checks on the frames handed to the tracker: clear errors instead of OpenCV crashes."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from tracking.exceptions import FrameError

__all__ = ["MAX_FRAME_PIXELS", "MIN_FRAME_SIDE_PX", "check_frame", "is_too_small"]

MIN_FRAME_SIDE_PX = 32
"""Frames with a side shorter than this [px] are accepted but nothing is searched in them."""

MAX_FRAME_PIXELS = 64_000_000
"""Frames with more pixels than this are refused (a 16K frame has about 133 M; 8K UHD 33 M)."""


def check_frame(frame: object) -> npt.NDArray[np.uint8]:
    """Validate a BGR frame.

    Args:
        frame: what the caller handed in; expected a (H, W, 3) uint8 BGR numpy array.

    Returns:
        The same array (not copied).

    Raises:
        FrameError: it is not a numpy array, not uint8, not (H, W, 3), empty or too large.
    """
    if not isinstance(frame, np.ndarray):
        raise FrameError(
            f"expected a frame as a numpy.ndarray of shape (H, W, 3) and dtype uint8 (BGR), "
            f"got {type(frame).__name__}"
        )
    if frame.size == 0:
        raise FrameError(f"empty frame: shape {frame.shape}; expected (H, W, 3) with H, W > 0")
    if frame.dtype != np.uint8:
        raise FrameError(
            f"expected dtype uint8 (8-bit BGR), got {frame.dtype}; convert e.g. with "
            "np.clip(frame * 255, 0, 255).astype(np.uint8) for floats in [0, 1]"
        )
    if frame.ndim == 2:
        raise FrameError(
            f"greyscale frame of shape {frame.shape}: skin segmentation needs colour; expected "
            "(H, W, 3) BGR (cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) gives a frame without skin)"
        )
    if frame.ndim != 3 or frame.shape[2] != 3:
        hint = (
            "; for BGRA use cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)"
            if frame.ndim == 3 and frame.shape[2] == 4
            else ""
        )
        raise FrameError(f"expected a (H, W, 3) BGR frame, got shape {frame.shape}{hint}")
    if frame.shape[0] * frame.shape[1] > MAX_FRAME_PIXELS:
        raise FrameError(
            f"frame of {frame.shape[1]}x{frame.shape[0]} px is larger than the "
            f"{MAX_FRAME_PIXELS} px the tracker accepts; resize it first"
        )
    return frame


def is_too_small(frame: npt.NDArray[np.uint8]) -> bool:
    """True when the frame is too small to find a person in (a "not found" observation)."""
    return min(frame.shape[0], frame.shape[1]) < MIN_FRAME_SIDE_PX
