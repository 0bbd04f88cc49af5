"""The avatar as data: a compiled MuJoCo model plus its map.

- :mod:`.avatar_map`: the map (what the parts of a humanoid are), read from TOML;
- :mod:`.model`: :class:`Avatar` and :class:`JointSpec`, what every stage reads;
- :mod:`.loading`: the shipped avatar (:func:`load_avatar`) and any MJCF humanoid with a map
  (:func:`load_avatar_model`);
- :mod:`.kinematics`: measurements on a model (geom extents, arm reach, an arm's freedom);
- :mod:`.propose`: a map proposed from a model's joint and body names (``retarget avatar check``).

The shipped avatar is the first map; nothing outside this package names one of its joints.
"""

from retarget.avatar.avatar_map import BONES, SIDES, ArmMap, AvatarMap, HeadMap, JointIds, load_map
from retarget.avatar.loading import (
    ARM_DOFS,
    ARM_GEOMS,
    BODY_GEOMS,
    FACE_SKIN_GEOMS,
    HAND_GEOMS,
    HAND_POINT_SITES,
    HAND_SITES,
    arm_length,
    load_avatar,
    load_avatar_model,
    mirror_signs,
    shipped_map,
    shipped_map_for,
    world_rotation,
)
from retarget.avatar.model import PARTS, Avatar, JointSpec

__all__ = [
    "ARM_DOFS",
    "ARM_GEOMS",
    "BODY_GEOMS",
    "BONES",
    "FACE_SKIN_GEOMS",
    "HAND_GEOMS",
    "HAND_POINT_SITES",
    "HAND_SITES",
    "PARTS",
    "SIDES",
    "ArmMap",
    "Avatar",
    "AvatarMap",
    "HeadMap",
    "JointIds",
    "JointSpec",
    "arm_length",
    "load_avatar",
    "load_avatar_model",
    "load_map",
    "mirror_signs",
    "shipped_map",
    "shipped_map_for",
    "world_rotation",
]
