"""Export the avatar's motion to formats other tools read: BVH for Blender and MotionBuilder.

:func:`write_bvh` writes qpos poses as a BVH file (conventions in :mod:`retarget.export.bvh`).
Nothing in the package reads BVH; the tests read the files back with their own independent parser
(``tests/bvh_oracle.py``).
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
