"""An MPEG-4 BAP or FAP animation in memory, and the reader that tells the two apart.

The format-specific readers and writers are :mod:`retarget.fba.bap_io` (``read_bap``,
``write_bap``) and :mod:`retarget.fba.fap_io` (``read_fap``, ``write_fap``); all of them are
re-exported by :mod:`retarget.fba`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.exceptions import FbaError, FbaFormatError
from retarget.fba import _text
from retarget.fba.tables import NUM_BAPS, NUM_FAPS

BAP_UNIT_STANDARD = "1e-5 rad"
"""``source_unit`` of a standard BAP file: rotations in 1e-5 rad."""
BAP_UNIT_VRENG_DEGREES = "deg*555.6"
"""``source_unit`` of VREng's "3.2" files: rotation value = degrees * 1e5/180 (~555.6)."""
FAP_UNIT = "FAPU/AU"
"""``source_unit`` of a FAP file: displacements in FAPU, angles in AU (1e-5 rad)."""
VRENG_DEGREE_SCALE = math.pi
"""1e-5 rad per VREng degree unit: (1/555.6 deg) * (pi/180 rad/deg) / 1e-5 rad = pi."""

_KINDS = {"bap": NUM_BAPS, "fap": NUM_FAPS}


def _frozen_int_array(name: str, given: npt.ArrayLike, ndim: int) -> npt.NDArray[np.int64]:
    array = np.array(given)
    if array.ndim != ndim:
        raise FbaError(f"FbaAnimation.{name} must be {ndim}-D, got shape {array.shape}")
    if array.size and not np.issubdtype(array.dtype, np.integer):
        if not (np.issubdtype(array.dtype, np.floating) and np.array_equal(array, np.rint(array))):
            raise FbaError(
                f"FbaAnimation.{name} must hold integers (parameter units), got dtype "
                f"{array.dtype}; round the values first, e.g. np.rint(angle_rad * 1e5)"
            )
    array = array.astype(np.int64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class FbaAnimation:
    """A BAP or FAP animation: per frame a mask and one integer value per parameter.

    Parameters are indexed by id - 1 and the arrays always hold every parameter (296 columns for
    BAP, 68 for FAP) whatever mask length the file used. The arrays are read-only copies.

    Attributes:
        kind: ``"bap"`` or ``"fap"``.
        version: the format version, e.g. ``"3.2"`` (BAP) or ``"2.1"`` (FAP).
        name: the header's sequence name (may be a path or contain spaces).
        fps: frame rate [frames/s].
        values: (n_frames, n_params) parameter values: BAP rotations [1e-5 rad] (also for
            files stored in VREng degrees: those are converted on reading), BAP translations in
            the file's own length unit, FAPs [FAPU] or [AU = 1e-5 rad]. 0 where not masked.
            Columns 0 and 1 of a FAP animation hold only the raw single value of the Greta/Xface
            one-value FAP 1/FAP 2 form (see ``viseme``/``expression`` for the standard form).
        mask: (n_frames, n_params) True where the frame transmits the parameter.
        frame_numbers: (n_frames,) frame numbers as written in the file (0- or 1-based);
            default 0, 1, 2, ...
        comments: the ``#`` comment lines, without the ``#``.
        viseme: FAP only: (n_frames, 4) viseme_select1 (0-14), viseme_select2 (0-14),
            viseme_blend (0-63), viseme_def (0/1); zeros where FAP 1 is not masked.
        expression: FAP only: (n_frames, 6) expression_select1 (0-6), expression_intensity1
            (0-63), expression_select2, expression_intensity2, init_face (0/1),
            expression_def (0/1); zeros where FAP 2 is not masked.
        source_unit: the unit the file stored: :data:`BAP_UNIT_STANDARD`,
            :data:`BAP_UNIT_VRENG_DEGREES` (converted to 1e-5 rad on reading, see
            ``source_scale``) or :data:`FAP_UNIT`.
        file_mask_length: the mask length of the file read (186, 295, 296, 68, 69); ``None``
            for an animation built in memory.
        quirks: human-readable notes on the deviations from the standard the reader accepted.
    """

    kind: str
    version: str
    name: str
    fps: float
    values: npt.NDArray[np.int64]
    mask: npt.NDArray[np.bool_]
    frame_numbers: npt.NDArray[np.int64] | None = None
    comments: tuple[str, ...] = ()
    viseme: npt.NDArray[np.int64] | None = None
    expression: npt.NDArray[np.int64] | None = None
    source_unit: str = ""
    file_mask_length: int | None = None
    quirks: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise FbaError(f"FbaAnimation.kind must be 'bap' or 'fap', got {self.kind!r}")
        try:
            fps = float(self.fps)
        except (TypeError, ValueError):
            fps = math.nan
        if not (math.isfinite(fps) and fps > 0):
            raise FbaError(f"FbaAnimation.fps must be a positive frame rate [frames/s], got {self.fps!r}")
        n_params = _KINDS[self.kind]
        values = _frozen_int_array("values", self.values, 2)
        n_frames = values.shape[0]
        if values.shape[1] != n_params:
            raise FbaError(
                f"a {self.kind.upper()} animation has {n_params} parameter columns "
                f"(index = id - 1), got values of shape {values.shape}"
            )
        mask = np.array(self.mask, dtype=bool)
        if mask.shape != values.shape:
            raise FbaError(f"mask shape {mask.shape} must equal values shape {values.shape}")
        mask.setflags(write=False)
        if self.frame_numbers is None:
            frames = _frozen_int_array("frame_numbers", np.arange(n_frames), 1)
        else:
            frames = _frozen_int_array("frame_numbers", self.frame_numbers, 1)
        if frames.shape != (n_frames,):
            raise FbaError(f"frame_numbers must have {n_frames} entries, got {frames.shape}")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "frame_numbers", frames)
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "comments", tuple(self.comments))
        object.__setattr__(self, "quirks", tuple(self.quirks))
        if self.kind == "bap":
            self._post_init_bap()
        else:
            self._post_init_fap(n_frames)

    def _post_init_bap(self) -> None:
        if self.viseme is not None or self.expression is not None:
            raise FbaError("viseme and expression belong to FAP animations, not BAP")
        unit = self.source_unit or BAP_UNIT_STANDARD
        if unit not in (BAP_UNIT_STANDARD, BAP_UNIT_VRENG_DEGREES):
            raise FbaError(
                f"BAP source_unit must be {BAP_UNIT_STANDARD!r} or {BAP_UNIT_VRENG_DEGREES!r}, got {unit!r}"
            )
        object.__setattr__(self, "source_unit", unit)

    def _post_init_fap(self, n_frames: int) -> None:
        for name, width in (("viseme", 4), ("expression", 6)):
            given = getattr(self, name)
            array = _frozen_int_array(
                name, np.zeros((n_frames, width), np.int64) if given is None else given, 2
            )
            if array.shape != (n_frames, width):
                raise FbaError(f"FAP {name} must have shape ({n_frames}, {width}), got {array.shape}")
            object.__setattr__(self, name, array)
        if self.source_unit not in ("", FAP_UNIT):
            raise FbaError(f"FAP source_unit must be {FAP_UNIT!r}, got {self.source_unit!r}")
        object.__setattr__(self, "source_unit", FAP_UNIT)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.values.shape[0])

    @property
    def n_params(self) -> int:
        """Number of parameter columns (296 or 68)."""
        return int(self.values.shape[1])

    @property
    def duration_s(self) -> float:
        """Length of the animation, n_frames / fps [s]."""
        return self.n_frames / self.fps

    @property
    def source_scale(self) -> float:
        """Factor applied to the file's rotation values on reading (pi for VREng degrees)."""
        return VRENG_DEGREE_SCALE if self.source_unit == BAP_UNIT_VRENG_DEGREES else 1.0

    def animated_ids(self) -> tuple[int, ...]:
        """The 1-based ids masked in at least one frame, ascending."""
        return tuple(int(i) + 1 for i in np.flatnonzero(self.mask.any(axis=0)))

    def held_values(self) -> npt.NDArray[np.int64]:
        """(n_frames, n_params) values where an unmasked parameter keeps its last masked value.

        Before its first masked frame a parameter is 0 (the default pose / neutral face).
        """
        rows = np.arange(self.n_frames)[:, None]
        last = np.maximum.accumulate(np.where(self.mask, rows, -1), axis=0)
        held = np.take_along_axis(self.values, np.maximum(last, 0), axis=0)
        return np.where(last >= 0, held, 0).astype(np.int64)


def read_fba(path: str | Path, *, source_unit: str | None = None) -> FbaAnimation:
    """Read a ``.bap`` or ``.fap`` file, telling them apart by the header's version.

    BAP versions are 3.x and FAP versions 2.x; for any other version the file extension decides.

    Args:
        path: the file.
        source_unit: BAP only, see :func:`retarget.fba.bap_io.read_bap`.

    Raises:
        FbaFormatError: the file is broken or neither BAP nor FAP.
    """
    # The format modules build FbaAnimation objects, so they are imported here, not at the top.
    from retarget.fba.bap_io import parse_bap
    from retarget.fba.fap_io import parse_fap

    raw = _text.load(path)
    major = raw.header.version.split(".")[0]
    suffixes = [suffix.lower() for suffix in raw.path.suffixes]
    if major == "3" or (major != "2" and ".bap" in suffixes):
        return parse_bap(raw, source_unit=source_unit)
    if major == "2" or ".fap" in suffixes:
        if source_unit is not None:
            raise FbaError("source_unit applies to BAP files only; this is a FAP file")
        return parse_fap(raw)
    raise FbaFormatError(
        raw.path,
        raw.header.line,
        f"cannot tell BAP from FAP: version {raw.header.version!r} is neither 3.x (BAP) nor "
        "2.x (FAP) and the extension is neither .bap nor .fap",
    )
