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
a colour-graded close-up, a signer on grey); see :class:`SkinConfig`. An optional adaptive refinement
(:func:`adapt_to_samples`) narrows the cloud around the colours of a tracked face.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tracking.exceptions import ConfigError

__all__ = ["SkinConfig", "adapt_to_samples", "clean_mask", "skin_mask"]

_Bounds = tuple[tuple[int, int, int], tuple[int, int, int]]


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

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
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


def clean_mask(mask: npt.NDArray[np.uint8], config: SkinConfig) -> npt.NDArray[np.uint8]:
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


def adapt_to_samples(
    config: SkinConfig,
    samples_ycrcb: npt.ArrayLike,
    *,
    spread: float = 2.5,
    min_half_width: int = 4,
) -> SkinConfig:
    """Narrow the fixed cloud around the colours of known skin pixels (optional adaptive mode).

    The new Cr and Cb ranges are ``median +- spread * 1.4826 * MAD`` of the samples (at least
    ``min_half_width`` wide on each side), intersected with the fixed cloud, so adaptation can only
    tighten the paper's thresholds, never drift out of the global skin-colour cloud.

    Args:
        config: the fixed thresholds to tighten.
        samples_ycrcb: (n, 3) Y, Cr, Cb code values of pixels known to be skin (e.g. the face).
        spread: half-width of the new range in robust standard deviations.
        min_half_width: smallest half-width of the new range [code value].

    Returns:
        A new :class:`SkinConfig`; ``config`` itself when there are fewer than 50 samples.
    """
    samples = np.asarray(samples_ycrcb, dtype=np.float64).reshape(-1, 3)
    if len(samples) < 50:
        return config
    med = np.median(samples, axis=0)
    mad = 1.4826 * np.median(np.abs(samples - med), axis=0)
    half = np.maximum(spread * mad, min_half_width)
    cr_lo, cb_lo = (int(np.floor(v)) for v in med[1:] - half[1:])
    cr_hi, cb_hi = (int(np.ceil(v)) for v in med[1:] + half[1:])
    cr_min = int(np.clip(cr_lo, config.cr_min, config.cr_max))
    cr_max = int(np.clip(cr_hi, cr_min, config.cr_max))
    cb_min = int(np.clip(cb_lo, config.cb_min, config.cb_max))
    cb_max = int(np.clip(cb_hi, cb_min, config.cb_max))
    dark_cr_min = int(np.clip(max(config.dark_cr_min, cr_min), cr_min, 255))
    return dataclasses.replace(
        config,
        cr_min=cr_min,
        cr_max=cr_max,
        cb_min=cb_min,
        cb_max=cb_max,
        dark_cr_min=dark_cr_min,
    )
