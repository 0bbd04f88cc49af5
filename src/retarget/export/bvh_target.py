"""The avatar's motion on the user's own skeleton: ``--bvh-skeleton FILE.bvh``.

``animation.bvh`` is written on the given file's hierarchy, joint names, rest offsets and channel
layout (its rotation order per joint, position channels where it has them), retargeted from the
avatar's motion. The skeleton's joints are matched to humanoid bones (:mod:`.bvh_names`: Mixamo,
CMU, Biovision, Bandai Namco, Second Life names, or a user map) and the avatar's bodies to the same
bones through its map's ``[bones]``. Per frame:

1. **Frames.** Both skeletons get a body frame (left, up, forward): the avatar's from the world
   convention, the skeleton's from its reference pose (up from the hips to the neck, left from the
   right to the left upper arm).
2. **Reference pose.** The skeleton's rest directions come from its reference pose: its zero pose
   (all channels 0: the T-pose or A-pose the offsets draw) when that stands upright, else its first
   frame (Bandai Namco's zero pose lays every bone along +X and its frames turn them upright).
3. **Bones.** Each bone the two share turns from its reference pose as the avatar's turns from its
   rest: ``G = W G_ref`` with ``W = C D A^-1 C^-1``, ``D`` the avatar body's rotation since rest
   (body-frame axes), ``A`` the smallest rotation from the avatar's rest direction of the bone to the
   skeleton's (an arm hanging in one, horizontal in the other), ``C`` the skeleton's body frame.
   Twist is carried: the forearm's pronation is the avatar's.
4. **Arms.** The proportions differ (upper arm to forearm), so turning the bones alone puts the
   wrist off by up to twice the length difference. Per side, with ``s`` the skeleton's arm length
   (shoulder to elbow to wrist) over the avatar's, the upper arm and forearm directions are chosen
   to put the elbow and the wrist nearest (least squares) to the shoulder plus ``s`` times the
   avatar's elbow and wrist offsets from its shoulder; the two bones are swung onto those directions
   (their twist kept). Shoulder-relative elbow and wrist positions follow the avatar's, scaled.
5. Other joints (fingers, twist joints, legs the avatar lacks) keep their reference rotation
   relative to their parent. The root stays where the file's first frame has it.

Rotations are written as Euler angles in each joint's own channel order, continuous from frame to
frame (:func:`~retarget.export.bvh.euler_angles_deg`); non-root position channels repeat the
file's first frame (Bandai Namco's repeat their OFFSETs).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from retarget.avatar import Avatar
from retarget.exceptions import BvhError
from retarget.export.bvh import MJCF_TO_BVH, check_fps, euler_angles_deg, hierarchy_lines, write_bvh_file
from retarget.export.bvh_names import read_name_map, recognise
from retarget.export.bvh_reader import BvhFile, read_bvh_file

logger = logging.getLogger(__name__)

#: The avatar's world axes as body-frame axes (left, up, forward) in columns: x, z, -y (the BVH
#: export's axis change, transposed).
AVATAR_BODY_FRAME = MJCF_TO_BVH.T
#: Per bone, the bones whose joint its direction points at (the first present in both skeletons).
NEXT_BONES = {
    "Hips": ("Spine", "Chest", "UpperChest", "Neck", "Head"),
    "Spine": ("Chest", "UpperChest", "Neck", "Head"),
    "Chest": ("UpperChest", "Neck", "Head"),
    "UpperChest": ("Neck", "Head"),
    "Neck": ("Head",),
    **{f"{side}Shoulder": (f"{side}UpperArm",) for side in ("Left", "Right")},
    **{f"{side}UpperArm": (f"{side}LowerArm",) for side in ("Left", "Right")},
    **{f"{side}LowerArm": (f"{side}Hand",) for side in ("Left", "Right")},
    **{f"{side}UpperLeg": (f"{side}LowerLeg",) for side in ("Left", "Right")},
    **{f"{side}LowerLeg": (f"{side}Foot",) for side in ("Left", "Right")},
    **{f"{side}Foot": (f"{side}Toes",) for side in ("Left", "Right")},
}
#: Bones without a next bone point this way (body frame), or at their hand (``"hand"``).
LEAF_DIRECTIONS = {
    "Head": (0.0, 1.0, 0.0),
    "LeftHand": "hand",
    "RightHand": "hand",
    "LeftToes": (0.0, 0.0, 1.0),
    "RightToes": (0.0, 0.0, 1.0),
    "LeftEye": (0.0, 0.0, 1.0),
    "RightEye": (0.0, 0.0, 1.0),
    "Jaw": (0.0, 0.0, 1.0),
    "LeftFoot": (0.0, 0.0, 1.0),
    "RightFoot": (0.0, 0.0, 1.0),
}
#: The zero pose is the reference when its up (hips to neck) is within this of the file's +Y [deg].
UPRIGHT_DEG = 30.0
_DECIMALS = 6
_ARM_ITERATIONS = 12


def _unit(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12)


def swing(a: npt.ArrayLike, b: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The smallest rotations taking unit directions ``a`` to ``b`` (..., 3) -> (..., 3, 3)."""
    a, b = _unit(np.asarray(a, dtype=np.float64)), _unit(np.asarray(b, dtype=np.float64))
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis, axis=-1)
    cos = np.sum(a * b, axis=-1)
    # opposite directions: half a turn about any axis perpendicular to a
    helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    fallback = _unit(np.cross(a, helper))
    axis = np.where(
        (sin < 1e-12)[..., None],
        np.where((cos < 0)[..., None], fallback, 0.0),
        axis / np.maximum(sin, 1e-300)[..., None],
    )
    rotvec = axis * np.arctan2(sin, cos)[..., None]
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*rotvec.shape[:-1], 3, 3)


@dataclass(frozen=True, eq=False)
class TargetSkeleton:
    """A user's BVH skeleton and how the avatar's bones land on it (see the module docstring).

    Use :func:`read_target_skeleton`.

    Attributes:
        file: the parsed BVH.
        convention: the recognised naming convention, or ``"user map"``.
        bones: humanoid bone -> joint index in :attr:`file`.
        reference: ``"zero"`` or ``"first-frame"``: the pose the rest directions come from.
        reference_positions: (n, 3) joint positions in the reference pose [file unit].
        reference_rotations: (n, 3, 3) joint rotations in the reference pose (BVH world axes).
        body_frame: (3, 3) the skeleton's (left, up, forward) axes in BVH world axes, as columns.
    """

    file: BvhFile
    convention: str
    bones: dict[str, int]
    reference: str
    reference_positions: npt.NDArray[np.float64] = field(repr=False)
    reference_rotations: npt.NDArray[np.float64] = field(repr=False)
    body_frame: npt.NDArray[np.float64] = field(repr=False)

    def arm_length(self, side: str) -> float:
        """Upper arm plus forearm [file unit] of ``"left"``/``"right"`` in the reference pose."""
        p = self.reference_positions
        s = side.capitalize()
        upper, lower, hand = (self.bones[f"{s}{b}"] for b in ("UpperArm", "LowerArm", "Hand"))
        return float(np.linalg.norm(p[lower] - p[upper]) + np.linalg.norm(p[hand] - p[lower]))

    def describe(self) -> str:
        """One line for the user: which names were recognised, which pose is the reference."""
        return (
            f"{self.file.path.name}: {len(self.file.nodes)} joints, {self.convention} names, "
            f"{len(self.bones)} bones matched, reference: {self.reference.replace('-', ' ')} pose"
        )

    # -- retargeting ----------------------------------------------------------------------------

    def frames(self, avatar: Avatar, poses: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The MOTION rows of the avatar's ``poses`` on this skeleton.

        Args:
            avatar: the avatar the poses are of.
            poses: (n_frames, nq) qpos [rad, m].

        Returns:
            (n_frames, n_channels) channel values [file unit, deg], in the file's column order.

        Raises:
            BvhError: bad poses, or the avatar's map names no bones for the arms.
        """
        q = np.asarray(poses, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != avatar.model.nq or len(q) < 1 or not np.all(np.isfinite(q)):
            raise BvhError(
                f"poses must be a finite (n_frames >= 1, {avatar.model.nq}) qpos array, got {q.shape}"
            )
        globals_ = self.global_rotations(avatar, q)
        nodes = self.file.nodes
        row = self.file.frames[0]
        out = np.zeros((len(q), self.file.frames.shape[1]))
        for i, node in enumerate(nodes):
            local = (
                globals_[:, i]
                if node.parent is None
                else np.swapaxes(globals_[:, node.parent], -1, -2) @ globals_[:, i]
            )
            order = node.rotation_order
            angles = euler_angles_deg(local, order) if len(order) == 3 else None
            r = 0
            for k, channel in enumerate(node.channels):
                column = node.column + k
                if channel.endswith("position"):
                    out[:, column] = row[column]
                elif angles is not None:
                    out[:, column] = angles[:, r]
                    r += 1
        return out

    def global_rotations(self, avatar: Avatar, poses: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n_frames, n_joints, 3, 3) every joint's rotation in the BVH world (see the module docstring)."""
        source = _SourceMotion(avatar, poses)
        nodes = self.file.nodes
        n = len(poses)
        ref_rot = self.reference_rotations
        C = self.body_frame
        node_bone = {index: bone for bone, index in self.bones.items()}
        common = {bone for bone in self.bones if bone in source.bones}
        align = {bone: self._rest_alignment(bone, source, common) for bone in common}
        arms = {
            side: self._arm_targets(side, source) for side in ("Left", "Right") if self._has_arm(side, source)
        }
        G = np.zeros((n, len(nodes), 3, 3))
        for i, node in enumerate(nodes):
            bone = node_bone.get(i)
            if len(node.rotation_order) < 3:  # a joint that cannot turn follows its parent
                G[:, i] = np.eye(3) if node.parent is None else G[:, node.parent]
            elif bone in common:
                D = AVATAR_BODY_FRAME.T @ source.delta(bone) @ AVATAR_BODY_FRAME
                W = C @ D @ align[bone].T @ C.T
                G[:, i] = W @ ref_rot[i]
            elif node.parent is None:
                G[:, i] = ref_rot[i]
            else:
                G[:, i] = G[:, node.parent] @ (ref_rot[node.parent].T @ ref_rot[i])
            side = bone[:-8] if bone and bone.endswith(("UpperArm", "LowerArm")) else None
            if side is not None and bone is not None and side in arms:
                G[:, i] = self._swing_arm(side, bone, i, G[:, i], arms[side])
        return G

    def _has_arm(self, side: str, source: _SourceMotion) -> bool:
        names = [f"{side}{b}" for b in ("UpperArm", "LowerArm", "Hand")]
        return all(b in self.bones and b in source.bones for b in names)

    def _next_point(self, bone: str, common: set[str]) -> tuple[int | None, npt.NDArray[np.float64] | None]:
        """The skeleton joint (or direction) a bone points at in the reference pose."""
        for following in NEXT_BONES.get(bone, ()):
            if following in common:
                return self.bones[following], None
        leaf = LEAF_DIRECTIONS.get(bone)
        if leaf == "hand":
            i = self.bones[bone]
            children = [k for k, node in enumerate(self.file.nodes) if node.parent == i]
            if children:
                return None, np.mean(self.reference_positions[children], axis=0) - self.reference_positions[i]
            node = self.file.nodes[i]
            if node.end_site is not None:
                return None, self.reference_rotations[i] @ node.end_site
            lower = self.bones.get(bone.replace("Hand", "LowerArm"))
            if lower is not None:
                return None, self.reference_positions[i] - self.reference_positions[lower]
            return None, None
        return None, None if leaf is None else self.body_frame @ np.array(leaf)

    def _rest_alignment(self, bone: str, source: _SourceMotion, common: set[str]) -> npt.NDArray[np.float64]:
        """The smallest rotation from the avatar's rest direction of ``bone`` to the skeleton's.

        In body-frame axes.
        """
        target, direction = self._next_point(bone, common)
        i = self.bones[bone]
        if target is not None:
            direction = self.reference_positions[target] - self.reference_positions[i]
        src = source.rest_direction(bone, common)
        if direction is None or src is None or np.linalg.norm(direction) < 1e-9:
            return np.eye(3)
        return swing(src, self.body_frame.T @ direction)

    def _arm_targets(self, side: str, source: _SourceMotion) -> dict[str, npt.NDArray[np.float64]]:
        """Per frame, the elbow and wrist offsets from the shoulder wanted on the skeleton [file unit]."""
        scale = self.arm_length(side.lower()) / source.arm_length(side)
        shoulder, elbow, wrist = (source.position(f"{side}{b}") for b in ("UpperArm", "LowerArm", "Hand"))
        to_target = self.body_frame @ AVATAR_BODY_FRAME.T
        p = self.reference_positions
        upper, lower, hand = (self.bones[f"{side}{b}"] for b in ("UpperArm", "LowerArm", "Hand"))
        L1, L2 = float(np.linalg.norm(p[lower] - p[upper])), float(np.linalg.norm(p[hand] - p[lower]))
        a = scale * (elbow - shoulder) @ to_target.T
        b = scale * (wrist - shoulder) @ to_target.T
        u1 = _unit(a)
        u2 = _unit(b - a)
        for _ in range(_ARM_ITERATIONS):  # least squares over the two directions, alternately
            u1 = _unit(a + b - L2 * u2)
            u2 = _unit(b - L1 * u1)
        return {"UpperArm": u1, "LowerArm": u2}

    def _swing_arm(
        self,
        side: str,
        bone: str,
        index: int,
        rotation: npt.NDArray[np.float64],
        wanted: dict[str, npt.NDArray[np.float64]],
    ) -> npt.NDArray[np.float64]:
        """``rotation`` swung so that the bone points where :meth:`_arm_targets` wants it."""
        child = self.bones[f"{side}LowerArm" if bone.endswith("UpperArm") else f"{side}Hand"]
        p, R = self.reference_positions, self.reference_rotations
        bone_local = R[index].T @ (p[child] - p[index])
        current = rotation @ bone_local
        return swing(current, wanted[bone[len(side) :]]) @ rotation

    # -- writing --------------------------------------------------------------------------------

    def write(self, avatar: Avatar, poses: npt.ArrayLike, path: str | Path, *, fps: float) -> Path:
        """Write ``poses`` as a BVH on this skeleton (atomically; mode 0644).

        Raises:
            BvhError: bad poses or frame rate.
        """
        check_fps(fps)
        frames = self.frames(avatar, poses)
        path = write_bvh_file(path, self.hierarchy_lines(), frames, [_DECIMALS] * frames.shape[1], fps)
        logger.info("wrote %s on %s", path, self.describe())
        return path

    def hierarchy_lines(self) -> list[str]:
        """The HIERARCHY section: the file's joints, offsets, channels and End Sites."""
        joints = [(n.name, n.parent, n.offset, n.channels, n.end_site) for n in self.file.nodes]
        return hierarchy_lines(joints, _DECIMALS)


class _SourceMotion:
    """The avatar's bones over the poses: rotations since rest, positions, rest directions."""

    def __init__(self, avatar: Avatar, poses: npt.NDArray[np.float64]) -> None:
        self.avatar = avatar
        model = avatar.model
        self.bones = {bone: avatar.body_id(body) for bone, body in avatar.map.bones.items()}
        ids = list(self.bones.values())
        data = mujoco.MjData(model)
        self._rot = np.zeros((len(poses), len(ids), 3, 3))
        self._pos = np.zeros((len(poses), len(ids), 3))
        for f, q in enumerate(poses):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            self._rot[f] = data.xmat[ids].reshape(-1, 3, 3)
            self._pos[f] = data.xpos[ids]
        rest = avatar.new_data()
        self._rest_rot = rest.xmat[ids].reshape(-1, 3, 3)
        self._rest_pos = rest.xpos[ids].copy()
        self._hand = {
            side: rest.site_xpos[model.site(avatar.hand_site(side.lower())).id].copy()
            for side in ("Left", "Right")
        }
        self._column = {bone: k for k, bone in enumerate(self.bones)}

    def delta(self, bone: str) -> npt.NDArray[np.float64]:
        """(n, 3, 3) the bone's rotation since rest, world axes."""
        k = self._column[bone]
        return self._rot[:, k] @ self._rest_rot[k].T

    def position(self, bone: str) -> npt.NDArray[np.float64]:
        """(n, 3) the bone's joint position [m], world."""
        return self._pos[:, self._column[bone]]

    def arm_length(self, side: str) -> float:
        """Upper arm plus forearm at rest [m] (``side``: ``"Left"``/``"Right"``)."""
        p = [self._rest_pos[self._column[f"{side}{b}"]] for b in ("UpperArm", "LowerArm", "Hand")]
        return float(np.linalg.norm(p[1] - p[0]) + np.linalg.norm(p[2] - p[1]))

    def rest_direction(self, bone: str, common: set[str]) -> npt.NDArray[np.float64] | None:
        """The bone's direction at rest, body-frame axes (see :data:`NEXT_BONES`)."""
        start = self._rest_pos[self._column[bone]]
        for following in NEXT_BONES.get(bone, ()):
            if following in common:
                return AVATAR_BODY_FRAME.T @ (self._rest_pos[self._column[following]] - start)
        leaf = LEAF_DIRECTIONS.get(bone)
        if leaf == "hand":
            return AVATAR_BODY_FRAME.T @ (self._hand[bone[:-4]] - start)
        return None if leaf is None else np.array(leaf, dtype=np.float64)


def read_target_skeleton(path: str | Path, *, name_map: str | Path | None = None) -> TargetSkeleton:
    """Read ``--bvh-skeleton FILE.bvh``: its joints, their bones, its reference pose and body frame.

    Args:
        path: the BVH file.
        name_map: a TOML name map (see :mod:`.bvh_names`); default: recognise the names.

    Raises:
        BvhFormatError: the file is malformed.
        ConfigError: the names are not recognised, or the name map is bad.
        BvhError: the skeleton has no usable arms (zero-length bones).
    """
    bvh = read_bvh_file(path)
    reference = None
    if name_map is not None:
        names, reference = read_name_map(name_map, bvh.names)
        convention = "user map"
    else:
        convention, names = recognise(bvh.names)
    index = {name: k for k, name in enumerate(bvh.names)}
    bones = {bone: index[name] for bone, name in names.items()}
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        zero_pos, zero_rot = bvh.pose(None)
        first_pos, first_rot = bvh.pose(0)
    if not (np.all(np.isfinite(zero_pos)) and np.all(np.isfinite(first_pos))):
        raise BvhError(
            f"{bvh.path}: its joint positions overflow (OFFSETs or position channels too large to add up)"
        )
    if reference is None:
        reference = "zero" if _upright(zero_pos, bones) else "first-frame"
    if reference == "zero":
        ref_pos, ref_rot = zero_pos, zero_rot
        ref_pos = ref_pos + (first_pos[0] - ref_pos[0])  # the root where the first frame has it
    else:
        ref_pos, ref_rot = first_pos, first_rot
    frame = _body_frame(ref_pos, bones, bvh)
    skeleton = TargetSkeleton(bvh, convention, bones, reference, ref_pos, ref_rot, frame)
    for side in ("left", "right"):
        if skeleton.arm_length(side) <= 0:
            raise BvhError(f"{bvh.path}: the {side} arm has no length in its reference pose")
    logger.info("BVH skeleton %s", skeleton.describe())
    return skeleton


def _up_vector(positions: npt.NDArray[np.float64], bones: dict[str, int]) -> npt.NDArray[np.float64]:
    top = next((bones[b] for b in ("Neck", "Head", "UpperChest", "Chest") if b in bones), None)
    if top is None:
        left, right = bones["LeftUpperArm"], bones["RightUpperArm"]
        return 0.5 * (positions[left] + positions[right]) - positions[bones["Hips"]]
    return positions[top] - positions[bones["Hips"]]


def _upright(positions: npt.NDArray[np.float64], bones: dict[str, int]) -> bool:
    up = _unit(_up_vector(positions, bones))
    return bool(np.degrees(np.arccos(np.clip(up[1], -1.0, 1.0))) < UPRIGHT_DEG)


def _body_frame(
    positions: npt.NDArray[np.float64], bones: dict[str, int], bvh: BvhFile
) -> npt.NDArray[np.float64]:
    up = _unit(_up_vector(positions, bones))
    left = positions[bones["LeftUpperArm"]] - positions[bones["RightUpperArm"]]
    left = left - (left @ up) * up
    if np.linalg.norm(left) < 1e-9:
        raise BvhError(f"{bvh.path}: the upper arms are on the spine's line; no left-right axis")
    left = _unit(left)
    return np.column_stack([left, up, np.cross(left, up)])
