"""This person's skin colour, learned from their detected face (the adaptive skin mode).

The paper's fixed U,V cloud holds one lab's light and camera. Here the colour model is learned from
the pixels of the face the detector found, so it fits this person, this light and this camera, and a
wall or shirt of another shade stays out of it.

Colour space: rg chromaticity, ``r = R / (R + G + B)``, ``g = G / (R + G + B)``. Shading scales all
three channels by one factor (also after the camera's gamma, a power law), so a shaded hand has the
chromaticity of the lit face; Y,Cr,Cb's chroma would shrink towards grey instead. Measured on the
shared clips (medians): the face of ``liveportrait_d9`` is at r 0.459 / g 0.304 and its peach wall at
0.391 / 0.327; the hands of ``liveportrait_s20`` at 0.40 / 0.31 and the beige top behind them at
0.35 / 0.34; ``single_face``'s face 0.440 / 0.299, its yellow wall 0.427 / 0.346.

The model is a Gaussian in (r, g) with a floor on its spread, and a luma band below the face's
own brightness (a hand may be in shade, not in the dark). It is evaluated once per update on the
bins of a 64 x 64 x 64 BGR lookup table, so that classifying a pixel is one table lookup.

Sampling the face (:func:`face_skin_samples`): the inner part of the detector's box, and of that
only the pixels near the dominant colour: eyes, brows, lips, nostrils, hair, beard and the frames of
glasses differ in brightness or chromaticity from the skin and fall outside a robust core
(median +- ``core_sigmas`` robust standard deviations in r, g and luma).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tracking.box import Box
from tracking.exceptions import ConfigError

__all__ = [
    "RG_BINS",
    "LearnedSkin",
    "SkinModelConfig",
    "SkinStats",
    "background_histogram",
    "face_skin_samples",
    "skin_stats",
]

_BITS = 6
_SHIFT = 8 - _BITS
_BINS = 1 << _BITS
_STEP = 256 // _BINS
_MAD_TO_SIGMA = 1.4826

RG_BINS = 64
"""Bins per axis of the background's chromaticity histogram (1/64 = 0.016 in r and g) [-]."""

FACE_INNER = (0.18, 0.82, 0.2, 0.95)
"""The part of a detector's face box sampled for skin: x from, x to, y from, y to [box fractions].
The box spans about brows to chin; its outer columns hold background and hair."""


@dataclass(frozen=True)
class SkinModelConfig:
    """How the skin model is learned and how wide it is.

    Attributes:
        sigmas: a pixel is skin within this many (inflated) standard deviations of the face's
            chromaticity (Mahalanobis distance) [-].
        inflate: the face's chromaticity spread is widened by this factor for the hands (palms are
            redder, the light on them differs) [-].
        min_sigma: floor of the spread in r and g (a uniformly lit face has almost none) [-].
        core_sigmas: face samples farther than this many robust standard deviations from the
            median (in r, g or luma) are not skin (eyes, brows, lips, hair, beard, glasses) [-].
        dark_fraction: skin is at least this fraction of the face's darker skin luma (its 5th
            percentile) [-].
        min_luma: absolute floor of skin luma, below which chromaticity is noise [code value].
        min_samples: fewer face skin samples than this give no model [-].
        learn_rate: weight of a new face measurement in the slow update [-].
        min_ratio: with a background histogram, a colour is skin only when the face gives it at
            least this times the background's mass [-].
    """

    sigmas: float = 3.0
    inflate: float = 1.5
    min_sigma: float = 0.008
    core_sigmas: float = 2.5
    dark_fraction: float = 0.35
    min_luma: int = 25
    min_samples: int = 60
    learn_rate: float = 0.1
    min_ratio: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ConfigError(f"skin_model.{f.name} must be a number >= 0, got {value!r}")
        if self.sigmas <= 0 or self.inflate <= 0 or self.core_sigmas <= 0:
            raise ConfigError(
                "skin_model.sigmas, inflate and core_sigmas must be > 0, got "
                f"{self.sigmas}, {self.inflate}, {self.core_sigmas}"
            )
        if not 0 < self.learn_rate <= 1:
            raise ConfigError(f"skin_model.learn_rate must be in (0, 1], got {self.learn_rate}")
        if self.dark_fraction > 1:
            raise ConfigError(f"skin_model.dark_fraction must be in [0, 1], got {self.dark_fraction}")


@dataclass(frozen=True)
class SkinStats:
    """The colour statistics of a face's skin.

    Attributes:
        mean_rg: mean chromaticity (r, g) [-].
        cov_rg: (2, 2) covariance of (r, g) [-].
        luma_p5: 5th percentile of the skin's luma [code value].
        luma_median: median luma [code value].
        samples: number of skin samples [-].
    """

    mean_rg: tuple[float, float]
    cov_rg: tuple[tuple[float, float], tuple[float, float]]
    luma_p5: float
    luma_median: float
    samples: int

    def blend(self, new: SkinStats, rate: float) -> SkinStats:
        """The slow update: ``(1 - rate) * self + rate * new``."""
        a, b = 1.0 - rate, rate
        mean = np.add(np.multiply(a, self.mean_rg), np.multiply(b, new.mean_rg))
        cov = a * np.asarray(self.cov_rg) + b * np.asarray(new.cov_rg)
        return SkinStats(
            (float(mean[0]), float(mean[1])),
            _cov_tuple(cov),
            a * self.luma_p5 + b * new.luma_p5,
            a * self.luma_median + b * new.luma_median,
            new.samples,
        )


def _cov_tuple(cov: npt.NDArray[np.float64]) -> tuple[tuple[float, float], tuple[float, float]]:
    return ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1])))


def _chromaticity(bgr: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], ...]:
    """(r, g, luma) of (n, 3) BGR values."""
    b, g, r = bgr[:, 0], bgr[:, 1], bgr[:, 2]
    total = np.maximum(b + g + r, 1.0)
    luma = 0.114 * b + 0.587 * g + 0.299 * r
    return r / total, g / total, luma


def face_skin_samples(
    frame_bgr: npt.NDArray[np.uint8], face_box: Box, config: SkinModelConfig
) -> npt.NDArray[np.float64]:
    """The skin pixels of a detected face, as (n, 3) BGR values (eyes, lips, hair... left out).

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame.
        face_box: the detector's face box [px].
        config: gives the robust core's width and the luma floor.
    """
    height, width = frame_bgr.shape[:2]
    fx0, fx1, fy0, fy1 = FACE_INNER
    inner = Box(
        int(face_box.x0 + fx0 * face_box.width),
        int(face_box.y0 + fy0 * face_box.height),
        int(face_box.x0 + fx1 * face_box.width),
        int(face_box.y0 + fy1 * face_box.height),
    ).clipped(width, height)
    if inner.is_empty:
        return np.zeros((0, 3))
    step = max(1, int(np.sqrt(inner.area / 4000.0)))  # at most ~4000 samples
    patch = frame_bgr[inner.y0 : inner.y1 : step, inner.x0 : inner.x1 : step].reshape(-1, 3)
    values = patch.astype(np.float64)
    r, g, luma = _chromaticity(values)
    keep = luma >= config.min_luma
    for channel in (r, g, luma):
        med = np.median(channel[keep]) if keep.any() else 0.0
        spread = _MAD_TO_SIGMA * np.median(np.abs(channel[keep] - med)) if keep.any() else 0.0
        spread = max(float(spread), 1e-6)
        keep &= np.abs(channel - med) <= config.core_sigmas * spread
    return values[keep]


def skin_stats(samples_bgr: npt.ArrayLike) -> SkinStats:
    """Chromaticity mean and covariance and luma percentiles of (n, 3) BGR skin samples."""
    values = np.asarray(samples_bgr, np.float64).reshape(-1, 3)
    r, g, luma = _chromaticity(values)
    rg = np.column_stack((r, g))
    mean = rg.mean(axis=0)
    cov = np.cov(rg, rowvar=False) if len(rg) > 2 else np.zeros((2, 2))
    return SkinStats(
        (float(mean[0]), float(mean[1])),
        _cov_tuple(np.atleast_2d(cov)),
        float(np.percentile(luma, 5)),
        float(np.median(luma)),
        len(values),
    )


FINE_BINS = 256
"""Bins per axis of the chromaticity table the lookup table is built from (1/256 in r and g) [-]."""


@functools.lru_cache(maxsize=1)
def _bin_colours() -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]:
    """Per 64^3 BGR bin (flattened in (B, G, R) order): its fine chromaticity bin and its luma.

    Returns the flat index of the bin centre's chromaticity in the ``FINE_BINS`` x ``FINE_BINS``
    table, and the centre's luma [code value].
    """
    centre = np.arange(_BINS, dtype=np.float64) * _STEP + (_STEP - 1) / 2.0
    b, g, r = np.meshgrid(centre, centre, centre, indexing="ij")
    r_, g_, luma = _chromaticity(np.column_stack((b.ravel(), g.ravel(), r.ravel())))
    ri = np.minimum((r_ * FINE_BINS).astype(np.intp), FINE_BINS - 1)
    gi = np.minimum((g_ * FINE_BINS).astype(np.intp), FINE_BINS - 1)
    return ri * FINE_BINS + gi, luma


@functools.lru_cache(maxsize=1)
def _fine_centres() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(r, g) at the centres of the ``FINE_BINS`` x ``FINE_BINS`` chromaticity table, flattened."""
    centre = (np.arange(FINE_BINS, dtype=np.float64) + 0.5) / FINE_BINS
    r, g = np.meshgrid(centre, centre, indexing="ij")
    return r.ravel(), g.ravel()


def _rg_bins(r: npt.NDArray[np.float64], g: npt.NDArray[np.float64]) -> npt.NDArray[np.intp]:
    """Flat index of each (r, g) in the ``RG_BINS`` x ``RG_BINS`` chromaticity histogram."""
    ri = np.minimum((r * RG_BINS).astype(np.intp), RG_BINS - 1)
    gi = np.minimum((g * RG_BINS).astype(np.intp), RG_BINS - 1)
    return ri * RG_BINS + gi


def background_histogram(samples_bgr: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(RG_BINS^2,) chromaticity mass of background pixels, smoothed over neighbouring bins [-].

    Args:
        samples_bgr: (n, 3) BGR values of pixels that are not the person's skin (the frame outside
            the face and hands).
    """
    values = np.asarray(samples_bgr, np.float64).reshape(-1, 3)
    r, g, luma = _chromaticity(values)
    keep = luma >= 1.0
    counts = np.bincount(_rg_bins(r[keep], g[keep]), minlength=RG_BINS * RG_BINS).astype(np.float64)
    grid = counts.reshape(RG_BINS, RG_BINS)
    smooth = np.zeros_like(grid)
    for dr in (-1, 0, 1):  # 3 x 3 box: a colour next to a wall's colour is the wall's too
        for dg in (-1, 0, 1):
            smooth += np.roll(np.roll(grid, dr, axis=0), dg, axis=1)
    total = max(float(counts.sum()), 1.0)
    return (smooth / (9.0 * total)).ravel()


class LearnedSkin:
    """A skin classifier learned from one person's face (the ``adaptive`` skin mode).

    A pixel is skin when its chromaticity is within ``sigmas`` of the face's (and its luma above the
    floor) and, when a background histogram is known, when the face's colour distribution gives its
    chromaticity bin at least ``min_ratio`` times the mass the background gives it: the Bayes rule
    with equal priors, so a wall, a shirt or a desk that is close to the face's colour but more
    typical of the background stays out.

    It classifies like :class:`tracking.skin.SkinConfig` (``mask``, ``open_px``, ``close_px``), so
    blob recognition and region growing use either.

    Args:
        stats: the face's skin statistics.
        config: the model's width.
        background: the background's chromaticity mass (:func:`background_histogram`), or None.
        open_px: opening kernel on the sub-sampled mask [small px].
        close_px: closing kernel on the sub-sampled mask [small px].
    """

    def __init__(
        self,
        stats: SkinStats,
        config: SkinModelConfig,
        *,
        background: npt.NDArray[np.float64] | None = None,
        open_px: int = 2,
        close_px: int = 3,
    ) -> None:
        self.stats = stats
        self.config = config
        self.background = background
        self.open_px = open_px
        self.close_px = close_px
        self._lut = self._table()

    def _table(self) -> npt.NDArray[np.uint8]:
        """The lookup table: (64^3,) uint8, 255 where the bin (B >> 2, G >> 2, R >> 2) is skin.

        The skin test depends on chromaticity and luma only: it is evaluated on a fine (r, g) table,
        and each BGR bin takes its centre's entry (and its luma test).
        """
        c, s = self.config, self.stats
        cov = np.asarray(s.cov_rg) * c.inflate**2 + np.eye(2) * c.min_sigma**2
        inv = np.linalg.inv(cov)
        r, g = _fine_centres()
        dr, dg = r - s.mean_rg[0], g - s.mean_rg[1]
        d2 = inv[0, 0] * dr * dr + 2.0 * inv[0, 1] * dr * dg + inv[1, 1] * dg * dg
        skin = d2 <= c.sigmas**2
        if self.background is not None:
            # the face Gaussian's mass in a background bin: density times the bin's area
            density = np.exp(-0.5 * d2) / (2.0 * np.pi * np.sqrt(np.linalg.det(cov)))
            skin_mass = density / (RG_BINS * RG_BINS)
            skin &= skin_mass >= c.min_ratio * self.background[_rg_bins(r, g)]
        index, luma = _bin_colours()
        floor = max(float(c.min_luma), c.dark_fraction * s.luma_p5)
        return np.where(skin[index] & (luma >= floor), 255, 0).astype(np.uint8)

    def updated(
        self, stats: SkinStats | None = None, background: npt.NDArray[np.float64] | None = None
    ) -> LearnedSkin:
        """A new model moved towards new face statistics and background by the learning rate."""
        rate = self.config.learn_rate
        new_stats = self.stats if stats is None else self.stats.blend(stats, rate)
        new_bg = self.background
        if background is not None:
            new_bg = background if new_bg is None else (1.0 - rate) * new_bg + rate * background
        return LearnedSkin(
            new_stats, self.config, background=new_bg, open_px=self.open_px, close_px=self.close_px
        )

    def mask(self, image_bgr: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """(h, w) uint8 mask of a BGR image (or a view into one), 255 = skin."""
        q = (np.asarray(image_bgr) >> _SHIFT).astype(np.uint32)
        index = (q[..., 0] << (2 * _BITS)) | (q[..., 1] << _BITS) | q[..., 2]
        return np.asarray(self._lut.take(index), np.uint8)
