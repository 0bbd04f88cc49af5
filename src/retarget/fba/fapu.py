"""Facial animation parameter units (FAPU) of one neutral face.

A displacement FAP is measured in a FAPU: one of five distances on the neutral face divided by
1024 (MPEG-4 FBA). The angular FAPs (eyeballs 23-26, tongue roll 47, head 48-50) are in the
angular unit AU = 1e-5 rad, the same as BAP rotations. The avatar code builds a :class:`Fapu`
from the model's face sites; this module only holds the numbers and the FAP-to-unit lookup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from retarget.exceptions import FbaError
from retarget.fba.tables import FAPS, NUM_FAPS, fap_by_id

FAPU_DIVISOR = 1024
"""A FAPU is the reference distance divided by this."""
AU_RAD = 1e-5
"""The angular unit of FAPs 23-26, 47, 48-50 [rad]."""

_DISTANCE_UNITS = ("IRISD", "ES", "ENS", "MNS", "MW")


@dataclass(frozen=True)
class Fapu:
    """The five reference distances of a neutral face and the units derived from them.

    Attributes:
        irisd: iris diameter, taken as the distance between upper and lower eyelid [m].
        es: eye separation, between the pupils [m].
        ens: eye-nose separation, from the eyes' line down to the nose tip [m].
        mns: mouth-nose separation, from the nose tip to the mouth [m].
        mw: mouth width, between the lip corners [m].
    """

    irisd: float
    es: float
    ens: float
    mns: float
    mw: float

    def __post_init__(self) -> None:
        for unit in _DISTANCE_UNITS:
            given = getattr(self, unit.lower())
            try:
                value = float(given)
            except (TypeError, ValueError):
                value = math.nan
            if not (math.isfinite(value) and value > 0):
                raise FbaError(
                    f"FAPU reference distance {unit} must be a positive finite length [m], "
                    f"got {given!r}; check the face sites of the avatar model"
                )
            object.__setattr__(self, unit.lower(), value)

    @property
    def au(self) -> float:
        """The angular unit [rad per unit] (1e-5, the same for every face)."""
        return AU_RAD

    def unit(self, name: str) -> float:
        """The size of one unit called ``name``.

        Args:
            name: ``"IRISD"``, ``"ES"``, ``"ENS"``, ``"MNS"``, ``"MW"`` or ``"AU"``.

        Returns:
            [m per unit] for the five FAPU, [rad per unit] for AU.

        Raises:
            FbaError: unknown unit name.
        """
        if name == "AU":
            return AU_RAD
        if name in _DISTANCE_UNITS:
            return getattr(self, name.lower()) / FAPU_DIVISOR
        raise FbaError(f"unknown FAP unit {name!r}; FAP units are {', '.join(_DISTANCE_UNITS)} and AU")

    def fap_unit(self, fap_id: int) -> float:
        """The unit of one FAP value [m per unit, or rad per unit for the angular FAPs].

        Raises:
            FbaError: ``fap_id`` outside 1-68, or FAP 1/2 (viseme and expression are
                selections, not measurements, and have no unit).
        """
        spec = fap_by_id(fap_id)
        if spec.units == "na":
            raise FbaError(
                f"FAP {fap_id} ({spec.name}) has no unit: it selects and blends "
                f"{'visemes' if fap_id == 1 else 'expressions'}"
            )
        return self.unit(spec.units)

    def fap_units(self) -> npt.NDArray[np.float64]:
        """(68,) unit of each FAP, index id - 1 [m or rad per unit]; NaN for FAPs 1 and 2."""
        units = np.full(NUM_FAPS, np.nan)
        for spec in FAPS:
            if spec.units != "na":
                units[spec.id - 1] = self.unit(spec.units)
        return units
