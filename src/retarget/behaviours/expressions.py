"""The six MPEG-4 expressions (FAP 2) realised as low-level FAPs on the avatar's face rig.

FAP 2 carries expression_select1, expression_intensity1, expression_select2, expression_intensity2
(0-63). The face shows intensity1/63 of expression 1 plus intensity2/63 of expression 2, each as
the low-level FAPs of the table below (values at full intensity, in the FAPs' own units, signs as
the standard defines them: raise_* > 0 up, stretch_* > 0 outwards, close_t_*_eyelid > 0 down,
open_jaw > 0 down). The table follows the standard's textual descriptions of the expressions
(ISO/IEC 14496-2 Annex C's expression table: e.g. joy = "the eyebrows are relaxed, the mouth is
open and the mouth corners pulled back toward the ears") translated to the FAPs our rig has.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from retarget.exceptions import RetargetError
from retarget.fba.tables import EXPRESSIONS, NUM_FAPS, fap_by_name

#: Low-level FAPs at full intensity (63), per expression.
EXPRESSION_FAPS: dict[str, dict[str, int]] = {
    "joy": {
        "stretch_l_cornerlip_o": 180, "stretch_r_cornerlip_o": 180,
        "raise_l_cornerlip_o": 220, "raise_r_cornerlip_o": 220,
        "open_jaw": 80, "close_t_l_eyelid": 150, "close_t_r_eyelid": 150,
        "raise_l_i_eyebrow": 30, "raise_r_i_eyebrow": 30,
    },
    "sadness": {
        "raise_l_i_eyebrow": 160, "raise_r_i_eyebrow": 160,
        "raise_l_o_eyebrow": -80, "raise_r_o_eyebrow": -80,
        "raise_l_cornerlip_o": -180, "raise_r_cornerlip_o": -180,
        "close_t_l_eyelid": 300, "close_t_r_eyelid": 300, "raise_b_midlip_o": 60,
    },
    "anger": {
        "raise_l_i_eyebrow": -200, "raise_r_i_eyebrow": -200,
        "raise_l_o_eyebrow": 40, "raise_r_o_eyebrow": 40,
        "close_t_l_eyelid": -150, "close_t_r_eyelid": -150,
        "stretch_l_cornerlip_o": -80, "stretch_r_cornerlip_o": -80,
        "lower_t_midlip_o": 60, "raise_b_midlip_o": 120,
    },
    "fear": {
        "raise_l_i_eyebrow": 250, "raise_r_i_eyebrow": 250,
        "raise_l_o_eyebrow": 120, "raise_r_o_eyebrow": 120,
        "close_t_l_eyelid": -250, "close_t_r_eyelid": -250,
        "open_jaw": 150, "stretch_l_cornerlip_o": 120, "stretch_r_cornerlip_o": 120,
        "raise_l_cornerlip_o": -60, "raise_r_cornerlip_o": -60,
    },
    "disgust": {
        "lower_t_midlip_o": -180, "raise_b_midlip_o": 80,
        "raise_l_cornerlip_o": -120, "raise_r_cornerlip_o": -120,
        "raise_l_i_eyebrow": -120, "raise_r_i_eyebrow": -120,
        "close_t_l_eyelid": 250, "close_t_r_eyelid": 250,
    },
    "surprise": {
        "raise_l_i_eyebrow": 300, "raise_r_i_eyebrow": 300,
        "raise_l_o_eyebrow": 280, "raise_r_o_eyebrow": 280,
        "close_t_l_eyelid": -280, "close_t_r_eyelid": -280, "open_jaw": 400,
        "stretch_l_cornerlip_o": -60, "stretch_r_cornerlip_o": -60,
    },
}  # fmt: skip


def _vector(name: str) -> npt.NDArray[np.float64]:
    out = np.zeros(NUM_FAPS)
    for fap, value in EXPRESSION_FAPS[name].items():
        out[fap_by_name(fap).id - 1] = value
    return out


def expression_index(name: str) -> int:
    """The FAP 2 code (0-6) of an expression name."""
    try:
        return EXPRESSIONS.index(name)
    except ValueError as err:
        raise RetargetError(f"unknown expression {name!r}; expressions: {list(EXPRESSIONS[1:])}") from err


def expression_faps(
    select1: int, intensity1: int, select2: int = 0, intensity2: int = 0
) -> npt.NDArray[np.float64]:
    """(68,) low-level FAP values of a FAP 2 frame: two expressions mixed by their intensities."""
    out = np.zeros(NUM_FAPS)
    for select, intensity in ((select1, intensity1), (select2, intensity2)):
        if not 0 <= select < len(EXPRESSIONS):
            raise RetargetError(f"expression_select must be 0-6; got {select}")
        if not 0 <= intensity <= 63:
            raise RetargetError(f"expression_intensity must be 0-63; got {intensity}")
        if select:
            out += intensity / 63.0 * _vector(EXPRESSIONS[select])
    return out


def parse_expression(spec: str) -> tuple[int, int]:
    """``"joy:0.6"`` -> (1, 38): an expression name and an intensity 0-1 -> FAP 2 codes."""
    name, _, level = spec.partition(":")
    try:
        value = float(level) if level else 1.0
    except ValueError as err:
        raise RetargetError(f"expression intensity must be a number 0-1; got {spec!r}") from err
    if not 0.0 <= value <= 1.0:
        raise RetargetError(f"expression intensity must be within 0-1; got {spec!r}")
    return expression_index(name.strip().lower()), round(63 * value)
