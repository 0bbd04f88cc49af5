"""One frame of MPEG-4 FBA parameters as the network codec sees it, and packet errors.

:class:`FbaFrame` holds the BAP and/or FAP values and masks of one frame (plus FAP 1 and 2);
:func:`frames_from_animations` and :func:`animations_from_frames` convert between frames and
:class:`~retarget.fba.io.FbaAnimation` s. :class:`PacketError` is what every codec check raises.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from retarget.exceptions import RetargetError
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import NUM_BAPS, NUM_FAPS

SEQ_MODULO = 1 << 32

#: Every reason a :class:`PacketError` can carry.
REASONS = (
    "oversized",
    "truncated",
    "bad_crc",
    "bad_magic",
    "bad_version",
    "bad_flags",
    "bad_field",
    "bad_code",
    "missing_reference",
)


class PacketError(RetargetError):
    """A packet is malformed, or cannot be decoded.

    Args:
        reason: one of :data:`REASONS`.
        detail: what was wrong, expected and found.
    """

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"FBA packet rejected ({reason}): {detail}")


class MissingReferenceError(PacketError):
    """A predictive frame arrived whose reference frame was not decoded (lost or not yet seen)."""

    def __init__(self, detail: str) -> None:
        super().__init__("missing_reference", detail)


@dataclass(frozen=True, eq=False)
class FbaFrame:
    """One frame of BAP and/or FAP values, as given to the encoder or returned by the decoder.

    Attributes:
        bap_values: (296,) BAP values [1e-5 rad, translation units], 0 where not masked; ``None``
            when the frame carries no BAPs.
        bap_mask: (296,) True where the BAP is transmitted (``None`` with ``bap_values``).
        fap_values: (68,) FAP values [FAPU, AU], 0 where not masked; ``None`` without FAPs.
        fap_mask: (68,) True where the FAP is transmitted.
        viseme: (4,) FAP 1 select1, select2, blend, def (zeros when FAP 1 is not masked).
        expression: (6,) FAP 2 select1, intensity1, select2, intensity2, init_face, def.
        timestamp_ms: presentation time [ms] (u32, wraps).
        seq: sequence number (set by the encoder / from the packet).
        stream_id: the encoder's stream id (set by the encoder / from the packet).
        intra: True for an intra (absolute) frame.
    """

    bap_values: npt.NDArray[np.int64] | None = None
    bap_mask: npt.NDArray[np.bool_] | None = None
    fap_values: npt.NDArray[np.int64] | None = None
    fap_mask: npt.NDArray[np.bool_] | None = None
    viseme: npt.NDArray[np.int64] | None = None
    expression: npt.NDArray[np.int64] | None = None
    timestamp_ms: int = 0
    seq: int = 0
    stream_id: int = 0
    intra: bool = False

    def __post_init__(self) -> None:
        for kind, n in (("bap", NUM_BAPS), ("fap", NUM_FAPS)):
            values, mask = getattr(self, f"{kind}_values"), getattr(self, f"{kind}_mask")
            if values is None and mask is None:
                continue
            if values is None or mask is None:
                raise PacketError("bad_field", f"FbaFrame needs both {kind}_values and {kind}_mask")
            v = np.array(values).astype(np.int64)
            m = np.array(mask, dtype=bool)
            if v.shape != (n,) or m.shape != (n,):
                raise PacketError(
                    "bad_field",
                    f"{kind}_values and {kind}_mask must have shape ({n},), got {v.shape}, {m.shape}",
                )
            v = np.where(m, v, 0)
            v.setflags(write=False)
            m.setflags(write=False)
            object.__setattr__(self, f"{kind}_values", v)
            object.__setattr__(self, f"{kind}_mask", m)
        for name, width in (("viseme", 4), ("expression", 6)):
            given = getattr(self, name)
            if self.fap_values is None:
                object.__setattr__(self, name, None)
                continue
            array = np.zeros(width, np.int64) if given is None else np.array(given).astype(np.int64)
            if array.shape != (width,):
                raise PacketError(
                    "bad_field", f"FbaFrame.{name} must have shape ({width},), got {array.shape}"
                )
            array.setflags(write=False)
            object.__setattr__(self, name, array)


def frames_from_animations(
    bap: FbaAnimation | None = None, fap: FbaAnimation | None = None
) -> Iterator[FbaFrame]:
    """Yield one :class:`FbaFrame` per frame of a BAP and/or FAP animation.

    With both, the longer sets the frame count and the shorter stops contributing after its end.
    Timestamps follow the first animation's fps [ms].
    """
    anims = [a for a in (bap, fap) if a is not None]
    if not anims:
        raise PacketError("bad_field", "frames_from_animations needs a BAP or a FAP animation")
    fps = anims[0].fps
    for k in range(max(a.n_frames for a in anims)):
        fields: dict[str, object] = {"timestamp_ms": round(k * 1000.0 / fps) % SEQ_MODULO}
        if bap is not None and k < bap.n_frames:
            fields.update(bap_values=bap.values[k], bap_mask=bap.mask[k])
        if fap is not None and k < fap.n_frames:
            fields.update(fap_values=fap.values[k], fap_mask=fap.mask[k])
            fields.update(viseme=fap.viseme[k], expression=fap.expression[k])  # type: ignore[index]
        yield FbaFrame(**fields)  # type: ignore[arg-type]


def animations_from_frames(
    frames: list[FbaFrame], *, fps: float, name: str = "retarget"
) -> tuple[FbaAnimation | None, FbaAnimation | None]:
    """Build the BAP and FAP animations (``None`` where no frame carried that kind) from frames."""
    out: list[FbaAnimation | None] = []
    for kind, n, version in (("bap", NUM_BAPS, "3.2"), ("fap", NUM_FAPS, "2.1")):
        rows = [f for f in frames if getattr(f, f"{kind}_values") is not None]
        if not rows:
            out.append(None)
            continue
        viseme = expression = None
        if kind == "fap":
            viseme = np.stack([np.asarray(f.viseme) for f in rows])
            expression = np.stack([np.asarray(f.expression) for f in rows])
        out.append(
            FbaAnimation(
                kind=kind,
                version=version,
                name=name,
                fps=fps,
                values=np.stack([getattr(f, f"{kind}_values") for f in rows]).reshape(-1, n),
                mask=np.stack([getattr(f, f"{kind}_mask") for f in rows]).reshape(-1, n),
                viseme=viseme,
                expression=expression,
            )
        )
    return out[0], out[1]
