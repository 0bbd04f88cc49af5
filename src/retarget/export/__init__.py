"""Export the avatar's motion to formats other tools read: BVH for Blender and MotionBuilder.

:func:`write_bvh` writes qpos poses as a BVH file (conventions in :mod:`retarget.export.bvh`);
:func:`~retarget.export.bvh_target.read_target_skeleton` reads a user's skeleton
(``--bvh-skeleton``) and writes the motion on it. The tests read every file back with their own
parser (``tests/bvh_oracle.py``), written independently of the package's reader
(:mod:`retarget.export.bvh_reader`).
"""

from __future__ import annotations

from retarget.exceptions import BvhError, BvhFormatError
from retarget.export.bvh import (
    MJCF_TO_BVH,
    ROOT_NAME,
    ROTATION_ORDERS,
    UNITS,
    BvhSkeleton,
    SkeletonJoint,
    bvh_skeleton,
    euler_angles_deg,
    write_bvh,
)

__all__ = [
    "MJCF_TO_BVH",
    "ROOT_NAME",
    "ROTATION_ORDERS",
    "UNITS",
    "BvhError",
    "BvhFormatError",
    "BvhSkeleton",
    "SkeletonJoint",
    "bvh_skeleton",
    "euler_angles_deg",
    "write_bvh",
]
