"""Read and write MPEG-4 ``.bap`` text files (BAP versions 3.0, 3.1, 3.2).

Mask lengths read: 186 (3.0/3.1, and VREng's "3.2"), 296 (3.2) and 295 (Greta: BAPs 1-295).
VREng's sweep-file generator wrote the first two frames of 147 files in ``bap_2020/`` with 188
and 184 flags: a mask within 2 flags of 186 is accepted as a 186-flag mask (see
:func:`_bap_ids`). Any other length is an error.

VREng degrees: VREng's reader divides every "3.2" rotation by 555 (1e5/180) to get degrees,
and its "3.2" files store degrees * 555.6 instead of the standard 1e-5 rad. The reader
converts them (value * pi, rounded; translations 181-183 are left as they are) when it detects
them, and records it in ``FbaAnimation.source_unit``. Detection rule: **version "3.2" with a
186-flag mask**. A standard 3.2 file has 296 flags, so this never misreads one. VREng also wrote
296-flag "3.2" files in degrees (``comprendpas.v2020.bap``, ``asseoir.bap``: identical values to
the 186-flag degree files) and 296-flag ones in 1e-5 rad (``rightarm.bap.32``: 17453 per 10-degree
step), so a 296-flag file cannot be classified from its structure; it is read as standard unless
the caller passes ``source_unit=BAP_UNIT_VRENG_DEGREES``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.exceptions import FbaError, FbaFormatError
from retarget.fba import _text
from retarget.fba.frames_file import FbaTextWriter
from retarget.fba.io import (
    BAP_UNIT_STANDARD,
    BAP_UNIT_VRENG_DEGREES,
    VRENG_DEGREE_SCALE,
    FbaAnimation,
)
from retarget.fba.tables import BAPS, NUM_BAPS, NUM_BAPS_STANDARD

logger = logging.getLogger(__name__)

BAP_MASK_LENGTHS = (NUM_BAPS_STANDARD, NUM_BAPS - 1, NUM_BAPS)
"""Mask lengths read as they are: 186 (3.0/3.1), 295 (Greta), 296 (3.2)."""
VRENG_SWEEP_TOLERANCE = 2
"""Masks of 186 +- this many flags are read as 186-flag masks (VREng sweep files)."""
WRITE_VERSIONS = {"3.1": NUM_BAPS_STANDARD, "3.2": NUM_BAPS}
"""The versions :func:`write_bap` writes and their mask lengths."""

_ROTATION_COLUMNS = np.array([spec.is_rotation for spec in BAPS])


def _bap_ids(
    raw: _text.RawFile,
    line: _text.TextLine,
    flags: list[bool],
    previous_ids: np.ndarray | None,
    quirks: list[str],
) -> tuple[int, np.ndarray, int]:
    """The normalised mask length, the 1-based ids of the values, and how many to drop.

    A 187/188-flag mask is read as its first 186 flags; values of the extra flags (the last
    values of the line) are dropped. A 184/185-flag mask is padded to 186 at the end, or at the
    start when only that makes it equal to the previous frame's mask (32 of VREng's sweep files
    lost the 2 leading zeros, 115 the 2 trailing ones).
    """
    n_flags = len(flags)
    if n_flags in BAP_MASK_LENGTHS:
        return n_flags, np.flatnonzero(flags) + 1, 0
    deficit = NUM_BAPS_STANDARD - n_flags
    if abs(deficit) > VRENG_SWEEP_TOLERANCE:
        raise FbaFormatError(
            raw.path,
            line.number,
            f"mask has {n_flags} flags; a BAP mask has 186 (version 3.0/3.1), 296 (3.2) or 295 (Greta) flags",
        )
    note = f"mask lines of {n_flags} flags read as 186 (VREng sweep-file generator)"
    if note not in quirks:
        quirks.append(note)
    if deficit < 0:
        kept = np.flatnonzero(flags[:NUM_BAPS_STANDARD]) + 1
        return NUM_BAPS_STANDARD, kept, int(sum(flags[NUM_BAPS_STANDARD:]))
    ids_end = np.flatnonzero(flags) + 1
    ids_start = ids_end + deficit
    if (
        previous_ids is not None
        and np.array_equal(ids_start, previous_ids)
        and not np.array_equal(ids_end, previous_ids)
    ):
        return NUM_BAPS_STANDARD, ids_start, 0
    return NUM_BAPS_STANDARD, ids_end, 0


def _resolve_unit(raw: _text.RawFile, mask_length: int, source_unit: str | None) -> str:
    if source_unit is not None:
        if source_unit not in (BAP_UNIT_STANDARD, BAP_UNIT_VRENG_DEGREES):
            raise FbaError(
                f"source_unit must be None (detect), {BAP_UNIT_STANDARD!r} or "
                f"{BAP_UNIT_VRENG_DEGREES!r}, got {source_unit!r}"
            )
        return source_unit
    if raw.header.version == "3.2" and mask_length == NUM_BAPS_STANDARD:
        return BAP_UNIT_VRENG_DEGREES
    return BAP_UNIT_STANDARD


def parse_bap(raw: _text.RawFile, *, source_unit: str | None = None) -> FbaAnimation:
    """Interpret a loaded file as BAP (see :func:`read_bap`)."""
    _text.check_kind(raw, "BAP")
    quirks: list[str] = []
    rows_values, rows_mask, frame_numbers = [], [], []
    masks = _text.MaskLength(raw)
    previous_ids: np.ndarray | None = None
    for frame, mask_line, value_line in _text.frame_pairs(raw):
        flags = _text.parse_flags(raw, mask_line, frame)
        length, ids, n_dropped = _bap_ids(raw, mask_line, flags, previous_ids, quirks)
        masks.check(mask_line, length, len(flags))
        number, tokens = _text.parse_values(raw, value_line, quirks)
        if len(tokens) != sum(flags):
            raise _text.value_count_error(
                raw, mask_line, value_line, frame, f"{sum(flags)} values", len(tokens)
            )
        row_values = np.zeros(NUM_BAPS, np.int64)
        row_mask = np.zeros(NUM_BAPS, bool)
        row_values[ids - 1] = tokens[: len(tokens) - n_dropped]
        row_mask[ids - 1] = True
        rows_values.append(row_values)
        rows_mask.append(row_mask)
        frame_numbers.append(number)
        previous_ids = ids
    _text.check_frame_count(raw, len(frame_numbers), quirks)
    if frame_numbers and frame_numbers[0] != 0:
        quirks.append(f"frames numbered from {frame_numbers[0]}")
    mask_length = masks.length
    if mask_length == NUM_BAPS - 1:
        quirks.append("295-flag masks (Greta): BAP 296 never masked")
    values = np.array(rows_values, np.int64).reshape(-1, NUM_BAPS)
    mask = np.array(rows_mask, bool).reshape(-1, NUM_BAPS)
    unit = _resolve_unit(raw, mask_length or NUM_BAPS, source_unit)
    if unit == BAP_UNIT_VRENG_DEGREES:
        columns = _ROTATION_COLUMNS[None, :] & mask
        values = np.where(columns, np.rint(values * VRENG_DEGREE_SCALE), values).astype(np.int64)
        why = "requested by the caller" if source_unit else "version 3.2 with a 186-flag mask"
        logger.info("%s: VREng degree file (%s), rotations converted to 1e-5 rad", raw.path, why)
        quirks.append(
            f"VREng degree file ({why}): rotations stored as degrees*555.6, converted to 1e-5 rad (x pi)"
        )
    return FbaAnimation(
        kind="bap",
        version=raw.header.version,
        name=raw.header.name,
        fps=raw.header.fps,
        values=values,
        mask=mask,
        frame_numbers=np.array(frame_numbers, np.int64),
        comments=raw.comments,
        source_unit=unit,
        file_mask_length=mask_length,
        quirks=tuple(quirks),
    )


def read_bap(path: str | Path, *, source_unit: str | None = None) -> FbaAnimation:
    """Read a ``.bap`` file (BAP 3.0, 3.1 or 3.2; 186, 295 or 296 flags).

    Args:
        path: the file.
        source_unit: ``None`` detects VREng degree files (version 3.2 with 186 flags);
            :data:`~retarget.fba.io.BAP_UNIT_VRENG_DEGREES` forces the degree conversion (for
            VREng's 296-flag degree files), :data:`~retarget.fba.io.BAP_UNIT_STANDARD` turns it
            off.

    Returns:
        The animation, rotations in 1e-5 rad.

    Raises:
        FbaFormatError: the file is broken; the message has the line number and what was
            expected.
    """
    return parse_bap(_text.load(path), source_unit=source_unit)


class BapWriter(FbaTextWriter):
    """Writes a standard ``.bap`` text file frame by frame (see :func:`write_bap` for the format).

    Frames are written as they come; :meth:`close` writes the header with the frame count and
    makes the file appear under its name (:class:`~retarget.fba.frames_file.FramesFile`), so an
    interrupted session keeps every frame written, and a file under the name is always complete.
    As a context manager, a clean exit closes and an exception discards.

    Args:
        path: the file to write (replaced if it exists); its folder must exist.
        name: the header's sequence name.
        fps: frame rate [frames/s].
        version: ``"3.2"`` (296 flags) or ``"3.1"`` (186 flags; BAPs 187-296 must be unmasked).

    Raises:
        FbaError: unknown version or a frame rate that is not positive.
        OSError: the folder is not writable.
    """

    def __init__(self, path: str | Path, *, name: str, fps: float, version: str = "3.2") -> None:
        if version not in WRITE_VERSIONS:
            raise FbaError(f"BAP version must be one of {sorted(WRITE_VERSIONS)}, got {version!r}")
        super().__init__(path, name=name, fps=fps, kind="BAP", version=version)
        self._n_flags = WRITE_VERSIONS[version]

    def write(self, values: npt.ArrayLike, mask: npt.ArrayLike, *, number: int | None = None) -> None:
        """Append one frame.

        Args:
            values: (296,) BAP values [1e-5 rad, translation units]; only masked ones are written.
            mask: (296,) True where the BAP is transmitted.
            number: the frame number written (default: the count of frames before it).

        Raises:
            FbaError: wrong shapes, or an extension BAP masked in a version 3.1 file.
        """
        row_values = np.asarray(values)
        row_mask = np.asarray(mask, dtype=bool)
        if row_values.shape != (NUM_BAPS,) or row_mask.shape != (NUM_BAPS,):
            raise FbaError(
                f"a BAP frame has {NUM_BAPS} values and mask flags, got {row_values.shape}, {row_mask.shape}"
            )
        key = row_mask.tobytes()
        if key != self._mask_key:  # masks rarely change: format the line once
            n_flags = self._n_flags
            if row_mask[n_flags:].any():
                ids = (np.flatnonzero(row_mask[n_flags:]) + n_flags + 1).tolist()
                raise FbaError(
                    f"BAP version {self.version} holds BAPs 1-{n_flags}, but BAPs {ids[:10]} are "
                    "masked; write version 3.2"
                )
            self._mask_key = key
            self._mask_line = " ".join("1" if flag else "0" for flag in row_mask[:n_flags])
        number = self.frames if number is None else number
        value_line = " ".join([str(int(number)), *(str(int(v)) for v in row_values[row_mask])])
        self._file.write_frame(self._mask_line, value_line)


def write_bap(anim: FbaAnimation, path: str | Path, *, version: str = "3.2") -> Path:
    """Write a BAP animation as a standard ``.bap`` text file.

    Values are written as held in memory (rotations in 1e-5 rad), whatever unit the source file
    used. The file appears complete or not at all (temporary file, then rename).

    Args:
        anim: a ``kind="bap"`` animation.
        path: the file to write (replaced if it exists).
        version: ``"3.2"`` (296 flags) or ``"3.1"`` (186 flags; BAPs 187-296 must be unmasked).

    Returns:
        The path written.

    Raises:
        FbaError: not a BAP animation, unknown version, or extension BAPs masked for 3.1.
    """
    if anim.kind != "bap":
        raise FbaError(f"write_bap needs a BAP animation, got kind {anim.kind!r}; use write_fap")
    if version not in WRITE_VERSIONS:
        raise FbaError(f"BAP version must be one of {sorted(WRITE_VERSIONS)}, got {version!r}")
    n_flags = WRITE_VERSIONS[version]
    extension_used = np.flatnonzero(anim.mask[:, n_flags:].any(axis=0)) + n_flags + 1
    if extension_used.size:
        raise FbaError(
            f"BAP version {version} holds BAPs 1-{n_flags}, but BAPs "
            f"{extension_used.tolist()[:10]} are masked; write version 3.2"
        )
    with BapWriter(path, name=anim.name, fps=anim.fps, version=version) as writer:
        for number, row_mask, row_values in zip(anim.frame_numbers, anim.mask, anim.values, strict=True):  # type: ignore[arg-type]
            writer.write(row_values, row_mask, number=int(number))
    return writer.path
