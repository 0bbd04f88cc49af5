"""Write the avatar's skeleton and motion as a BVH (Biovision Hierarchy) file for Blender, MotionBuilder.

Conventions, and why:

- **Hierarchy.** One BVH joint per MuJoCo body whose hinges carry BAPs (the body skeleton), named
  after the H-Anim joint at its origin (the common prefix of its MuJoCo joint names:
  ``r_elbow_flexion``, ``r_elbow_twisting`` -> ``r_elbow``), so a BAP name points at its BVH joint.
  The ROOT is the pelvis body (``sacrum``), named ``HumanoidRoot`` as in H-Anim. The face rig
  (eyeballs, eyelids, eyebrows, lips, and the jaw) is left out: its motion is carried by FAP files,
  body retargeting tools have no slot for it, and a jaw under the skull would make the head bone
  point at the chin in Blender. A body without joints between two exported ones would be folded
  into its child's OFFSET (the avatar has none: every body from ``l3`` to the hands has joints).
  :attr:`SkeletonJoint.body` gives each joint's body.
- **End Sites** close each chain at a leaf body: on the line from the body's origin towards its
  own site (the palm centre ``r_hand``/``l_hand`` for the hands), else along the direction from its
  parent joint (up, for the head), at the farthest reach of the body's own geoms along that line
  (the fingertips, the top of the hair).
- **Axes.** BVH is Y-up; we write X = the avatar's left, Y = up, Z = forward (it faces +Z), the
  common convention of BVH files and what Blender's importer turns into Blender's front view with
  its default options (``axis_forward="-Z"``, ``axis_up="Y"``). MJCF has x = left, y = backwards,
  z = up, so BVH (X, Y, Z) = (x, z, -y), and Blender's world after a default import equals the
  MJCF world.
- **Units.** Centimetres by default (``unit="cm"``): the unit of nearly every BVH in circulation
  (CMU, Bandai Namco, Mixamo) and MotionBuilder's native unit. ``unit="m"`` writes metres, which
  Blender imports at scale 1. Import a cm file into Blender with ``global_scale=0.01``.
- **Rest pose** (all channels 0) = MuJoCo's ``qpos0`` = the H-Anim default posture (every BAP 0):
  every joint frame is aligned with the BVH axes there, as BVH requires. The ROOT's OFFSET is
  0 0 0 and its position channels hold the pelvis' world position (constant: the avatar's pelvis
  is fixed), so tools that add OFFSET and position and tools that replace one with the other
  (Blender) agree.
- **Rotations.** A joint's rotation is the product of its hinge rotations in kinematic order, about
  their axes at rest, in BVH axes. It is written as Euler angles [deg] in one fixed channel order
  for every joint, by default ``Xrotation Yrotation Zrotation`` (R = Rx @ Ry @ Rz; channels apply in
  the order listed, intrinsic). This order is the avatar's own kinematic order for the spine, neck
  and head (tilt about X, torsion about Y, roll about Z), so those channels *are* the joint angles
  (BAPs); its gimbal singularity (Y = +-90 deg) lies at the limit of upper-arm and forearm twist.
  Biovision's ``Z X Y`` (``rotation_order="ZXY"``) locks at 90 deg of shoulder flexion, an arm
  pointing forward, which is a common pose. Angles are kept continuous from frame to frame: of the
  two equivalent Euler solutions, unwrapped by 360 deg, the one closest to the previous frame is
  written; at the singularity the first angle is held and the third takes the whole rotation.
  Hinge rotations come from scipy's :class:`~scipy.spatial.transform.Rotation`; the Euler angles
  are read off the matrix here, not with ``Rotation.as_euler``: within 1e-7 rad of the
  singularity that sets the third angle to 0 (a jump of the first and third channels where the
  motion is smooth), where this module's rule keeps them continuous to 1e-9 rad.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from retarget.atomic import write_text_atomic
from retarget.avatar import Avatar
from retarget.avatar.kinematics import geom_support, subtree_bodies
from retarget.exceptions import AvatarError, BvhError

logger = logging.getLogger(__name__)

#: The rotation orders a BVH can list (channel order = order of application, intrinsic).
ROTATION_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
#: Length units a BVH can be written in, with metres -> unit factors.
UNITS = {"cm": 100.0, "m": 1.0}
#: The ROOT's name (H-Anim's name for the joint at the pelvis).
ROOT_NAME = "HumanoidRoot"
#: MJCF world axes -> BVH axes: (X, Y, Z) = (x, z, -y).
MJCF_TO_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_AXES = "XYZ"
_GIMBAL_COS = 1e-9  # |cos(middle angle)| below this: a singular frame
_DECIMALS = {"cm": 6, "m": 8}  # both 1e-8 m; angles get 6 decimals [deg]
_ANGLE_DECIMALS = 6


@dataclass(frozen=True, eq=False)
class SkeletonJoint:
    """One BVH joint of the avatar's skeleton.

    Attributes:
        name: the BVH joint name (H-Anim joint name, ``HumanoidRoot`` for the root).
        body: the MuJoCo body it moves.
        parent: index of the parent in :attr:`BvhSkeleton.joints`, ``None`` for the root.
        offset: (3,) position relative to the parent at rest [unit, BVH axes].
        end_site: (3,) End Site offset [unit, BVH axes], or ``None`` where children continue the chain.
        qpos_indices: qpos indices of the body's hinges, in kinematic order.
        axes: (n_hinges, 3) the hinges' unit axes at rest [BVH axes].
    """

    name: str
    body: str
    parent: int | None
    offset: npt.NDArray[np.float64] = field(repr=False)
    end_site: npt.NDArray[np.float64] | None = field(repr=False)
    qpos_indices: tuple[int, ...]
    axes: npt.NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True, eq=False)
class BvhSkeleton:
    """The avatar's skeleton as a BVH hierarchy; turns qpos poses into BVH frames.

    Use :func:`bvh_skeleton` rather than constructing one directly.

    Attributes:
        joints: the joints in BVH (depth-first) order, root first.
        root_position: (3,) the root's world position [unit, BVH axes].
        unit: ``"cm"`` or ``"m"``.
        rotation_order: the rotation channels' axes in order, e.g. ``"XYZ"``.
        nq: the avatar's qpos length.
        qpos0: (nq,) the pose written as all-zero rotations (MuJoCo's ``qpos0``) [rad, m].
    """

    joints: tuple[SkeletonJoint, ...]
    root_position: npt.NDArray[np.float64] = field(repr=False)
    unit: str
    rotation_order: str
    nq: int
    qpos0: npt.NDArray[np.float64] = field(repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        """BVH joint names in file order."""
        return tuple(j.name for j in self.joints)

    def joint_for_body(self, body: str) -> SkeletonJoint:
        """The BVH joint that moves MuJoCo body ``body``.

        Raises:
            BvhError: the body is not in the skeleton; the message lists those that are.
        """
        for joint in self.joints:
            if joint.body == body:
                return joint
        raise BvhError(
            f"body {body!r} is not in the BVH skeleton; its bodies: {[j.body for j in self.joints]}"
        )

    def channel_names(self, index: int) -> tuple[str, ...]:
        """The channels of joint ``index`` in file order."""
        rotations = tuple(f"{axis}rotation" for axis in self.rotation_order)
        if self.joints[index].parent is None:
            return ("Xposition", "Yposition", "Zposition", *rotations)
        return rotations

    @property
    def n_channels(self) -> int:
        """Channels per frame."""
        return sum(len(self.channel_names(i)) for i in range(len(self.joints)))

    def local_rotations(self, poses: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Each joint's rotation relative to its parent [BVH axes].

        Args:
            poses: (n_frames, nq) qpos [rad, m].

        Returns:
            (n_frames, n_joints, 3, 3) rotations (parent from joint).
        """
        q = self._check_poses(poses) - self.qpos0
        out = np.broadcast_to(np.eye(3), (q.shape[0], len(self.joints), 3, 3)).copy()
        for index, joint in enumerate(self.joints):
            for qpos_index, axis in zip(joint.qpos_indices, joint.axes, strict=True):
                hinge = Rotation.from_rotvec(q[:, qpos_index, None] * axis).as_matrix()
                out[:, index] = out[:, index] @ hinge
        return out

    def frames(self, poses: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The BVH MOTION rows of ``poses``.

        Args:
            poses: (n_frames, nq) qpos [rad, m].

        Returns:
            (n_frames, n_channels) channel values [unit, deg], Euler angles continuous over frames.
        """
        rotations = self.local_rotations(poses)
        columns = []
        for index, joint in enumerate(self.joints):
            if joint.parent is None:
                columns.append(np.broadcast_to(self.root_position, (rotations.shape[0], 3)))
            columns.append(euler_angles_deg(rotations[:, index], self.rotation_order))
        return np.concatenate(columns, axis=1)

    def hierarchy_lines(self) -> list[str]:
        """The HIERARCHY section, one string per line."""
        joints = [
            (j.name, j.parent, j.offset, self.channel_names(i), j.end_site) for i, j in enumerate(self.joints)
        ]
        return hierarchy_lines(joints, _DECIMALS[self.unit])

    def _check_poses(self, poses: npt.ArrayLike) -> npt.NDArray[np.float64]:
        q = np.asarray(poses, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.nq or q.shape[0] < 1:
            raise BvhError(f"poses must be an (n_frames >= 1, {self.nq}) qpos array, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            bad = np.argwhere(~np.isfinite(q))[0]
            raise BvhError(f"poses must be finite; frame {bad[0]}, qpos[{bad[1]}] is {q[tuple(bad)]}")
        return q


def bvh_skeleton(avatar: Avatar, *, unit: str = "cm", rotation_order: str = "XYZ") -> BvhSkeleton:
    """The avatar's skeleton as a BVH hierarchy (conventions: module docstring).

    Args:
        avatar: the loaded avatar.
        unit: length unit of the file, ``"cm"`` or ``"m"``.
        rotation_order: the rotation channels' axes in order (applied in that order, intrinsic).

    Raises:
        BvhError: unknown unit or rotation order.
        AvatarError: the MJCF has a skeleton the BVH cannot express (a slide joint on a skeleton
            body, a moving body left out between two exported ones, several roots); the message
            names the body.
    """
    if unit not in UNITS:
        raise BvhError(f"unknown BVH unit {unit!r}; units: {sorted(UNITS)}")
    if rotation_order not in ROTATION_ORDERS:
        raise BvhError(f"unknown rotation order {rotation_order!r}; orders: {list(ROTATION_ORDERS)}")
    model, scale = avatar.model, UNITS[unit]
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    hinges = _skeleton_hinges(avatar)
    bodies = _skeleton_bodies(avatar, hinges)
    parent_of = {b: _exported_parent(avatar, b, bodies) for b in bodies}
    joints: list[SkeletonJoint] = []
    last_joint: dict[int, int] = {}  # body -> index of its last BVH joint (its frame after every hinge)
    anchor_of: dict[int, npt.NDArray[np.float64]] = {}  # BVH joint index -> its world position at rest
    for body in bodies:
        parent = parent_of[body]
        jnt_ids = hinges.get(body, [])
        _check_hinges(avatar, body, jnt_ids)
        xmat = data.xmat[body].reshape(3, 3)
        groups = _anchor_groups(model, jnt_ids) if jnt_ids else [[]]
        for k, group in enumerate(groups):
            parent_joint: int | None
            if k:  # a further anchor of the same body: a child of its previous run
                parent_joint = len(joints) - 1
            else:
                parent_joint = None if parent is None else last_joint[bodies[parent]]
            anchor = data.xpos[body] + xmat @ (model.jnt_pos[group[0]] if group else np.zeros(3))
            axes = np.array([MJCF_TO_BVH @ xmat @ model.jnt_axis[j] for j in group]).reshape(-1, 3)
            if len(axes):
                axes /= np.linalg.norm(axes, axis=1, keepdims=True)
            offset = np.zeros(3)
            if parent_joint is not None:
                offset = scale * MJCF_TO_BVH @ (anchor - anchor_of[parent_joint])
            name = ROOT_NAME if parent_joint is None else _joint_name(avatar, body, jnt_ids)
            if k:
                name = f"{name}_{k + 1}"
            anchor_of[len(joints)] = anchor
            joints.append(
                SkeletonJoint(
                    name=name,
                    body=model.body(body).name,
                    parent=parent_joint,
                    offset=offset,
                    end_site=None,
                    qpos_indices=tuple(int(model.jnt_qposadr[j]) for j in group),
                    axes=axes,
                )
            )
        last_joint[body] = len(joints) - 1
    for body in bodies:  # leaf bodies close their chain with an End Site
        if any(parent_of[b] == bodies.index(body) for b in bodies):
            continue
        index = last_joint[body]
        tip = _end_site_mjcf(model, data, body, parent_of, bodies)
        origin_shift = data.xpos[body] - anchor_of[index]
        joints[index] = replace(joints[index], end_site=scale * MJCF_TO_BVH @ (tip + origin_shift))
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise AvatarError(f"BVH joint names derived from {avatar.model_file}'s names repeat: {names}")
    root_position = scale * MJCF_TO_BVH @ data.xpos[bodies[0]]
    return BvhSkeleton(
        joints=tuple(joints),
        root_position=root_position,
        unit=unit,
        rotation_order=rotation_order,
        nq=int(model.nq),
        qpos0=model.qpos0.copy(),
    )


def write_bvh(
    avatar: Avatar,
    poses: npt.ArrayLike,
    path: str | Path,
    *,
    fps: float,
    unit: str = "cm",
    rotation_order: str = "XYZ",
) -> Path:
    """Write ``poses`` as a BVH file (atomically: a temporary file beside it, then a rename; mode 0644).

    Args:
        avatar: the loaded avatar.
        poses: (n_frames, nq) qpos [rad, m].
        path: the ``.bvh`` file to write.
        fps: frame rate [Hz].
        unit: length unit of the file, ``"cm"`` (default) or ``"m"``.
        rotation_order: the rotation channels' axes in order (default ``"XYZ"``, see the module docstring).

    Returns:
        The path written.

    Raises:
        BvhError: bad poses, frame rate, unit or rotation order.
        OSError: the folder is not writable.
    """
    check_fps(fps)
    skeleton = bvh_skeleton(avatar, unit=unit, rotation_order=rotation_order)
    frames = skeleton.frames(poses)
    decimals = [_DECIMALS[unit]] * 3 + [_ANGLE_DECIMALS] * (frames.shape[1] - 3)
    path = write_bvh_file(path, skeleton.hierarchy_lines(), frames, decimals, fps)
    logger.info("wrote %s: %d joints, %d frames at %g fps", path, len(skeleton.joints), frames.shape[0], fps)
    return path


def check_fps(fps: float) -> None:
    """Raise :class:`BvhError` unless ``fps`` is a finite frame rate > 0."""
    if not (math.isfinite(fps) and fps > 0.0):
        raise BvhError(f"fps must be a finite frame rate > 0 [Hz], got {fps}")


def hierarchy_lines(
    joints: Sequence[tuple[str, int | None, npt.ArrayLike, Sequence[str], npt.ArrayLike | None]],
    decimals: int,
) -> list[str]:
    """A BVH HIERARCHY section, one string per line.

    Args:
        joints: per joint, in file order (the root first): its name, parent index (``None`` for
            the root), offset, channel names and End Site offset (``None`` when it has none).
        decimals: digits of the offsets.
    """
    children: dict[int | None, list[int]] = {}
    for index, joint in enumerate(joints):
        children.setdefault(joint[1], []).append(index)
    lines = ["HIERARCHY"]

    def emit(index: int, depth: int) -> None:
        name, parent, offset, channels, end_site = joints[index]
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {_numbers(np.asarray(offset), decimals)}")
        lines.append(f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}")
        for child in children.get(index, []):
            emit(child, depth + 1)
        if end_site is not None:
            lines.extend(
                [
                    f"{pad}\tEnd Site",
                    f"{pad}\t{{",
                    f"{pad}\t\tOFFSET {_numbers(np.asarray(end_site), decimals)}",
                    f"{pad}\t}}",
                ]
            )
        lines.append(f"{pad}}}")

    emit(0, 0)
    return lines


def write_bvh_file(
    path: str | Path,
    hierarchy: list[str],
    frames: npt.NDArray[np.float64],
    decimals: Sequence[int],
    fps: float,
) -> Path:
    """Write a BVH file atomically: ``hierarchy`` and the MOTION section of ``frames``.

    Each column is rounded to its ``decimals`` before formatting, then + 0.0, so that no value
    prints as "-0.000000".
    """
    columns = np.asarray(decimals)
    rounded = np.empty_like(frames)
    for d in np.unique(columns):
        rounded[:, columns == d] = np.round(frames[:, columns == d], int(d)) + 0.0
    row_format = " ".join(f"{{:.{d}f}}" for d in decimals)
    lines = [*hierarchy, "MOTION", f"Frames: {frames.shape[0]}", f"Frame Time: {1.0 / fps:.10g}"]
    lines += [row_format.format(*row) for row in rounded.tolist()]
    return write_text_atomic(Path(path), "\n".join(lines) + "\n")


def euler_angles_deg(rotations: npt.ArrayLike, order: str = "XYZ") -> npt.NDArray[np.float64]:
    """Euler angles of a sequence of rotations, continuous from frame to frame.

    Args:
        rotations: (n, 3, 3) rotation matrices.
        order: axes in the order the angles apply (intrinsic): R = R_order[0] @ R_order[1] @ R_order[2].

    Returns:
        (n, 3) angles [deg] in ``order``'s order. The first frame takes the smaller of the two
        equivalent solutions; each later one the solution nearest the previous frame, each angle
        unwrapped by 360 deg. At the gimbal singularity (middle angle +-90 deg) the first angle is
        held from the previous frame (the next regular one, for frames before it) and the third
        takes the rest.
    """
    if order not in ROTATION_ORDERS:
        raise BvhError(f"unknown rotation order {order!r}; orders: {list(ROTATION_ORDERS)}")
    r = np.asarray(rotations, dtype=np.float64)
    i, j, k = (_AXES.index(a) for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    sin_b = np.clip(sign * r[:, i, k], -1.0, 1.0)
    cos_b = np.hypot(r[:, i, i], r[:, i, j])
    first = np.arctan2(-sign * r[:, j, k], r[:, k, k])
    middle = np.arctan2(sin_b, cos_b)
    last = np.arctan2(-sign * r[:, i, j], r[:, i, i])
    singular = cos_b < _GIMBAL_COS
    regular = np.flatnonzero(~singular)
    start = int(regular[0]) if regular.size else 0
    out = np.empty((r.shape[0], 3))
    # From the first regular frame forwards, then backwards to frame 0 (a clip that starts on the
    # singularity takes its split of first and third angle from the frames after it).
    for order_of_frames in (range(start, r.shape[0]), range(start - 1, -1, -1)):
        previous: tuple[float, float, float] | None = None if order_of_frames.step > 0 else tuple(out[start])
        for f in order_of_frames:
            if singular[f]:
                a = previous[0] if previous is not None else 0.0
                b = math.copysign(math.pi / 2.0, sin_b[f])
                rest = Rotation.from_euler(order[:2], [a, b]).as_matrix().T  # (R_i(a) @ R_j(b))^T
                m = rest @ r[f]  # = R_k(c)
                e, g = (k + 1) % 3, (k + 2) % 3
                candidates = [(a, b, math.atan2(m[g, e], m[e, e]))]
            else:
                a, b, c = float(first[f]), float(middle[f]), float(last[f])
                candidates = [(a, b, c), (a + math.pi, math.pi - b, c + math.pi)]
            previous = _closest(candidates, previous)
            out[f] = previous
    return np.degrees(out)


def _closest(
    candidates: list[tuple[float, float, float]], previous: tuple[float, float, float] | None
) -> tuple[float, float, float]:
    """Of equivalent angle triples, the one nearest ``previous`` after unwrapping (or the smallest)."""
    two_pi = 2.0 * math.pi
    best, best_cost = candidates[0], math.inf
    for candidate in candidates:
        if previous is None:
            angles = tuple(math.remainder(v, two_pi) for v in candidate)
            cost = sum(abs(v) for v in angles)
        else:
            angles = tuple(
                v + two_pi * round((p - v) / two_pi) for v, p in zip(candidate, previous, strict=True)
            )
            cost = sum((v - p) ** 2 for v, p in zip(angles, previous, strict=True))
        if cost < best_cost - 1e-12:
            best, best_cost = angles, cost  # type: ignore[assignment]
    return best


def _skeleton_hinges(avatar: Avatar) -> dict[int, list[int]]:
    """Body id -> the ids of its joints the BVH carries: every joint but the face rig's (FAPs).

    The carrier joints of a FAP-only head move nothing: they are left out too.
    """
    from retarget.avatar.avatar_map import HEAD_CARRIER_JOINTS

    model = avatar.model
    carriers = set(HEAD_CARRIER_JOINTS.values())
    out: dict[int, list[int]] = {}
    for spec in avatar.joints:
        if spec.fap is not None or spec.name in carriers:
            continue
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
        out.setdefault(int(model.jnt_bodyid[j]), []).append(j)
    return out


def _skeleton_bodies(avatar: Avatar, hinges: dict[int, list[int]]) -> list[int]:
    """Body ids of the BVH joints in depth-first order: the pelvis, then every body with a skeleton hinge."""
    model = avatar.model
    skeleton = set(hinges)
    if not skeleton:
        raise AvatarError(
            f"{avatar.model_file} has no joint outside the face: there is no skeleton to write as BVH"
        )
    roots = set()
    for body in skeleton:
        while int(model.body_parentid[body]) != 0:
            body = int(model.body_parentid[body])
        roots.add(body)
    if len(roots) != 1:
        names = sorted(model.body(b).name for b in roots)
        raise AvatarError(f"the skeleton hangs from several bodies of the world {names}; BVH has one ROOT")
    return sorted(roots | skeleton)  # MuJoCo numbers bodies depth-first, parents first


def _exported_parent(avatar: Avatar, body: int, bodies: list[int]) -> int | None:
    """Index in ``bodies`` of the nearest exported ancestor; checks nothing moving lies between."""
    model = avatar.model
    if body == bodies[0]:
        return None
    ancestor = int(model.body_parentid[body])
    while ancestor not in bodies:
        if model.body_dofnum[ancestor] > 0:
            raise AvatarError(
                f"body {model.body(ancestor).name!r} ({avatar.model_file}) has only face joints but carries "
                f"the skeleton body {model.body(body).name!r}: its motion would be lost in the BVH"
            )
        ancestor = int(model.body_parentid[ancestor])
    return bodies.index(ancestor)


def _check_hinges(avatar: Avatar, body: int, jnt_ids: list[int]) -> None:
    model = avatar.model
    name = model.body(body).name
    for j in jnt_ids:
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise AvatarError(
                f"joint {model.joint(j).name!r} of skeleton body {name!r} is not a hinge; "
                f"BVH export supports hinge joints only ({avatar.model_file})"
            )


def _anchor_groups(model: mujoco.MjModel, jnt_ids: list[int]) -> list[list[int]]:
    """A body's hinges in runs that turn about one point: one BVH joint per run.

    A BVH joint rotates about its own position; MuJoCo turns a body about each hinge's anchor in
    turn. Consecutive hinges at the same anchor are one BVH joint at that anchor; a hinge elsewhere
    (the control-suite humanoid's ankle) starts a child joint there.
    """
    groups: list[list[int]] = []
    for j in jnt_ids:
        if groups and np.allclose(model.jnt_pos[groups[-1][0]], model.jnt_pos[j], atol=1e-12):
            groups[-1].append(j)
        else:
            groups.append([j])
    return groups


def _joint_name(avatar: Avatar, body: int, jnt_ids: list[int]) -> str:
    """The H-Anim joint its hinges' BAPs rotate (``r_shoulder`` for BAPs 33, 35, 37), else the body's name."""
    from retarget.fba.tables import BAPS

    model = avatar.model
    specs = [avatar.joint(model.joint(j).name) for j in jnt_ids]
    if specs and all(s.bap is not None for s in specs):
        hanim = {BAPS[s.bap - 1].hanim_joint for s in specs}  # type: ignore[operator]
        if len(hanim) == 1 and "" not in hanim:
            return hanim.pop()
    return model.body(body).name


def _end_site_mjcf(
    model: mujoco.MjModel, data: mujoco.MjData, body: int, parent_of: dict[int, int | None], bodies: list[int]
) -> npt.NDArray[np.float64]:
    """End Site of a leaf body [m, MJCF world axes at rest], relative to the body's origin."""
    origin = data.xpos[body]
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, model.body(body).name)
    parent = parent_of[body]
    children = [b for b in range(body + 1, model.nbody) if int(model.body_parentid[b]) == body]
    carried = {body}
    if site >= 0 and model.site_bodyid[site] == body:
        direction = data.site_xpos[site] - origin
    elif len(children) == 1 and np.linalg.norm(data.xpos[children[0]] - origin) > 1e-9:
        # a limb ending in one body without joints (the suite humanoid's ball of a hand): towards it
        direction = data.xpos[children[0]] - origin
        carried.update(subtree_bodies(model, children[0]))
    elif parent is not None:
        direction = origin - data.xpos[bodies[parent]]
    else:
        direction = np.array([0.0, 0.0, 1.0])
    direction = direction / np.linalg.norm(direction)
    reach = 0.0
    for geom in range(model.ngeom):
        if int(model.geom_bodyid[geom]) in carried:
            reach = max(reach, geom_support(model, data, geom, direction) - float(direction @ origin))
    if reach <= 0.0:
        raise AvatarError(f"leaf body {model.body(body).name!r} has no geometry to place its BVH End Site")
    return reach * direction


def _numbers(values: npt.NDArray[np.float64], decimals: int) -> str:
    return " ".join(f"{v:.{decimals}f}" for v in np.round(values, decimals) + 0.0)
