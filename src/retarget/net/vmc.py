"""VMC protocol output (OSC over UDP): the avatar's pose as Unity humanoid bone rotations and blend shapes.

Per frame one OSC bundle (VMC "Performer" -> "Marionette", https://protocol.vmc.info)::

    /VMC/Ext/Root/Pos  "root" p.x p.y p.z q.x q.y q.z q.w
    /VMC/Ext/Bone/Pos  <HumanBodyBones name> p.x p.y p.z q.x q.y q.z q.w   (one per mapped bone)
    /VMC/Ext/Blend/Val <name> <value 0-1>   (Blink_L, Blink_R, A, I, U, E, O)
    /VMC/Ext/Blend/Apply
    /VMC/Ext/OK 1
    /VMC/Ext/T <time [s]>

Coordinates. The avatar (MuJoCo, right-handed) has x = the avatar's left, y = backwards, z = up.
Unity (left-handed) has X = right, Y = up, Z = forward, and a humanoid faces +Z, so the avatar's
own right is +X. Positions map as ``(X, Y, Z) = (-x, z, -y)``. That map M has determinant -1, so a
rotation matrix R becomes ``M R M^T`` and a quaternion ``(w, x, y, z)`` (MuJoCo order) becomes
``(X, Y, Z, W) = (x, -z, y, w)`` (Unity order x y z w): the vector part is ``-M v``. Quaternions
stay in MuJoCo's (w, x, y, z) order, multiplied with ``mujoco.mju_mulQuat``, until the message is
built.

Bones. The avatar map's ``[bones]`` name the bodies (the shipped avatar's: :data:`BONE_MAP`). Each
bone's rotation relative to its parent bone's (the nearest ancestor body that is a bone; from
``data.xquat`` after ``mj_kinematics``) is sent as the bone's local rotation, relative to the
rest pose: the shipped avatar's body frames are aligned with the world at rest, so there the
rest rotation is the identity; another model's bones are corrected by their rest rotations
(``X_b X_b0^-1``). VRM/Unity humanoids are normalised in a T-pose (arms horizontal), so with
``tpose=True`` (default) each arm bone b (upper arm, lower arm, hand) gets an offset ``O_b``, the
rotation from the T-pose direction to the bone's direction at rest (the shipped avatar's arms hang:
+90 deg about Z for the left arm, -90 deg for the right; a T-pose model's are the identity), and
its local rotation is ``O_parent^-1 R_local O_b``. Without it the local rotations are relative to
the avatar's rest pose.

Blend shapes. Blink_L/Blink_R are the upper eyelid closures (joint qpos / its upper limit, of the
joints carrying FAPs 19/20; 0 on a model without them). The A I U E O visemes come from FAP 1
(visemes 10 A:, 12 I, 14 U, 11 e, 13 Q) weighted by ``viseme_blend / 63`` when a FAP frame is given,
else A follows the jaw opening (FAP 3).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt
from pythonosc import osc_bundle, osc_bundle_builder, osc_message, osc_message_builder, udp_client

from retarget.avatar import BONES, Avatar
from retarget.avatar.loading import SHIPPED_BONES
from retarget.exceptions import RetargetError
from retarget.export.bvh_target import swing
from retarget.net.frame import FbaFrame

logger = logging.getLogger(__name__)

#: The shipped avatar's bodies -> Unity HumanBodyBones names, parents before children (its map's [bones]).
BONE_MAP: dict[str, str] = {body: bone for bone, body in SHIPPED_BONES.items()}

#: Every Unity HumanBodyBones name (for validation by receivers and tests).
UNITY_HUMAN_BONES = frozenset(
    "Hips LeftUpperLeg RightUpperLeg LeftLowerLeg RightLowerLeg LeftFoot RightFoot Spine Chest Neck Head "
    "LeftShoulder RightShoulder LeftUpperArm RightUpperArm LeftLowerArm RightLowerArm LeftHand RightHand "
    "LeftToes RightToes LeftEye RightEye Jaw LeftThumbProximal LeftThumbIntermediate LeftThumbDistal "
    "LeftIndexProximal LeftIndexIntermediate LeftIndexDistal LeftMiddleProximal LeftMiddleIntermediate "
    "LeftMiddleDistal LeftRingProximal LeftRingIntermediate LeftRingDistal LeftLittleProximal "
    "LeftLittleIntermediate LeftLittleDistal RightThumbProximal RightThumbIntermediate RightThumbDistal "
    "RightIndexProximal RightIndexIntermediate RightIndexDistal RightMiddleProximal RightMiddleIntermediate "
    "RightMiddleDistal RightRingProximal RightRingIntermediate RightRingDistal RightLittleProximal "
    "RightLittleIntermediate RightLittleDistal UpperChest".split()
)

BLEND_SHAPES = ("Blink_L", "Blink_R", "A", "I", "U", "E", "O")
#: MPEG-4 viseme number -> VRM vowel blend shape.
VISEME_VOWELS = {10: "A", 12: "I", 14: "U", 11: "E", 13: "O"}


#: The arm bones that get a T-pose offset, with their direction in a T-pose (Unity frame: X = right).
_TPOSE_DIRECTIONS = {
    **dict.fromkeys(("LeftUpperArm", "LeftLowerArm", "LeftHand"), np.array([-1.0, 0.0, 0.0])),
    **dict.fromkeys(("RightUpperArm", "RightLowerArm", "RightHand"), np.array([1.0, 0.0, 0.0])),
}
#: The bone whose joint a bone's direction points at, at rest (the hand: its IK site).
_NEXT_BONE = {"LeftUpperArm": "LeftLowerArm", "LeftLowerArm": "LeftHand"}
_NEXT_BONE.update({k.replace("Left", "Right"): v.replace("Left", "Right") for k, v in _NEXT_BONE.items()})
_IDENTITY_WXYZ = np.array([1.0, 0.0, 0.0, 0.0])
_IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


class VmcError(RetargetError):
    """VMC output could not be set up or sent."""


def quat_mujoco_to_unity(quat_wxyz: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A rotation in the avatar frame, quaternion (w, x, y, z), as a Unity quaternion (x, y, z, w)."""
    return _xyzw(_to_unity_wxyz(np.asarray(quat_wxyz, dtype=np.float64)))


def _to_unity_wxyz(quat_wxyz: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The avatar-frame rotation (w, x, y, z) in Unity's frame, still (w, x, y, z)."""
    w, x, y, z = quat_wxyz
    return np.array([w, x, -z, y])


def _xyzw(quat_wxyz: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Unity's component order (x, y, z, w), at the edge: the OSC message."""
    return quat_wxyz[[1, 2, 3, 0]]


def position_mujoco_to_unity(pos: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A position in the avatar frame [m] in Unity coordinates [m]."""
    x, y, z = np.asarray(pos, dtype=np.float64)
    return np.array([-x, z, -y])


@dataclass(frozen=True)
class BonePose:
    """One bone of a VMC frame: Unity name, local position [m] and local rotation (x, y, z, w)."""

    name: str
    position: npt.NDArray[np.float64]
    rotation_xyzw: npt.NDArray[np.float64]


class VmcPoser:
    """Computes VMC bone local rotations and blend shapes from avatar poses.

    Args:
        avatar: the loaded avatar.
        tpose: express arm rotations relative to Unity's T-pose (see the module docstring).
    """

    def __init__(self, avatar: Avatar, *, tpose: bool = True) -> None:
        self.avatar = avatar
        self.tpose = tpose
        model = avatar.model
        self._data = mujoco.MjData(model)
        rest = avatar.new_data(model.qpos0)  # the model's zero pose: a T-pose model's T-pose
        bones = avatar.map.bones
        if "Hips" not in bones:
            raise VmcError(
                f"the avatar map of {avatar.model_file} names no Hips bone ([bones] Hips = BODY); "
                "VMC needs one"
            )
        bone_of = {avatar.body_id(body): bone for bone, body in bones.items()}
        # (bone, body, parent body, parent bone, position [m])
        self._bones: list[tuple[str, int, int, str | None, npt.NDArray[np.float64]]] = []
        for bone in BONES:
            if bone not in bones:
                continue
            body_id = avatar.body_id(bones[bone])
            parent_id = int(model.body_parentid[body_id])
            direct = parent_id
            while parent_id > 0 and parent_id not in bone_of:  # the nearest ancestor that is a bone
                parent_id = int(model.body_parentid[parent_id])
            if bone == "Hips":
                parent_id = direct
            if direct == parent_id:
                position = position_mujoco_to_unity(model.body_pos[body_id])
            else:  # bodies between: the rest offset from the parent bone
                position = position_mujoco_to_unity(rest.xpos[body_id] - rest.xpos[parent_id])
            self._bones.append((bone, body_id, parent_id, bone_of.get(parent_id), position))
        # X_0^-1 of every body at rest (the identity for the shipped avatar's, aligned with the world)
        self._rest_inv = np.array([_inverse(q) for q in rest.xquat])
        offsets = {
            bone: _tpose_offset(bone, self._rest_direction(bone, rest))
            for bone in _TPOSE_DIRECTIONS
            if bone in bones
        }
        # per bone, its parent's T-pose offset inverted and its own (identity without tpose)
        self._offsets = [
            (
                _inverse(offsets.get(parent or "", _IDENTITY_WXYZ)) if tpose else _IDENTITY_WXYZ,
                offsets.get(bone, _IDENTITY_WXYZ) if tpose else _IDENTITY_WXYZ,
            )
            for bone, _, _, parent, _ in self._bones
        ]
        faps = {j.fap: j for j in avatar.joints if j.fap is not None}
        self._eyelids = {name: faps.get(fap) for name, fap in (("Blink_L", 19), ("Blink_R", 20))}
        self._jaw = faps.get(3)

    def _rest_direction(self, bone: str, rest: mujoco.MjData) -> npt.NDArray[np.float64]:
        """Unity-frame direction of a bone at rest: to its next bone's joint, the hand to its IK site."""
        avatar = self.avatar
        start = rest.xpos[avatar.body_id(avatar.map.bones[bone])]
        following = _NEXT_BONE.get(bone)
        if following is not None and following in avatar.map.bones:
            end = rest.xpos[avatar.body_id(avatar.map.bones[following])]
        else:
            end = avatar.hand_position(rest, "left" if bone.startswith("Left") else "right")
        direction = position_mujoco_to_unity(end - start)
        return direction / max(float(np.linalg.norm(direction)), 1e-12)

    def bones(self, qpos: npt.ArrayLike) -> list[BonePose]:
        """The mapped bones' local positions and rotations at pose ``qpos`` (nq,) [rad, m]."""
        model, data = self.avatar.model, self._data
        data.qpos[:] = np.asarray(qpos, dtype=np.float64)
        mujoco.mj_kinematics(model, data)
        out = []
        relative, parent_inv, local = np.empty(4), np.empty(4), np.empty(4)
        body_delta, parent_delta = np.empty(4), np.empty(4)
        for (bone, body_id, parent_id, _, position), (offset_inv, offset) in zip(
            self._bones, self._offsets, strict=True
        ):
            # G_b = X_b X_b0^-1, local = G_parent^-1 G_b (X_b0 is the identity for aligned bodies)
            mujoco.mju_mulQuat(body_delta, data.xquat[body_id], self._rest_inv[body_id])
            mujoco.mju_mulQuat(parent_delta, data.xquat[parent_id], self._rest_inv[parent_id])
            mujoco.mju_negQuat(parent_inv, parent_delta)
            mujoco.mju_mulQuat(relative, parent_inv, body_delta)
            # O_parent^-1 R_local O_bone, in Unity's frame
            mujoco.mju_mulQuat(local, offset_inv, _to_unity_wxyz(relative))
            mujoco.mju_mulQuat(local, local, offset)
            rotation = _xyzw(local)
            rotation /= np.linalg.norm(rotation)
            out.append(BonePose(bone, position.copy(), rotation))
        return out

    def blend_shapes(self, qpos: npt.ArrayLike, fap: FbaFrame | None = None) -> dict[str, float]:
        """Blend shape values 0-1 at pose ``qpos``; visemes from ``fap``'s FAP 1 when it carries one."""
        q = np.asarray(qpos, dtype=np.float64)
        values = dict.fromkeys(BLEND_SHAPES, 0.0)
        for name, joint in self._eyelids.items():
            if joint is not None:
                values[name] = float(np.clip(q[joint.qpos_index] / joint.range[1], 0.0, 1.0))
        if fap is not None and fap.fap_mask is not None and fap.fap_mask[0]:
            select1, select2, blend, _ = (int(v) for v in fap.viseme)  # type: ignore[union-attr]
            weight1 = min(blend, 63) / 63.0
            for select, weight in ((select1, weight1), (select2, 1.0 - weight1)):
                if select in VISEME_VOWELS:
                    values[VISEME_VOWELS[select]] += weight
        elif self._jaw is not None:
            values["A"] = float(np.clip(q[self._jaw.qpos_index] / self._jaw.range[1], 0.0, 1.0))
        return {k: float(np.clip(v, 0.0, 1.0)) for k, v in values.items()}

    def bundle(
        self, qpos: npt.ArrayLike, *, fap: FbaFrame | None = None, time_s: float = 0.0
    ) -> osc_bundle.OscBundle:
        """One frame's OSC bundle (``.dgram``: bytes): root, bones, blend shapes, apply, OK, time."""
        builder = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
        bones = self.bones(qpos)
        hips = bones[0]
        builder.add_content(_message("/VMC/Ext/Root/Pos", ["root", *hips.position, *_IDENTITY_XYZW]))
        for bone in bones:
            position = np.zeros(3) if bone.name == "Hips" else bone.position
            builder.add_content(_message("/VMC/Ext/Bone/Pos", [bone.name, *position, *bone.rotation_xyzw]))
        for name, value in self.blend_shapes(qpos, fap).items():
            builder.add_content(_message("/VMC/Ext/Blend/Val", [name, value]))
        builder.add_content(_message("/VMC/Ext/Blend/Apply", []))
        builder.add_content(_message("/VMC/Ext/OK", [1]))
        builder.add_content(_message("/VMC/Ext/T", [float(time_s)]))
        return builder.build()


def _inverse(quat_wxyz: npt.ArrayLike) -> npt.NDArray[np.float64]:
    out = np.empty(4)
    mujoco.mju_negQuat(out, np.asarray(quat_wxyz, dtype=np.float64))
    return out


def _tpose_offset(bone: str, rest_direction: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The rotation (w, x, y, z) taking a bone's T-pose direction to its direction at rest.

    The shipped avatar's arms hang straight down: +-90 deg about Unity's Z.
    """
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, swing(_TPOSE_DIRECTIONS[bone], rest_direction).ravel())
    return quat


def _message(address: str, args: list[object]) -> osc_message.OscMessage:
    builder = osc_message_builder.OscMessageBuilder(address=address)
    for arg in args:
        if isinstance(arg, str):
            builder.add_arg(arg, osc_message_builder.OscMessageBuilder.ARG_TYPE_STRING)
        elif isinstance(arg, int):
            builder.add_arg(arg, osc_message_builder.OscMessageBuilder.ARG_TYPE_INT)
        else:
            builder.add_arg(float(arg), osc_message_builder.OscMessageBuilder.ARG_TYPE_FLOAT)  # type: ignore[arg-type]
    return builder.build()


class VmcSender:
    """Sends one VMC bundle per frame to ``host:port`` (commonly 39539, a Marionette).

    Args:
        host: destination address.
        port: destination port.
        avatar: the loaded avatar.
        tpose: see :class:`VmcPoser`.
    """

    def __init__(self, host: str, port: int, avatar: Avatar, *, tpose: bool = True) -> None:
        self.poser = VmcPoser(avatar, tpose=tpose)
        try:
            self._client = udp_client.SimpleUDPClient(host, int(port))
        except (OSError, ValueError) as err:
            raise VmcError(f"cannot open a UDP client to {host}:{port}: {err}") from err
        self.address = (host, int(port))
        self.bytes_sent = 0
        self.bundles_sent = 0

    def send(self, qpos: npt.ArrayLike, *, fap: FbaFrame | None = None, time_s: float = 0.0) -> int:
        """Send the frame at pose ``qpos``; returns the bundle size [bytes]."""
        bundle = self.poser.bundle(qpos, fap=fap, time_s=time_s)
        try:
            self._client.send(bundle)
        except OSError as err:
            raise VmcError(f"cannot send VMC to {self.address[0]}:{self.address[1]}: {err}") from err
        self.bytes_sent += bundle.size
        self.bundles_sent += 1
        return bundle.size

    def close(self) -> None:
        """Close the socket."""
        self._client._sock.close()  # SimpleUDPClient has no close()
