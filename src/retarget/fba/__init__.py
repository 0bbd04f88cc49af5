"""MPEG-4 Face and Body Animation: the BAP/FAP tables, FAPU, and the .bap/.fap text files.

``BAPS[id - 1]`` / ``FAPS[id - 1]`` describe the 296 BAPs and 68 FAPs; :func:`read_fba` reads
either file kind into an :class:`FbaAnimation` (values indexed by id - 1, rotations in 1e-5 rad,
VREng's degree-scaled files converted), :func:`write_bap` / :func:`write_fap` write the standard
text format (:class:`BapWriter` / :class:`FapWriter` frame by frame), and :func:`describe` reports
on a file for ``retarget inspect``.
"""

from __future__ import annotations

from retarget.fba.bap_io import BapWriter, read_bap, write_bap
from retarget.fba.fap_io import FapWriter, read_fap, write_fap
from retarget.fba.fapu import AU_RAD, FAPU_DIVISOR, Fapu
from retarget.fba.inspect import describe
from retarget.fba.io import (
    BAP_UNIT_STANDARD,
    BAP_UNIT_VRENG_DEGREES,
    FAP_UNIT,
    VRENG_DEGREE_SCALE,
    FbaAnimation,
    read_fba,
)
from retarget.fba.tables import (
    BAP_ANGLE_UNIT_RAD,
    BAP_GROUPS,
    BAPS,
    EXPRESSIONS,
    FAP_GROUPS,
    FAPS,
    NUM_BAPS,
    NUM_BAPS_STANDARD,
    NUM_FAPS,
    VISEMES,
    BapSpec,
    FapSpec,
    bap_by_id,
    bap_by_name,
    fap_by_id,
    fap_by_name,
)

__all__ = [
    "AU_RAD",
    "BAPS",
    "BAP_ANGLE_UNIT_RAD",
    "BAP_GROUPS",
    "BAP_UNIT_STANDARD",
    "BAP_UNIT_VRENG_DEGREES",
    "EXPRESSIONS",
    "FAPS",
    "FAPU_DIVISOR",
    "FAP_GROUPS",
    "FAP_UNIT",
    "NUM_BAPS",
    "NUM_BAPS_STANDARD",
    "NUM_FAPS",
    "VISEMES",
    "VRENG_DEGREE_SCALE",
    "BapSpec",
    "BapWriter",
    "FapSpec",
    "FapWriter",
    "Fapu",
    "FbaAnimation",
    "bap_by_id",
    "bap_by_name",
    "describe",
    "fap_by_id",
    "fap_by_name",
    "read_bap",
    "read_fap",
    "read_fba",
    "write_bap",
    "write_fap",
]
