"""Which blob of this frame belongs to which hand: a joint choice for both hands.

Each active hand has a search box (its region box moved by its velocity and grown). The blobs that
touch it are its candidates, with a cost: the distance from the predicted hand point to the blob's
box, plus a tenth of the distance to the blob's centroid, in head widths. Both hands are assigned
together, trying every pair of options (a candidate or nothing): a hand without a blob costs
``MISS_COST``, two hands on the same blob cost ``SHARE_COST`` more, so two separate blobs are always
preferred to one shared blob and the assignment with the smallest total cost wins. Identity therefore
follows the predictions, never the image side, and crossing or touching hands keep their labels.

The head's own blob is never a hand's candidate. A hand left without a blob whose predicted box
touches the head box is in contact with the face (the paper's hand-touching-face case).
"""

from __future__ import annotations

import enum
import itertools
from dataclasses import dataclass

from tracking.blobs import Blob, BlobMap
from tracking.box import Box

__all__ = ["HandMatch", "MatchKind", "match_hands"]

MISS_COST = 1.5
"""Cost of a hand without a blob [head widths]."""

SHARE_COST = 0.5
"""Extra cost of two hands on one blob [head widths]."""


class MatchKind(enum.Enum):
    """How a hand relates to this frame's blobs."""

    OWN = "own"
    """A blob of its own."""
    SHARED = "shared"
    """One blob with the other hand (hands touching or crossing)."""
    ON_FACE = "on_face"
    """Merged with the head's blob (hand touching the face)."""
    NONE = "none"
    """No blob: not seen."""


@dataclass(frozen=True)
class HandMatch:
    """One hand's association result.

    Attributes:
        kind: see :class:`MatchKind`.
        blob: the matched blob for OWN and SHARED, else None.
    """

    kind: MatchKind
    blob: Blob | None = None


@dataclass(frozen=True)
class HandPrediction:
    """What the association needs to know of a hand.

    Attributes:
        point: predicted hand point (x, y) [px].
        box: predicted hand box [px].
        search: search box [px].
    """

    point: tuple[float, float]
    box: Box
    search: Box


def match_hands(
    blob_map: BlobMap,
    predictions: dict[str, HandPrediction],
    head_label: int,
    head_box: Box,
    head_width: float,
) -> dict[str, HandMatch]:
    """Assign blobs to the active hands.

    Args:
        blob_map: this frame's blobs.
        predictions: the active hands by side (``"right"``, ``"left"``).
        head_label: label of the head's blob (0 when none).
        head_box: the head box of this frame [px].
        head_width: width of the head box, the unit of the costs [px].

    Returns:
        A :class:`HandMatch` per side in ``predictions``.
    """
    scale = max(head_width, 1.0)
    options: dict[str, list[tuple[float, Blob | None]]] = {}
    for side, pred in predictions.items():
        opts: list[tuple[float, Blob | None]] = [(MISS_COST, None)]
        px, py = pred.point
        for blob in blob_map.blobs:
            if blob.label == head_label or not blob.box.overlaps(pred.search):
                continue
            cx, cy = blob.centroid
            cost = (blob.box.distance_to(px, py) + 0.1 * ((cx - px) ** 2 + (cy - py) ** 2) ** 0.5) / scale
            opts.append((cost, blob))
        options[side] = opts
    sides = list(options)
    best_cost = float("inf")
    best_choice: tuple[Blob | None, ...] = tuple(None for _ in sides)
    for combo in itertools.product(*(options[s] for s in sides)):
        cost = sum(c for c, _ in combo)
        blobs = [b for _, b in combo if b is not None]
        if len(blobs) == 2 and blobs[0].label == blobs[1].label:
            cost += SHARE_COST
        if cost < best_cost:
            best_cost, best_choice = cost, tuple(b for _, b in combo)
    result: dict[str, HandMatch] = {}
    for side, choice in zip(sides, best_choice, strict=True):
        others = [b for s, b in zip(sides, best_choice, strict=True) if s != side and b is not None]
        if choice is not None:
            shared = any(o.label == choice.label for o in others)
            result[side] = HandMatch(MatchKind.SHARED if shared else MatchKind.OWN, choice)
        elif head_label and predictions[side].box.overlaps(head_box):
            result[side] = HandMatch(MatchKind.ON_FACE)
        else:
            result[side] = HandMatch(MatchKind.NONE)
    return result
