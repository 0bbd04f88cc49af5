"""Skin-colour segmentation on fixed U,V thresholds: the paper's "global skin-colour cloud".

The paper (section 3) thresholds the chrominance of the video signal. Here U and V are the
8-bit BT.601 chroma channels OpenCV calls Cb and Cr (``cv2.COLOR_BGR2YCrCb``, 128 = grey), the
encoding MPEG and H.264 video is decoded from. The cloud is a rectangle in (Cr, Cb) with a luma gate:

- ``cr_min <= Cr <= cr_max`` and ``cb_min <= Cb <= cb_max``;
- ``y_min <= Y``: below that the chroma of compressed video is mostly noise;
- pixels darker than ``dark_y`` must reach ``dark_cr_min`` instead of ``cr_min``: the cloud narrows
  towards black, which rejects dim warm backgrounds (brown wood, shadowed beige walls) while dark skin,
  which is strongly saturated in Cr, stays in. Setting ``dark_cr_min = cr_min`` gives the plain
  rectangle.

The defaults were tuned on the shared clips (light skin on a white wall, dark skin on red and grey,
a colour-graded close-up, a signer on grey); see :class:`SkinConfig`. Such thresholds fail in the
next room: the default mode learns the person's skin from their detected face instead
(:mod:`tracking.skin_model`) and keeps this cloud as the ``fixed`` mode.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
import numpy.typing as npt

from tracking.exceptions import ConfigError

__all__ = ["SKIN_MODES", "SkinClassifier", "SkinConfig", "clean_mask", "skin_mask"]

_Bounds = tuple[tuple[int, int, int], tuple[int, int, int]]

SKIN_MODES = ("fixed", "adaptive", "auto")
"""``fixed``: the paper's cloud and colour-only initialisation. ``adaptive``: the face detector finds
the person and the skin colour is learned from their face (:mod:`tracking.skin_model`); the fixed
cloud only until a face gave enough skin pixels to learn from. ``auto`` (default): adaptive, and when
no face was detected for ``AUTO_FALLBACK_S`` the paper's colour initialisation may start too (the head
is reported UNCHECKED until the detector sees it)."""


class SkinClassifier(Protocol):
    """What blob recognition and region growing need of a skin model (fixed or learned)."""

    @property
    def open_px(self) -> int:
        """Opening kernel of the sub-sampled mask [small px]."""
        ...

    @property
    def close_px(self) -> int:
        """Closing kernel of the sub-sampled mask [small px]."""
        ...

    def mask(self, image_bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """(h, w) uint8 mask of a BGR image, 255 = skin."""
        ...


@dataclass(frozen=True)
class SkinConfig:
    """Fixed skin-colour thresholds in (Y, Cr, Cb), all in 8-bit code values [0, 255].

    Defaults and why (percentiles measured on hand-picked skin and background patches):

    - ``cr_min=133``: light skin on the white wall of ``comprendpas.mpg`` has Cr 131-144 (median
      134); the wall is 126-129. Lower values pull in the wall's shadows.
    - ``cr_max=160``: the red studio background of ``head_stationary.mp4`` sits at Cr 160-176; dark
      skin reaches 167 on the cheeks, but the lost highlights are closed by the morphology.
    - ``cb_min=100``: the mustard shirt in ``head_stationary.mp4`` has Cb 86-120 (median 99); faces
      are 96-125 (medians 111-121).
    - ``cb_max=128``: the whitish skin of the signer in ``SOUP.mp4`` reaches Cb 127; the grey and blue
      backgrounds are at 131 and above.
    - ``y_min=60``, ``dark_y=80``, ``dark_cr_min=137``: the brown wood behind the colour-graded close-up
      (``WolfgangLanger_Pexels.mp4``) is Y 45-70, Cr 132-135; dark skin at Y 60-80 has Cr 139-145.

    Attributes:
        y_min: lowest luma of a skin pixel [code value].
        y_max: highest luma of a skin pixel [code value].
        cr_min: lowest Cr (V) of a skin pixel at luma >= ``dark_y`` [code value].
        cr_max: highest Cr (V) of a skin pixel [code value].
        cb_min: lowest Cb (U) of a skin pixel [code value].
        cb_max: highest Cb (U) of a skin pixel [code value].
        dark_y: luma below which ``dark_cr_min`` applies [code value].
        dark_cr_min: lowest Cr of a skin pixel darker than ``dark_y`` [code value].
        open_px: side of the square opening kernel on the sub-sampled mask [small px]; 0 = none.
        close_px: side of the square closing kernel on the sub-sampled mask [small px]; 0 = none.
        mode: ``"fixed"``, ``"adaptive"`` or ``"auto"`` (:data:`SKIN_MODES`); the thresholds above
            are the fixed cloud, used in fixed mode and by auto where no face skin was learned.
    """

    y_min: int = 60
    y_max: int = 255
    cr_min: int = 133
    cr_max: int = 160
    cb_min: int = 100
    cb_max: int = 128
    dark_y: int = 80
    dark_cr_min: int = 137
    open_px: int = 2
    close_px: int = 3
    mode: str = "auto"

    def __post_init__(self) -> None:
        if self.mode not in SKIN_MODES:
            raise ConfigError(f"skin.mode must be one of {list(SKIN_MODES)}, got {self.mode!r}")
        for field in dataclasses.fields(self):
            if field.name == "mode":
                continue
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ConfigError(
                    f"skin.{field.name} must be an integer, got {value!r} ({type(value).__name__})"
                )
            if not 0 <= value <= 255:
                raise ConfigError(f"skin.{field.name} must be in [0, 255], got {value}")
        for lo, hi in (("y_min", "y_max"), ("cr_min", "cr_max"), ("cb_min", "cb_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ConfigError(
                    f"skin.{lo} ({getattr(self, lo)}) must not exceed skin.{hi} "
                    f"({getattr(self, hi)}): the skin-colour cloud would be empty"
                )
        if self.dark_cr_min < self.cr_min:
            raise ConfigError(
                f"skin.dark_cr_min ({self.dark_cr_min}) must be >= skin.cr_min ({self.cr_min}): "
                "the cloud narrows towards black, it never widens"
            )

    @functools.cached_property
    def _inrange_boxes(self) -> tuple[_Bounds, _Bounds | None]:
        """The cloud as ``cv2.inRange`` boxes: the bright part, and the dark part (None if absent).

        Computed once per config (``cached_property`` stores it beside the frozen fields), not for
        every mask of every frame.
        """
        dark = None
        if self.y_min < self.dark_y:
            dark = (
                (self.y_min, self.dark_cr_min, self.cb_min),
                (min(self.dark_y - 1, self.y_max), self.cr_max, self.cb_max),
            )
        return self.lower_upper(), dark

    def mask(self, image_bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """(h, w) uint8 mask of a BGR image, 255 = inside the fixed cloud (:func:`skin_mask`)."""
        return skin_mask(image_bgr, self)

    def lower_upper(self) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        """The (Y, Cr, Cb) bounds of the bright part of the cloud, for ``cv2.inRange``."""
        return (
            (max(self.y_min, self.dark_y), self.cr_min, self.cb_min),
            (self.y_max, self.cr_max, self.cb_max),
        )


def skin_mask(image_bgr: npt.NDArray[np.uint8], config: SkinConfig) -> npt.NDArray[np.uint8]:
    """Classify every pixel of a BGR image (or a view into one) as skin.

    Args:
        image_bgr: (h, w, 3) uint8 BGR image; a non-contiguous ROI view is fine.
        config: the thresholds.

    Returns:
        (h, w) uint8 mask, 255 = skin, 0 = not skin.
    """
    ycrcb = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2YCrCb)
    bright, dark = config._inrange_boxes
    mask = cv2.inRange(ycrcb, *bright)
    if dark is not None:
        cv2.bitwise_or(mask, cv2.inRange(ycrcb, *dark), dst=mask)
    return np.asarray(mask, np.uint8)


def clean_mask(mask: npt.NDArray[np.uint8], config: SkinClassifier) -> npt.NDArray[np.uint8]:
    """Morphological clean-up of a sub-sampled skin mask: opening removes specks, closing fills holes.

    Args:
        mask: (h, w) uint8 mask, 255 = skin.
        config: gives the kernel sizes (``open_px``, ``close_px``) [small px].

    Returns:
        A new (h, w) uint8 mask.
    """
    out = mask
    if config.open_px > 1:
        out = _morph(out, config.open_px, opening=True)
    if config.close_px > 1:
        out = _morph(out, config.close_px, opening=False)
    return out if out is not mask else mask.copy()


def _morph(mask: npt.NDArray[np.uint8], size: int, *, opening: bool) -> npt.NDArray[np.uint8]:
    """Opening or closing whose two steps use mirrored anchors, so even kernels do not shift."""
    kernel = _square(size)
    a = size // 2
    first, second = (cv2.erode, cv2.dilate) if opening else (cv2.dilate, cv2.erode)
    out = first(mask, kernel, anchor=(a, a))
    return np.asarray(second(out, kernel, anchor=(size - 1 - a, size - 1 - a)), np.uint8)


@functools.lru_cache(maxsize=8)
def _square(size: int) -> npt.NDArray[np.uint8]:
    """A square structuring element of side ``size`` (cached; not to be modified)."""
    return np.ones((size, size), np.uint8)
