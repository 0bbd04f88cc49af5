"""Closed-form arm poses that put the hand on a target: seeds for escaping IK local minima.

With the wrist straight, the palm site lies on the forearm axis, so the arm is a spherical
shoulder + revolute elbow chain: the elbow angle follows from the shoulder-target distance (law
of cosines) and the elbow may sit anywhere on a circle around the shoulder-target line (the swivel
angle). For each swivel angle we build the upper arm's orientation and decompose it into the
avatar's shoulder angles (flexion about -x, then abduct about -y, then twisting about -z), with
scipy's :class:`~scipy.spatial.transform.Rotation` (intrinsic "XYZ": R = Rx(a) @ Ry(b) @ Rz(c)).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation


def arm_seeds(
    target_from_shoulder: npt.ArrayLike,
    *,
    upper_arm_m: float,
    forearm_m: float,
    n_swivel: int = 8,
) -> list[tuple[float, float, float, float]]:
    """Shoulder and elbow angles that reach a target, for ``n_swivel`` elbow positions.

    Args:
        target_from_shoulder: (3,) target minus shoulder centre, world axes [m].
        upper_arm_m: shoulder to elbow [m].
        forearm_m: elbow to palm site with the wrist straight [m].
        n_swivel: elbow positions tried around the shoulder-target axis.

    Returns:
        (shoulder_flexion, shoulder_abduct, shoulder_twisting, elbow_flexion) [rad] per seed; the
        caller checks them against the joint limits.
    """
    p = np.asarray(target_from_shoulder, dtype=np.float64)
    L1, L2 = upper_arm_m, forearm_m
    r = float(np.clip(np.linalg.norm(p), abs(L1 - L2) + 1e-6, L1 + L2 - 1e-6))
    direction = p / max(float(np.linalg.norm(p)), 1e-9)
    cos_elbow = (r * r - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    elbow = float(np.arccos(np.clip(cos_elbow, -1.0, 1.0)))  # 0 = straight
    # Angle at the shoulder between the target line and the upper arm.
    cos_shoulder = (L1 * L1 + r * r - L2 * L2) / (2.0 * L1 * r)
    alpha = float(np.arccos(np.clip(cos_shoulder, -1.0, 1.0)))
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)
    frames = []
    for k in range(n_swivel):
        phi = 2.0 * np.pi * k / n_swivel
        radial = np.cos(phi) * e1 + np.sin(phi) * e2
        elbow_dir = np.cos(alpha) * direction + np.sin(alpha) * radial
        elbow_pos = L1 * elbow_dir
        z_axis = -elbow_dir  # the upper arm hangs along -z of its frame
        forearm = p - elbow_pos
        perpendicular = forearm - np.dot(forearm, elbow_dir) * elbow_dir
        if np.linalg.norm(perpendicular) < 1e-9:  # straight arm: any bending plane
            perpendicular = radial - np.dot(radial, elbow_dir) * elbow_dir
        y_axis = -perpendicular / np.linalg.norm(perpendicular)  # the elbow bends towards -y
        x_axis = np.cross(y_axis, z_axis)
        frames.append(np.column_stack([x_axis, y_axis, z_axis]))
    # At the gimbal lock (b = +-90 deg) scipy puts the whole of a + c into a: still a seed.
    angles = Rotation.from_matrix(np.array(frames)).as_euler("XYZ", suppress_warnings=True)
    seeds = []
    for a, b, c in angles.tolist():
        # R = Rx(a)Ry(b)Rz(c) = Rx(a + pi)Ry(pi - b)Rz(c + pi): both branches are seeds.
        for aa, bb, cc in ((a, b, c), (a + np.pi, np.pi - b, c + np.pi)):
            aa, bb, cc = (float((v + np.pi) % (2.0 * np.pi) - np.pi) for v in (aa, bb, cc))
            seeds.append((-aa, -bb, -cc, elbow))
    return seeds


def swivel_elbows(
    target_from_shoulder: npt.ArrayLike,
    *,
    upper_arm_m: float,
    forearm_m: float,
    n_swivel: int = 8,
) -> npt.NDArray[np.float64]:
    """Elbow positions (relative to the shoulder) that put a two-segment arm's hand on a target.

    The elbow lies on a circle around the shoulder-target line (law of cosines, the target moved
    within reach); ``n_swivel`` points spread over that circle.

    Args:
        target_from_shoulder: (3,) target minus shoulder centre [m].
        upper_arm_m: shoulder to elbow [m].
        forearm_m: elbow to hand point with the wrist straight [m].
        n_swivel: elbow positions.

    Returns:
        (n_swivel, 3) elbow positions from the shoulder [m].
    """
    p = np.asarray(target_from_shoulder, dtype=np.float64)
    L1, L2 = upper_arm_m, forearm_m
    r = float(np.clip(np.linalg.norm(p), abs(L1 - L2) + 1e-6, L1 + L2 - 1e-6))
    direction = p / max(float(np.linalg.norm(p)), 1e-9)
    alpha = float(np.arccos(np.clip((L1 * L1 + r * r - L2 * L2) / (2.0 * L1 * r), -1.0, 1.0)))
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)
    phi = 2.0 * np.pi * np.arange(n_swivel) / n_swivel
    radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    return L1 * (np.cos(alpha) * direction + np.sin(alpha) * radial)
