"""A human-readable report on a ``.bap`` or ``.fap`` file, for ``retarget inspect FILE``."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from retarget.fba.fap_io import single_value_note
from retarget.fba.io import BAP_UNIT_STANDARD, BAP_UNIT_VRENG_DEGREES, FbaAnimation, read_fba
from retarget.fba.tables import BAPS, EXPRESSIONS, FAPS, NUM_BAPS, VISEMES

_DEG_PER_UNIT = math.degrees(1e-5)
_VRENG_DEGREE_LIMIT = 100_000
"""|value| of 180 deg in VREng's degrees*555.6 encoding."""


def describe(path: str | Path, *, source_unit: str | None = None) -> str:
    """Report the header, the unit and quirks found, and the range of each animated parameter.

    Args:
        path: a ``.bap`` or ``.fap`` file.
        source_unit: BAP only, passed to :func:`retarget.fba.bap_io.read_bap`.

    Returns:
        A multi-line report. Values are in the file's units after reading: BAP rotations in
        1e-5 rad (VREng degree files converted), with degrees beside every angle.

    Raises:
        FbaFormatError: the file cannot be read.
    """
    anim = read_fba(path, source_unit=source_unit)
    lines = [str(path), *_header_lines(anim), ""]
    lines += _bap_table(anim) if anim.kind == "bap" else _fap_table(anim)
    return "\n".join(lines)


def _header_lines(anim: FbaAnimation) -> list[str]:
    kind = anim.kind.upper()
    frames = np.asarray(anim.frame_numbers)
    numbering = f", numbered {frames[0]}-{frames[-1]}" if anim.n_frames else ""
    lines = [
        f"  kind      {kind} version {anim.version}, name {anim.name!r}",
        f"  frames    {anim.n_frames} at {anim.fps:g} fps = {anim.duration_s:.3f} s{numbering}",
        f"  mask      {anim.file_mask_length} flags per frame",
    ]
    if anim.kind == "bap":
        if anim.source_unit == BAP_UNIT_VRENG_DEGREES:
            unit = "VREng degrees*555.6 in the file, converted to 1e-5 rad (x pi)"
        else:
            unit = "1e-5 rad (standard)"
        lines.append(f"  rotations {unit}; translations 181-183 as stored")
    else:
        lines.append("  units     FAPU (distance / 1024) and AU = 1e-5 rad, as stored")
    lines += [f"  quirk     {quirk}" for quirk in anim.quirks]
    if anim.comments:
        lines.append(f"  comments  {len(anim.comments)} lines")
    hint = vreng_degree_hint(anim)
    if hint:
        lines.append(f"  note      {hint}")
    return lines


def vreng_degree_hint(anim: FbaAnimation) -> str:
    """A warning for 296-flag 3.2 files whose rotations could also be VREng degrees."""
    if not (
        anim.kind == "bap"
        and anim.version == "3.2"
        and anim.file_mask_length == NUM_BAPS
        and anim.source_unit == BAP_UNIT_STANDARD
    ):
        return ""
    rotations = np.array([spec.is_rotation for spec in BAPS])
    angles = np.abs(anim.values[:, rotations][anim.mask[:, rotations]])
    if angles.size == 0 or angles.max() > _VRENG_DEGREE_LIMIT:
        return ""
    return (
        "VREng also wrote 296-flag 3.2 files in degrees*555.6; every rotation here fits that "
        f"reading (|value| <= {_VRENG_DEGREE_LIMIT}). If this file comes from VREng, read it "
        f"with --source-unit {BAP_UNIT_VRENG_DEGREES!r} (source_unit={BAP_UNIT_VRENG_DEGREES!r} in Python)"
    )


def _ranges(anim: FbaAnimation, column: int) -> tuple[int, int, int]:
    masked = anim.mask[:, column]
    picked = anim.values[masked, column]
    return int(masked.sum()), int(picked.min()), int(picked.max())


def _bap_table(anim: FbaAnimation) -> list[str]:
    ids = anim.animated_ids()
    lines = [
        f"animated parameters ({len(ids)} of {anim.n_params} BAPs)",
        f"  {'id':>3}  {'name':<28} {'units':<12} {'frames':>6} {'min':>8} {'max':>8}"
        f" {'min[deg]':>9} {'max[deg]':>9}",
    ]
    for bap_id in ids:
        spec = BAPS[bap_id - 1]
        count, low, high = _ranges(anim, bap_id - 1)
        row = f"  {bap_id:>3}  {spec.name:<28} {spec.units:<12} {count:>6} {low:>8} {high:>8}"
        if spec.is_rotation:
            row += f" {low * _DEG_PER_UNIT:>9.2f} {high * _DEG_PER_UNIT:>9.2f}"
        lines.append(row)
    return lines


def _fap_table(anim: FbaAnimation) -> list[str]:
    ids = anim.animated_ids()
    lines = [f"animated parameters ({len(ids)} of {anim.n_params} FAPs)"]
    lines += _selection_lines(anim)
    lines.append(
        f"  {'id':>3}  {'name':<24} {'units':<6} {'frames':>6} {'min':>8} {'max':>8}"
        f" {'min[deg]':>9} {'max[deg]':>9}"
    )
    for fap_id in ids:
        if fap_id <= 2:
            continue
        spec = FAPS[fap_id - 1]
        count, low, high = _ranges(anim, fap_id - 1)
        row = f"  {fap_id:>3}  {spec.name:<24} {spec.units:<6} {count:>6} {low:>8} {high:>8}"
        if spec.is_angular:
            row += f" {low * _DEG_PER_UNIT:>9.2f} {high * _DEG_PER_UNIT:>9.2f}"
        lines.append(row)
    return lines


def _selection_lines(anim: FbaAnimation) -> list[str]:
    """FAP 1 and FAP 2: which visemes and expressions are selected, and how often."""
    lines = []
    for column, label, names, table in (
        (0, "FAP 1 viseme", VISEMES, anim.viseme),
        (1, "FAP 2 expression", EXPRESSIONS, anim.expression),
    ):
        masked = anim.mask[:, column]
        if not masked.any() or table is None:
            continue
        if single_value_note(column + 1) in anim.quirks:
            raw = anim.values[masked, column]
            lines.append(
                f"  {label}: {int(masked.sum())} frames, single raw value "
                f"{int(raw.min())}..{int(raw.max())} (Greta/Xface form)"
            )
            continue
        counts = Counter(int(i) for i in table[masked, 0])
        used = ", ".join(
            f"{names[i] if 0 <= i < len(names) else f'#{i}'!r} x{n}" for i, n in sorted(counts.items())
        )
        lines.append(f"  {label}: {int(masked.sum())} frames; select1: {used}")
    return lines
