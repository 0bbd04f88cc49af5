"""Flat synthetic scenes with ground truth: skin-coloured ellipses on a cloth-coloured background.

For tests and demos of the tracker without any renderer (no MuJoCo): a textured head ellipse, two
hand ellipses, optionally bare forearms, drawn with OpenCV on a noisy cloth background. The head's
texture can be shifted relative to its outline, which is what a head turn does to the facial
features (paper, section 5), or compressed vertically, which is what a nod does to them seen from a
camera above the head, while a translation moves outline and texture together.

The texture spots are darker but still skin-coloured, so shifting them changes neither the skin mask
nor the mean of the face pixels, only the features.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

__all__ = ["CLOTH_BGR", "SKIN_BGR", "HeadSpec", "LimbSpec", "render_scene"]

SKIN_BGR = (140, 160, 205)
"""A light skin tone: Y 171, Cr 152, Cb 110 (inside the default skin cloud)."""

SKIN_DARK_BGR = (95, 115, 160)
"""A darker skin tone for facial texture: Y 126, Cr 152, Cb 110 (still skin)."""

CLOTH_BGR = (120, 90, 70)
"""A blue-grey cloth: Y 87, Cr 116, Cb 146 (outside the skin cloud)."""


@dataclass(frozen=True)
class HeadSpec:
    """A head: a textured skin ellipse.

    Attributes:
        center: centre of the outline (x, y) [px].
        axes: half-axes (a, b) [px].
        texture_shift: shift of the texture relative to the outline (dx, dy) [px].
        texture_scale_y: vertical scale of the texture about the outline's centre [-] (below 1:
            the face foreshortened, as when it tilts away from a camera above it).
        seed: seed of the texture pattern.
    """

    center: tuple[float, float]
    axes: tuple[float, float] = (40.0, 52.0)
    texture_shift: tuple[float, float] = (0.0, 0.0)
    texture_scale_y: float = 1.0
    seed: int = 7


@dataclass(frozen=True)
class LimbSpec:
    """A hand, optionally at the end of a bare forearm and upper arm.

    Attributes:
        center: centre of the hand ellipse (x, y) [px] (the ground-truth hand point).
        axes: half-axes of the hand (a, b) [px].
        elbow: elbow point (x, y) [px] for a bare forearm, or None for a sleeve.
        shoulder: shoulder point (x, y) [px] for a bare upper arm too, or None.
        forearm_width: width of the forearm and upper arm [px].
        angle_deg: rotation of the hand ellipse's first axis from image x, clockwise on screen [deg].
    """

    center: tuple[float, float]
    axes: tuple[float, float] = (18.0, 22.0)
    elbow: tuple[float, float] | None = None
    shoulder: tuple[float, float] | None = None
    forearm_width: float = 22.0
    angle_deg: float = 0.0


def _texture(seed: int, axes: tuple[float, float]) -> list[tuple[int, int, int]]:
    rng = np.random.default_rng(seed)
    a, b = axes
    spots = [
        (int(-0.38 * a), int(-0.2 * b), int(0.16 * a)),
        (int(0.38 * a), int(-0.2 * b), int(0.16 * a)),
        (0, int(0.45 * b), int(0.2 * a)),
    ]
    for _ in range(28):
        r = math.sqrt(rng.uniform(0.0, 0.75))
        t = rng.uniform(0.0, 2.0 * math.pi)
        spots.append((int(r * a * math.cos(t)), int(r * b * math.sin(t)), int(rng.integers(2, 5))))
    return spots


def render_scene(
    size: tuple[int, int] = (640, 480),
    *,
    head: HeadSpec | None = None,
    right: LimbSpec | None = None,
    left: LimbSpec | None = None,
    noise: float = 6.0,
    seed: int = 0,
) -> npt.NDArray[np.uint8]:
    """Draw one frame.

    Args:
        size: (width, height) [px].
        head: the head, or None.
        right: the person's right hand (normally on the image's left), or None.
        left: the person's left hand, or None.
        noise: standard deviation of the background noise [grey levels].
        seed: seed of the background noise.

    Returns:
        (height, width, 3) uint8 BGR image.
    """
    width, height = size
    rng = np.random.default_rng(seed)
    image = np.empty((height, width, 3), np.uint8)
    image[:] = CLOTH_BGR
    if noise > 0:
        grain = rng.normal(0.0, noise, (height, width, 1))
        image = np.clip(image + grain, 0, 255).astype(np.uint8)
    shift = 4
    scale = 1 << shift

    def fixed(p: tuple[float, float]) -> tuple[int, int]:
        return (int(round(p[0] * scale)), int(round(p[1] * scale)))

    for limb in (right, left):
        if limb is None:
            continue
        if limb.elbow is not None:
            thickness = max(int(round(limb.forearm_width)), 1)
            a = (int(round(limb.elbow[0])), int(round(limb.elbow[1])))
            b = (int(round(limb.center[0])), int(round(limb.center[1])))
            cv2.line(image, a, b, SKIN_BGR, thickness, cv2.LINE_AA)
            if limb.shoulder is not None:
                c = (int(round(limb.shoulder[0])), int(round(limb.shoulder[1])))
                cv2.line(image, c, a, SKIN_BGR, thickness, cv2.LINE_AA)
        axes = (int(round(limb.axes[0] * scale)), int(round(limb.axes[1] * scale)))
        cv2.ellipse(image, fixed(limb.center), axes, limb.angle_deg, 0, 360, SKIN_BGR, -1, cv2.LINE_AA, shift)
    if head is not None:
        cx, cy = head.center
        axes = (int(round(head.axes[0] * scale)), int(round(head.axes[1] * scale)))
        cv2.ellipse(image, fixed(head.center), axes, 0, 0, 360, SKIN_BGR, -1, cv2.LINE_AA, shift)
        outline = np.zeros((height, width), np.uint8)
        cv2.ellipse(outline, fixed(head.center), axes, 0, 0, 360, 255, -1, cv2.LINE_8, shift)
        spots = np.zeros_like(outline)
        dx, dy = head.texture_shift
        for ox, oy, r in _texture(head.seed, head.axes):
            centre = fixed((cx + ox + dx, cy + oy * head.texture_scale_y + dy))
            cv2.circle(spots, centre, int(r * scale), 255, -1, cv2.LINE_8, shift)
        sel = (spots > 0) & (outline > 0)
        image[sel] = SKIN_DARK_BGR
    return image
