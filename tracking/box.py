"""Axis-aligned bounding boxes in full-resolution image pixels."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EMPTY_BOX", "Box"]


@dataclass(frozen=True)
class Box:
    """A half-open pixel rectangle ``[x0, x1) x [y0, y1)`` in full-resolution image coordinates.

    x grows to the right and y downwards; pixel (row i, column j) has its centre at (j, i) and
    belongs to the box when ``x0 <= j < x1`` and ``y0 <= i < y1`` [px]. An empty box
    (``x1 <= x0`` or ``y1 <= y0``) stands for "no box"; ``EMPTY_BOX`` is the canonical one.

    Attributes:
        x0: left edge [px].
        y0: top edge [px].
        x1: right edge, exclusive [px].
        y1: bottom edge, exclusive [px].
    """

    x0: int
    y0: int
    x1: int
    y1: int

    @classmethod
    def from_center(cls, cx: float, cy: float, width: float, height: float) -> Box:
        """A box of the given size [px] centred on (cx, cy) [px], rounded to whole pixels."""
        # float() first: rounding a numpy scalar costs several times more than a Python float
        cx, cy, width, height = float(cx), float(cy), float(width), float(height)
        x0 = round(cx - width / 2.0)
        y0 = round(cy - height / 2.0)
        return cls(x0, y0, x0 + max(round(width), 0), y0 + max(round(height), 0))

    @property
    def width(self) -> int:
        """Width [px], 0 when empty."""
        return max(self.x1 - self.x0, 0)

    @property
    def height(self) -> int:
        """Height [px], 0 when empty."""
        return max(self.y1 - self.y0, 0)

    @property
    def area(self) -> int:
        """Area [px^2]."""
        return self.width * self.height

    @property
    def is_empty(self) -> bool:
        """True when the box holds no pixel."""
        return self.x1 <= self.x0 or self.y1 <= self.y0

    @property
    def center(self) -> tuple[float, float]:
        """Centre (x, y) [px]."""
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)

    def as_tuple(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) [px]."""
        return (self.x0, self.y0, self.x1, self.y1)

    def intersection(self, other: Box) -> Box:
        """The overlap of two boxes (possibly empty)."""
        x0, y0 = max(self.x0, other.x0), max(self.y0, other.y0)
        x1, y1 = min(self.x1, other.x1), min(self.y1, other.y1)
        return Box(x0, y0, x1, y1) if x0 < x1 and y0 < y1 else EMPTY_BOX

    def union(self, other: Box) -> Box:
        """The smallest box holding both (an empty box is ignored)."""
        if self.is_empty:
            return other
        if other.is_empty:
            return self
        return Box(
            min(self.x0, other.x0),
            min(self.y0, other.y0),
            max(self.x1, other.x1),
            max(self.y1, other.y1),
        )

    def overlaps(self, other: Box) -> bool:
        """True when the two boxes share at least one pixel."""
        if max(self.x0, other.x0) >= min(self.x1, other.x1):  # as intersection(), without the Box
            return False
        return max(self.y0, other.y0) < min(self.y1, other.y1)

    def expanded(self, dx: float, dy: float | None = None) -> Box:
        """The box grown by ``dx`` [px] left and right and ``dy`` [px] up and down (default dx)."""
        dx = float(dx)  # a Python float rounds several times faster than a numpy scalar
        dy = dx if dy is None else float(dy)
        return Box(round(self.x0 - dx), round(self.y0 - dy), round(self.x1 + dx), round(self.y1 + dy))

    def scaled(self, factor: float) -> Box:
        """The box grown (factor > 1) or shrunk about its centre."""
        cx, cy = self.center
        return Box.from_center(cx, cy, self.width * factor, self.height * factor)

    def shifted(self, dx: float, dy: float) -> Box:
        """The box moved by (dx, dy) [px]."""
        dx, dy = float(dx), float(dy)  # a Python float rounds several times faster than a numpy scalar
        return Box(round(self.x0 + dx), round(self.y0 + dy), round(self.x1 + dx), round(self.y1 + dy))

    def clipped(self, width: int, height: int) -> Box:
        """The part of the box inside an image of the given size [px] (possibly empty)."""
        return self.intersection(Box(0, 0, width, height))

    def contains(self, x: float, y: float) -> bool:
        """True when the point (x, y) [px] lies inside the box."""
        return self.x0 <= x < self.x1 and self.y0 <= y < self.y1

    def distance_to(self, x: float, y: float) -> float:
        """Euclidean distance from the point (x, y) [px] to the box, 0 inside [px]."""
        dx = max(self.x0 - x, 0.0, x - self.x1)
        dy = max(self.y0 - y, 0.0, y - self.y1)
        return float((dx * dx + dy * dy) ** 0.5)


EMPTY_BOX = Box(0, 0, 0, 0)
"""The canonical empty box: "no box"."""
