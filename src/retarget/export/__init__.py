"""Export the avatar's motion to formats other tools read: BVH for Blender and MotionBuilder.

:func:`write_bvh` writes qpos poses as a BVH file (conventions in :mod:`retarget.export.bvh`);
:func:`read_bvh` reads any BVH file back, with :meth:`BvhMotion.forward_kinematics` for the joint
positions.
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
from retarget.export.bvh_read import BvhJoint, BvhMotion, parse_bvh, read_bvh

__all__ = [
    "MJCF_TO_BVH",
    "ROOT_NAME",
    "ROTATION_ORDERS",
    "UNITS",
    "BvhError",
    "BvhFormatError",
    "BvhJoint",
    "BvhMotion",
    "BvhSkeleton",
    "SkeletonJoint",
    "bvh_skeleton",
    "euler_angles_deg",
    "parse_bvh",
    "read_bvh",
    "write_bvh",
]
