"""The avatar: a compiled MuJoCo model, its map, and the joint data every stage reads.

Joint names, ranges and rest poses come from the compiled MJCF; what each joint carries (BAP or FAP
ids), which joints the IK moves, where the hands, shoulders and head are, come from the avatar's
map (:class:`~retarget.avatar.avatar_map.AvatarMap`). Nothing here hard-codes a joint name or index.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar.avatar_map import AvatarMap
from retarget.exceptions import AvatarError
from retarget.fba.fapu import Fapu

#: The parts of a body the behaviour layers blend separately (see :mod:`retarget.behaviours.mixer`).
PARTS = ("right_arm", "left_arm", "head", "torso")
#: The joint types an avatar may have, by MuJoCo's ``mjtJoint`` value (``nq == njnt``).
JOINT_KINDS: dict[int, Literal["hinge", "slide"]] = {
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
}


@dataclass(frozen=True)
class JointSpec:
    """One joint of the avatar and the MPEG-4 parameter it carries.

    Attributes:
        name: MuJoCo joint name (for the shipped avatar: H-Anim joint + degree of freedom, e.g.
            ``r_elbow_flexion``).
        kind: ``"hinge"`` (angle [rad]) or ``"slide"`` (displacement [m]).
        qpos_index: its index in ``MjData.qpos``.
        dof_index: its index in ``MjData.qvel`` (and Jacobian columns).
        range: (lower, upper) limit [rad] or [m]; (-inf, inf) for an unlimited joint.
        bap: the BAP id it carries, or ``None``.
        bap_sum: further BAP ids whose values add onto it on import (vertebrae it stands for).
        fap: the FAP id it carries, or ``None``.
        fap_alt: a FAP read into it when its BAP is not animated (head rotation FAPs 48-50).
        fap_fallback: FAPs read into it when its own FAP is not animated.
        lever_site: for a hinge carrying a displacement FAP, the site whose displacement the FAP is.
        bap_scale: BAP value = ``bap_scale * (angle - bap_offset)`` (a joint turning the other way
            than the BAP's axis has -1; the shipped avatar's joints are the BAPs: 1).
        bap_offset: the joint angle at BAP 0 [rad] (a T-pose model's shoulder, BAP 0 being arms down).
        part: the body part it belongs to (one of :data:`PARTS`), ``None`` for the face rig and
            joints nothing animates (legs).
        side: ``"right"``/``"left"`` for the joints of an arm, else ``None``.
    """

    name: str
    kind: Literal["hinge", "slide"]
    qpos_index: int
    dof_index: int
    range: tuple[float, float]
    bap: int | None = None
    bap_sum: tuple[int, ...] = ()
    fap: int | None = None
    fap_alt: int | None = None
    fap_fallback: tuple[int, ...] = ()
    lever_site: str | None = None
    bap_scale: float = 1.0
    bap_offset: float = 0.0
    part: str | None = None

    @property
    def side(self) -> str | None:
        """``"right"``/``"left"`` for the joints of an arm (its clavicle and hand included), else ``None``."""
        return {"right_arm": "right", "left_arm": "left"}.get(self.part or "")


@dataclass(frozen=True, eq=False)
class Avatar:
    """The compiled avatar model with its map, joint data, keyframes and face units.

    Use :func:`retarget.avatar.load_avatar` (the shipped avatar) or
    :func:`retarget.avatar.load_avatar_model` (any MJCF humanoid with a map) rather than
    constructing one directly.

    Attributes:
        model: the compiled MuJoCo model (treat as read-only). World axes: x = the avatar's left,
            y = backwards, z = up (a model with other axes is turned into these on loading).
        joints: every joint, in qpos order (hinges and slides only: ``nq == njnt``).
        keyframes: named poses, each an (nq,) qpos array; always ``rest`` and ``ready``.
        fapu: the FAP units of the neutral face, or ``None`` when the model has no face to measure
            (then displacement FAPs cannot be converted).
        height_m: body height [m].
        map: what the avatar's parts are (hands, arm joints, head, bones, BAP/FAP ids).
        source: the MJCF it was loaded from (``None`` for the shipped avatar).
        size_ratio: this avatar's arm length over the shipped avatar's (1 for the shipped one): the
            operator-to-avatar scale of a person mapped onto it is multiplied by this.
        mirror_signs: per pair of arm joints (right, left) the sign that turns the right joint's
            angle into the mirrored left one (+1 for axes that are mirror images, -1 for opposed
            ones); empty when the map turns the mirror off.
    """

    model: mujoco.MjModel
    joints: tuple[JointSpec, ...]
    keyframes: dict[str, npt.NDArray[np.float64]] = field(repr=False)
    fapu: Fapu | None
    height_m: float
    map: AvatarMap = field(repr=False)
    source: Path | None = None
    size_ratio: float = 1.0
    mirror_signs: Mapping[tuple[str, str], float] = field(default_factory=dict, repr=False)
    spec_factory: Callable[[], mujoco.MjSpec] | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        """The avatar's name (the map's)."""
        return self.map.name

    @property
    def model_file(self) -> str:
        """The MJCF file name, for messages."""
        return self.source.name if self.source is not None else "avatar.xml"

    def joint(self, name: str) -> JointSpec:
        """The joint called ``name``.

        Raises:
            AvatarError: no such joint; the message lists the avatar's joints.
        """
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise AvatarError(
            f"unknown joint {name!r}; joints in {self.model_file}: {[j.name for j in self.joints]}"
        )

    def keyframe(self, name: str) -> npt.NDArray[np.float64]:
        """A copy of the keyframe ``name``'s qpos."""
        try:
            return self.keyframes[name].copy()
        except KeyError as err:
            raise AvatarError(
                f"unknown keyframe {name!r}; keyframes in {self.model_file}: {sorted(self.keyframes)}"
            ) from err

    @property
    def rest_qpos(self) -> npt.NDArray[np.float64]:
        """The rest posture (the shipped avatar: the H-Anim default, every BAP 0, neutral face) [rad, m]."""
        return self.keyframe("rest")

    def new_data(self, qpos: npt.ArrayLike | None = None) -> mujoco.MjData:
        """A fresh ``MjData`` at ``qpos`` (default: rest) with kinematics computed."""
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.rest_qpos if qpos is None else np.asarray(qpos, dtype=np.float64)
        mujoco.mj_kinematics(self.model, data)
        return data

    def new_spec(self) -> mujoco.MjSpec:
        """A fresh, uncompiled :class:`mujoco.MjSpec` of this avatar (what :attr:`model` compiles from).

        Stages that derive a model (the IK's arms-only model, the simulated body) edit this copy.
        """
        if self.spec_factory is None:
            raise AvatarError(f"the avatar {self.name!r} was built without a way to make its MjSpec")
        return self.spec_factory()

    def lower_upper(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(nq,) lower and upper joint limits [rad, m] (+-inf where a joint is unlimited)."""
        lo = np.array([j.range[0] for j in self.joints])
        hi = np.array([j.range[1] for j in self.joints])
        return lo, hi

    def site_position(self, data: mujoco.MjData, site: str) -> npt.NDArray[np.float64]:
        """World position [m] of a site in ``data`` (kinematics must be current)."""
        site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            names = [self.model.site(i).name for i in range(self.model.nsite)]
            raise AvatarError(f"unknown site {site!r}; sites in {self.model_file}: {names}")
        return data.site_xpos[site_id].copy()

    # -- what the map says, resolved on the model ----------------------------------------------

    def hand_site(self, side: str) -> str:
        """The site the IK drives for a hand (the map's, or the one added on its hand body)."""
        return self.map.arm(side).resolved_hand_site(side)

    def hand_position(self, data: mujoco.MjData, side: str) -> npt.NDArray[np.float64]:
        """World position [m] of a hand's driven point in ``data`` (kinematics must be current)."""
        return self.site_position(data, self.hand_site(side))

    def arm_joints(self, side: str) -> tuple[JointSpec, ...]:
        """The joints the IK moves for one arm, shoulder to hand."""
        return tuple(self.joint(name) for name in self.map.arm(side).joints)

    def part_mask(self, part: str) -> npt.NDArray[np.bool_]:
        """(nq,) True for the joints of a body part (one of :data:`PARTS`)."""
        if part not in PARTS:
            raise AvatarError(f"unknown body part {part!r}; parts: {list(PARTS)}")
        mask = np.zeros(self.model.nq, dtype=bool)
        for joint in self.joints:
            if joint.part == part:
                mask[joint.qpos_index] = True
        return mask

    def head_joints(self, role: str) -> tuple[JointSpec, ...]:
        """The joints that take the tracked head ``"turn"``, ``"nick"`` or (idle) ``"roll"``."""
        head = self.map.head
        names = {"turn": head.turn_joints, "nick": head.nick_joints, "roll": head.roll}
        if role not in names:
            raise AvatarError(f"unknown head role {role!r}; roles: {sorted(names)}")
        return tuple(self.joint(n) for n in names[role])

    def head_sum_joints(self, fap: int) -> tuple[JointSpec, ...]:
        """The joints whose angles add up to head rotation FAP 48 (pitch), 49 (yaw) or 50 (roll)."""
        head = self.map.head
        names = {48: head.pitch_joints, 49: head.yaw_joints, 50: head.roll_joints}
        if fap not in names:
            raise AvatarError(f"FAP {fap} is not a head rotation FAP; expected 48, 49 or 50")
        return tuple(self.joint(n) for n in names[fap])

    def body_id(self, name: str) -> int:
        """The id of body ``name``.

        Raises:
            AvatarError: no such body; the message lists the model's bodies.
        """
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body < 0:
            names = [self.model.body(i).name for i in range(1, self.model.nbody)]
            raise AvatarError(f"unknown body {name!r}; bodies in {self.model_file}: {names}")
        return int(body)

    def shoulder_position(self, data: mujoco.MjData, side: str) -> npt.NDArray[np.float64]:
        """World position [m] of a shoulder joint centre (the origin of the map's shoulder body)."""
        return data.xpos[self.body_id(self.map.arm(side).shoulder)].copy()
