"""Regenerate the packaged MPEG-4 BAP/FAP tables from the shared reference tables.

The reference tables (``../shared/reference/mpeg4/bap_table.csv`` and ``fap_table.csv``) carry
every source and disagreement; the package ships only the columns the project uses, in
``src/retarget/fba/data/baps.csv`` and ``faps.csv``. Run this after the reference changes::

    python scripts/make_fba_tables.py [--reference DIR] [--out DIR]

Derivation, column by column:

- BAP ``units``: ``1e-5 rad`` and ``user-defined`` are copied; the reference's
  ``translation; unit not confirmed by sources`` becomes ``translation`` (NOTES.md: no source
  settles the length unit of BAPs 181-183, so the table claims none).
- BAP ``axis``: the unsigned rotation (or translation) axis of Greta's joint types (``X``, ``Y``,
  ``Z``; empty for the extension BAPs). Greta and Visage disagree only on the finger and thumb
  axes; Greta's choice follows the wrist convention of NOTES.md (flexion about Z, pivot about X)
  for the fingers too. Signs are not taken from any source (NOTES.md: sources disagree).
- BAP ``quant_step``: the standard's quantiser step (``qstep_std``).
- FAP ``i_range_min``/``i_range_max``: the I-frame range, ``+N`` meaning ``0..N`` and ``+-N``
  meaning ``-N..N``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REFERENCE = REPO_ROOT.parent / "shared" / "reference" / "mpeg4"
DEFAULT_OUT = REPO_ROOT / "src" / "retarget" / "fba" / "data"

BAP_COLUMNS = [
    "id",
    "name",
    "group",
    "group_name",
    "units",
    "hanim_joint",
    "axis",
    "quant_step",
    "description",
]
FAP_COLUMNS = [
    "id",
    "name",
    "units",
    "direction",
    "group",
    "group_name",
    "uni_bi",
    "quant_step",
    "fdp_point",
    "i_range_min",
    "i_range_max",
    "description",
]


def bap_units(reference_units: str) -> str:
    if reference_units.startswith("translation"):
        return "translation"
    if reference_units in ("1e-5 rad", "user-defined"):
        return reference_units
    raise ValueError(f"unexpected BAP units {reference_units!r} in the reference table")


def bap_axis(axis_greta: str) -> str:
    axis = axis_greta.replace("(transl)", "").strip().lstrip("+-")
    if axis not in ("", "X", "Y", "Z"):
        raise ValueError(f"unexpected BAP axis {axis_greta!r} in the reference table")
    return axis


def fap_range(text: str) -> tuple[int, int]:
    text = text.strip()
    if text.startswith("+-"):
        bound = int(text[2:])
        return -bound, bound
    if text.startswith("+"):
        return 0, int(text[1:])
    raise ValueError(f"unexpected FAP range {text!r} in the reference table")


def bap_rows(reference: Path) -> list[dict[str, str]]:
    rows = []
    with (reference / "bap_table.csv").open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            rows.append(
                {
                    "id": row["id"],
                    "name": row["name"],
                    "group": row["group"],
                    "group_name": row["group_name"],
                    "units": bap_units(row["units"]),
                    "hanim_joint": row["hanim_joint"],
                    "axis": bap_axis(row["axis_greta"]),
                    "quant_step": row["qstep_std"],
                    "description": row["description"],
                }
            )
    return rows


def fap_rows(reference: Path) -> list[dict[str, str]]:
    rows = []
    with (reference / "fap_table.csv").open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            low, high = fap_range(row["i_frame_range"])
            rows.append(
                {
                    "id": row["id"],
                    "name": row["name"],
                    "units": row["units"],
                    "direction": row["direction"],
                    "group": row["group"],
                    "group_name": row["group_name"],
                    "uni_bi": row["uni_bi"],
                    "quant_step": row["quant_step"],
                    "fdp_point": row["fdp_point"],
                    "i_range_min": str(low),
                    "i_range_max": str(high),
                    "description": row["description"],
                }
            )
    return rows


def write_csv(path: Path, columns: list[str], rows: list[dict[str, str]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {path} ({len(rows)} rows)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    if not args.reference.is_dir():
        parser.error(f"reference folder not found: {args.reference}")
    write_csv(args.out / "baps.csv", BAP_COLUMNS, bap_rows(args.reference))
    write_csv(args.out / "faps.csv", FAP_COLUMNS, fap_rows(args.reference))


if __name__ == "__main__":
    main()
