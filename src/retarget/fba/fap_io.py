"""Read and write MPEG-4 ``.fap`` text files (FAP versions 2.0, 2.1, 2.2).

A masked FAP 1 (viseme) takes 4 values and a masked FAP 2 (expression) 6, then one value per
masked FAP 3-68. Quirks read:

- Greta writes **69** flags: the 69th is past FAP 68 and ignored (Greta's files leave it 0; if
  it is 1, one extra last value is expected and dropped). The first flag is FAP 1, as
  ``AU Interpolation_2.fap`` shows: its left/right lip pairs line up only that way.
- Greta's and Xface's writers put a **single value** for a masked FAP 1 or FAP 2 (Xface writes
  1 = "a viseme is present"; Greta 0). The reader counts the tokens to tell the forms apart (each
  combination gives a different count); a single value is kept raw in ``values[:, 0]`` (FAP 1)
  or ``values[:, 1]`` (FAP 2) and the ``viseme``/``expression`` row stays 0.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.exceptions import FbaError, FbaFormatError
from retarget.fba import _text
from retarget.fba.frames_file import FbaTextWriter
from retarget.fba.io import FAP_UNIT, FbaAnimation
from retarget.fba.tables import NUM_FAPS

FAP_MASK_LENGTHS = (NUM_FAPS, NUM_FAPS + 1)
"""Mask lengths read: 68 (standard) and 69 (Greta)."""
VISEME_WIDTH = 4
EXPRESSION_WIDTH = 6
WRITE_VERSION = "2.1"


def single_value_note(fap_id: int) -> str:
    """The quirk noted when FAP 1 or FAP 2 comes as one raw value (Greta/Xface)."""
    return f"single-value FAP {fap_id} (Greta/Xface), kept raw in values[:, {fap_id - 1}]"


def _layouts(flags: list[bool]) -> dict[int, tuple[int, int]]:
    """Token count -> (FAP 1 width, FAP 2 width) for every accepted FAP 1/FAP 2 form."""
    widths_1 = (VISEME_WIDTH, 1) if flags[0] else (0,)
    widths_2 = (EXPRESSION_WIDTH, 1) if flags[1] else (0,)
    low_level = sum(flags[2:])  # includes Greta's 69th flag, whose value is dropped
    return {low_level + w1 + w2: (w1, w2) for w1, w2 in itertools.product(widths_1, widths_2)}


def _expected_text(layouts: dict[int, tuple[int, int]]) -> str:
    standard = max(layouts)
    text = f"{standard} values"
    if len(layouts) > 1:
        single = min(layouts)
        text += f" (FAP 1 as 4 values, FAP 2 as 6) or {single} (single-value FAP 1/2)"
    return text


def parse_fap(raw: _text.RawFile) -> FbaAnimation:
    """Interpret a loaded file as FAP (see :func:`read_fap`)."""
    _text.check_kind(raw, "FAP")
    quirks: list[str] = []
    rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    masks = _text.MaskLength(raw)
    for frame, mask_line, value_line in _text.frame_pairs(raw):
        flags = _text.parse_flags(raw, mask_line, frame)
        if len(flags) not in FAP_MASK_LENGTHS:
            raise FbaFormatError(
                raw.path,
                mask_line.number,
                f"mask has {len(flags)} flags; a FAP mask has 68 flags (69 from Greta)",
            )
        masks.check(mask_line, len(flags), len(flags))
        number, tokens = _text.parse_values(raw, value_line, quirks)
        layouts = _layouts(flags)
        if len(tokens) not in layouts:
            raise _text.value_count_error(
                raw, mask_line, value_line, frame, _expected_text(layouts), len(tokens)
            )
        width_1, width_2 = layouts[len(tokens)]
        values = np.zeros(NUM_FAPS, np.int64)
        viseme = np.zeros(VISEME_WIDTH, np.int64)
        expression = np.zeros(EXPRESSION_WIDTH, np.int64)
        for fap_index, width, target in ((0, width_1, viseme), (1, width_2, expression)):
            chunk, tokens = tokens[:width], tokens[width:]
            if width == 1:
                values[fap_index] = chunk[0]
                note = single_value_note(fap_index + 1)
                if note not in quirks:
                    quirks.append(note)
            elif width:
                target[:] = chunk
        low_ids = np.flatnonzero(flags[2:NUM_FAPS]) + 3
        values[low_ids - 1] = tokens[: low_ids.size]
        row_mask = np.array(flags[:NUM_FAPS], bool)
        rows.append((number, values, row_mask, viseme, expression))
    _text.check_frame_count(raw, len(rows), quirks)
    mask_length = masks.length
    if mask_length == NUM_FAPS + 1:
        quirks.append("69-flag masks (Greta): the 69th flag is ignored")
    if rows and rows[0][0] != 0:
        quirks.append(f"frames numbered from {rows[0][0]}")
    return FbaAnimation(
        kind="fap",
        version=raw.header.version,
        name=raw.header.name,
        fps=raw.header.fps,
        values=np.array([r[1] for r in rows], np.int64).reshape(-1, NUM_FAPS),
        mask=np.array([r[2] for r in rows], bool).reshape(-1, NUM_FAPS),
        frame_numbers=np.array([r[0] for r in rows], np.int64),
        comments=raw.comments,
        viseme=np.array([r[3] for r in rows], np.int64).reshape(-1, VISEME_WIDTH),
        expression=np.array([r[4] for r in rows], np.int64).reshape(-1, EXPRESSION_WIDTH),
        source_unit=FAP_UNIT,
        file_mask_length=mask_length,
        quirks=tuple(quirks),
    )


def read_fap(path: str | Path) -> FbaAnimation:
    """Read a ``.fap`` file (FAP 2.x; 68 or 69 flags).

    Returns:
        The animation: values [FAPU] or [AU = 1e-5 rad], FAP 1/2 in ``viseme``/``expression``.

    Raises:
        FbaFormatError: the file is broken; the message has the line number and what was
            expected.
    """
    return parse_fap(_text.load(path))


class FapWriter(FbaTextWriter):
    """Writes a standard version 2.1 ``.fap`` text file (68 flags) frame by frame.

    See :func:`write_fap` for the format, and :class:`~retarget.fba.bap_io.BapWriter` for the way
    frames are written as they come and the file appears, complete, on :meth:`close`. As a context
    manager, a clean exit closes and an exception discards.

    Args:
        path: the file to write (replaced if it exists); its folder must exist.
        name: the header's sequence name.
        fps: frame rate [frames/s].

    Raises:
        FbaError: a frame rate that is not positive.
        OSError: the folder is not writable.
    """

    def __init__(self, path: str | Path, *, name: str, fps: float) -> None:
        super().__init__(path, name=name, fps=fps, kind="FAP", version=WRITE_VERSION)

    def write(
        self,
        values: npt.ArrayLike,
        mask: npt.ArrayLike,
        *,
        viseme: npt.ArrayLike | None = None,
        expression: npt.ArrayLike | None = None,
        number: int | None = None,
    ) -> None:
        """Append one frame.

        Args:
            values: (68,) FAP values [FAPU, AU]; columns 0 and 1 are not written (FAP 1 and 2 are
                ``viseme`` and ``expression``).
            mask: (68,) True where the FAP is transmitted.
            viseme: (4,) FAP 1 values, written when FAP 1 is masked (default zeros).
            expression: (6,) FAP 2 values, written when FAP 2 is masked (default zeros).
            number: the frame number written (default: the count of frames before it).

        Raises:
            FbaError: wrong shapes.
        """
        row_values = np.asarray(values)
        row_mask = np.asarray(mask, dtype=bool)
        visemes = np.zeros(VISEME_WIDTH, np.int64) if viseme is None else np.asarray(viseme)
        expressions = np.zeros(EXPRESSION_WIDTH, np.int64) if expression is None else np.asarray(expression)
        if (
            row_values.shape != (NUM_FAPS,)
            or row_mask.shape != (NUM_FAPS,)
            or visemes.shape != (VISEME_WIDTH,)
            or expressions.shape != (EXPRESSION_WIDTH,)
        ):
            raise FbaError(
                f"a FAP frame has {NUM_FAPS} values and mask flags, {VISEME_WIDTH} viseme and "
                f"{EXPRESSION_WIDTH} expression values; got {row_values.shape}, {row_mask.shape}, "
                f"{visemes.shape}, {expressions.shape}"
            )
        key = row_mask.tobytes()
        if key != self._mask_key:  # masks rarely change: format the line once
            self._mask_key = key
            self._mask_line = " ".join("1" if flag else "0" for flag in row_mask)
        tokens = [str(int(self.frames if number is None else number))]
        if row_mask[0]:
            tokens += [str(int(v)) for v in visemes]
        if row_mask[1]:
            tokens += [str(int(v)) for v in expressions]
        tokens += [str(int(v)) for v in row_values[2:][row_mask[2:]]]
        self._file.write_frame(self._mask_line, " ".join(tokens))


def write_fap(anim: FbaAnimation, path: str | Path) -> Path:
    """Write a FAP animation as a standard version 2.1 ``.fap`` file (68 flags).

    A masked FAP 1 is written as its 4 ``viseme`` values and a masked FAP 2 as its 6
    ``expression`` values (the raw single value of a Greta/Xface file is not written). The file
    appears complete or not at all (temporary file, then rename).

    Returns:
        The path written.

    Raises:
        FbaError: not a FAP animation.
    """
    if anim.kind != "fap":
        raise FbaError(f"write_fap needs a FAP animation, got kind {anim.kind!r}; use write_bap")
    viseme, expression = anim.viseme, anim.expression
    if viseme is None or expression is None:  # FbaAnimation fills both for every FAP animation
        raise FbaError("FAP animation without viseme/expression arrays")
    with FapWriter(path, name=anim.name, fps=anim.fps) as writer:
        for k, number in enumerate(anim.frame_numbers):  # type: ignore[arg-type]
            writer.write(
                anim.values[k], anim.mask[k], viseme=viseme[k], expression=expression[k], number=int(number)
            )
    return writer.path
