"""Measuring the IK's arms in tests: distances between the arm model's geoms, by MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np

from retarget.avatar import SIDES
from retarget.ik import HandIK


def upper_arm_distance(ik: HandIK, data: mujoco.MjData) -> float:
    """Smallest distance [m] between an upper arm and the body geoms IK keeps it out of, in ``data``
    of ``ik.arms.model``; fails when the model has no such pairs (the check would be vacuous)."""
    model, fromto = ik.arms.model, np.zeros(6)
    pairs = [(model.geom(a).id, model.geom(b).id) for s in SIDES for a, b in ik.arms.upper_arm_pairs[s]]
    assert pairs, f"{ik.avatar.name}: no upper-arm pairs kept out of the body"
    return min(mujoco.mj_geomDistance(model, data, a, b, 0.5, fromto) for a, b in pairs)
