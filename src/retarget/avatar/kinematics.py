"""Measurements on a compiled humanoid: geom extents, arm reach, the freedom of an arm chain.

Shared by the avatar loader (landmarks, cameras, checks of a map), the IK (the reach it clamps
targets to) and the BVH export (End Sites at the farthest geometry).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
import numpy.typing as npt

#: Random arm poses over which the reach of an arm is measured (seeded: deterministic).
REACH_SAMPLES = 2048
#: Random arm poses at which the rank of the hand Jacobian is checked.
RANK_SAMPLES = 16


def geom_support(model: mujoco.MjModel, data: mujoco.MjData, geom: int, d: npt.NDArray[np.float64]) -> float:
    """The largest ``d . p`` over the points ``p`` of a geom [m] (world frame, current pose)."""
    centre, rot, size = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3), model.geom_size[geom]
    local = rot.T @ d
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        extent = size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        extent = abs(local[2]) * size[1] + size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        extent = abs(local[2]) * size[1] + size[0] * math.sqrt(max(0.0, 1.0 - local[2] ** 2))
    elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        extent = float(np.linalg.norm(size * local))
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        extent = float(np.abs(local) @ size)
    else:  # meshes and others: the bounding sphere
        extent = float(model.geom_rbound[geom])
    return float(d @ centre) + float(extent)


def subtree_bodies(model: mujoco.MjModel, body: int) -> list[int]:
    """``body`` and every body below it (MuJoCo numbers bodies depth-first, parents first)."""
    out = [body]
    for b in range(body + 1, model.nbody):
        if int(model.body_parentid[b]) in out:
            out.append(b)
    return out


def body_geoms(model: mujoco.MjModel, bodies: Sequence[int]) -> list[int]:
    """Geom ids of the given bodies."""
    wanted = set(bodies)
    return [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in wanted]


def extent_along(
    model: mujoco.MjModel, data: mujoco.MjData, geoms: Sequence[int], direction: npt.ArrayLike
) -> float:
    """The farthest any of ``geoms`` reaches along ``direction`` [m] (``-inf`` without geoms)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return max((geom_support(model, data, g, d) for g in geoms), default=-math.inf)


def ancestors(model: mujoco.MjModel, body: int) -> list[int]:
    """``body`` and its ancestors up to (not including) the world."""
    out = []
    while body > 0:
        out.append(body)
        body = int(model.body_parentid[body])
    return out


def arm_reach(
    model: mujoco.MjModel,
    qpos_index: Sequence[int],
    site: int,
    shoulder_body: int,
    *,
    base_qpos: npt.ArrayLike | None = None,
    seed: int = 0,
) -> float:
    """The largest shoulder-to-hand distance [m] over the arm joints' ranges.

    The distance at the joints' zero (a straight arm, for most models) and at
    :data:`REACH_SAMPLES` seeded random poses within the limits; the largest of them.

    Args:
        model: the compiled model.
        qpos_index: the arm joints' qpos indices.
        site: the hand site id.
        shoulder_body: the body whose origin is the shoulder centre.
        base_qpos: the pose of the other joints (default: ``qpos0``).
        seed: the random poses' seed.
    """
    data = mujoco.MjData(model)
    base = model.qpos0.copy() if base_qpos is None else np.array(base_qpos, dtype=np.float64)
    index = np.asarray(qpos_index, dtype=np.intp)
    lo, hi = _sampling_range(model, index)
    rng = np.random.default_rng(seed)
    candidates = [np.clip(np.zeros(len(index)), lo, hi)] + [rng.uniform(lo, hi) for _ in range(REACH_SAMPLES)]
    best = 0.0
    for q in candidates:
        data.qpos[:] = base
        data.qpos[index] = q
        mujoco.mj_kinematics(model, data)
        best = max(best, float(np.linalg.norm(data.site_xpos[site] - data.xpos[shoulder_body])))
    return best


def hand_jacobian_rank(
    model: mujoco.MjModel, dof_index: Sequence[int], qpos_index: Sequence[int], site: int, *, seed: int = 0
) -> int:
    """The largest rank of the hand site's position Jacobian over the arm joints, at random poses."""
    data = mujoco.MjData(model)
    lo, hi = _sampling_range(model, qpos_index)
    rng = np.random.default_rng(seed)
    jacp = np.zeros((3, model.nv))
    best = 0
    for _ in range(RANK_SAMPLES):
        data.qpos[:] = model.qpos0
        data.qpos[list(qpos_index)] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, None, site)
        best = max(best, int(np.linalg.matrix_rank(jacp[:, list(dof_index)], tol=1e-6)))
    return best


def _sampling_range(
    model: mujoco.MjModel, qpos_index: Sequence[int] | npt.NDArray[np.intp]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Where random poses are drawn: per qpos entry its joint's range, [-pi, pi] when unlimited."""
    jnt = [int(np.flatnonzero(model.jnt_qposadr == i)[0]) for i in qpos_index]
    limited = model.jnt_limited[jnt].astype(bool)
    lo = np.where(limited, model.jnt_range[jnt, 0], -math.pi)
    hi = np.where(limited, model.jnt_range[jnt, 1], math.pi)
    return lo, hi
