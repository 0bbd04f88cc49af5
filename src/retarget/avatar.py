"""The avatar: its compiled MuJoCo model and the data that says what each joint carries.

Joint names, ranges and rest poses come from the compiled MJCF (``avatar_model/avatar.xml``); which
BAP or FAP each joint carries comes from ``avatar_model/avatar.toml``. Nothing here hard-codes a
joint index.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.exceptions import AvatarError
from retarget.fba.fapu import Fapu
from retarget.resources import avatar_model_dir, load_toml

logger = logging.getLogger(__name__)

#: The palm-centre sites, by the person's side.
HAND_SITES = {"right": "r_hand", "left": "l_hand"}
#: The hands' centres of gravity as a camera sees them (palm and fingers): what IK drives, since
#: it is what the tracker measures.
HAND_POINT_SITES = {"right": "r_hand_centre", "left": "l_hand_centre"}
#: Geoms of one hand (prefix ``r_``/``l_``): what a camera sees as the hand, without the forearm.
HAND_GEOMS = ("palm", "fingers", "thumb")
#: The face's skin geoms: what a skin tracker sees as the face (hair and eyes excluded).
FACE_SKIN_GEOMS = ("head", "lower_face", "nose", "chin", "r_ear", "l_ear")


@dataclass(frozen=True)
class JointSpec:
    """One joint of the avatar and the MPEG-4 parameter it carries.

    Attributes:
        name: MuJoCo joint name (H-Anim joint + degree of freedom, e.g. ``r_elbow_flexion``).
        kind: ``"hinge"`` (angle [rad]) or ``"slide"`` (displacement [m]).
        qpos_index: its index in ``MjData.qpos``.
        dof_index: its index in ``MjData.qvel`` (and Jacobian columns).
        range: (lower, upper) limit [rad] or [m].
        bap: the BAP id it carries, or ``None``.
        bap_sum: further BAP ids whose values add onto it on import (vertebrae it stands for).
        fap: the FAP id it carries, or ``None``.
        fap_alt: a FAP read into it when its BAP is not animated (head rotation FAPs 48-50).
        fap_fallback: FAPs read into it when its own FAP is not animated.
        lever_site: for a hinge carrying a displacement FAP, the site whose displacement the FAP is.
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

    @property
    def side(self) -> str | None:
        """``"right"``/``"left"`` for ``r_``/``l_`` joints, else ``None``."""
        return {"r_": "right", "l_": "left"}.get(self.name[:2])


@dataclass(frozen=True, eq=False)
class Avatar:
    """The compiled avatar model with its joint map, keyframes and face units.

    Use :func:`load_avatar` rather than constructing one directly.

    Attributes:
        model: the compiled MuJoCo model (treat as read-only).
        joints: every joint, in qpos order.
        keyframes: named poses, each an (nq,) qpos array.
        fapu: the FAP units of the neutral face.
        height_m: body height [m].
    """

    model: mujoco.MjModel
    joints: tuple[JointSpec, ...]
    keyframes: dict[str, npt.NDArray[np.float64]] = field(repr=False)
    fapu: Fapu
    height_m: float

    def joint(self, name: str) -> JointSpec:
        """The joint called ``name``.

        Raises:
            AvatarError: no such joint; the message lists the avatar's joints.
        """
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise AvatarError(f"unknown joint {name!r}; joints in avatar.xml: {[j.name for j in self.joints]}")

    def keyframe(self, name: str) -> npt.NDArray[np.float64]:
        """A copy of the keyframe ``name``'s qpos."""
        try:
            return self.keyframes[name].copy()
        except KeyError as err:
            raise AvatarError(
                f"unknown keyframe {name!r}; keyframes in avatar.xml: {sorted(self.keyframes)}"
            ) from err

    @property
    def rest_qpos(self) -> npt.NDArray[np.float64]:
        """The H-Anim default posture (every BAP 0, neutral face) [rad, m]."""
        return self.keyframe("rest")

    def new_data(self, qpos: npt.ArrayLike | None = None) -> mujoco.MjData:
        """A fresh ``MjData`` at ``qpos`` (default: rest) with kinematics computed."""
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.rest_qpos if qpos is None else np.asarray(qpos, dtype=np.float64)
        mujoco.mj_kinematics(self.model, data)
        return data

    def lower_upper(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(nq,) lower and upper joint limits [rad, m]."""
        lo = np.array([j.range[0] for j in self.joints])
        hi = np.array([j.range[1] for j in self.joints])
        return lo, hi

    def site_position(self, data: mujoco.MjData, site: str) -> npt.NDArray[np.float64]:
        """World position [m] of a site in ``data`` (kinematics must be current)."""
        site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            names = [self.model.site(i).name for i in range(self.model.nsite)]
            raise AvatarError(f"unknown site {site!r}; sites in avatar.xml: {names}")
        return data.site_xpos[site_id].copy()


def _fapu_from_face(model: mujoco.MjModel, data: mujoco.MjData) -> Fapu:
    """Measure the five FAPU reference distances on the neutral face's sites."""

    def pos(name: str) -> npt.NDArray[np.float64]:
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site_id < 0:
            raise AvatarError(f"the avatar's face lacks the FAPU site {name!r} (avatar.xml)")
        return data.site_xpos[site_id]

    irisd = np.mean([np.linalg.norm(pos(f"{s}_iris_top") - pos(f"{s}_iris_bottom")) for s in ("r", "l")])
    es = np.linalg.norm(pos("r_pupil") - pos("l_pupil"))
    eye_z = 0.5 * (pos("r_pupil")[2] + pos("l_pupil")[2])
    ens = eye_z - pos("nose_bottom")[2]
    mns = pos("nose_bottom")[2] - pos("mouth_centre")[2]
    mw = np.linalg.norm(pos("r_cornerlip_neutral") - pos("l_cornerlip_neutral"))
    return Fapu(irisd=float(irisd), es=float(es), ens=float(ens), mns=float(mns), mw=float(mw))


def _joint_specs(model: mujoco.MjModel, design: dict) -> tuple[JointSpec, ...]:
    by_name = {j["name"]: j for j in design["joint"]}
    specs = []
    for i in range(model.njnt):
        jnt = model.joint(i)
        entry = by_name.get(jnt.name)
        if entry is None:
            raise AvatarError(
                f"joint {jnt.name!r} of avatar.xml is not described in avatar.toml; "
                "regenerate avatar.xml with `python -m retarget.avatar_builder`"
            )
        kinds: dict[int, Literal["hinge", "slide"]] = {
            int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
            int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
        }
        kind = kinds.get(int(jnt.type[0]))
        if kind is None or kind != entry["kind"]:
            raise AvatarError(
                f"joint {jnt.name!r} is a {jnt.type} joint in avatar.xml but "
                f"{entry['kind']!r} in avatar.toml; regenerate avatar.xml"
            )
        specs.append(
            JointSpec(
                name=jnt.name,
                kind=kind,
                qpos_index=int(jnt.qposadr[0]),
                dof_index=int(jnt.dofadr[0]),
                range=(float(jnt.range[0]), float(jnt.range[1])),
                bap=entry.get("bap"),
                bap_sum=tuple(entry.get("bap_sum", ())),
                fap=entry.get("fap"),
                fap_alt=entry.get("fap_alt"),
                fap_fallback=tuple(entry.get("fap_fallback", ())),
                lever_site=entry.get("lever_site"),
            )
        )
    missing = sorted(set(by_name) - {s.name for s in specs})
    if missing:
        raise AvatarError(
            f"avatar.toml describes joints missing from avatar.xml: {missing}; "
            "regenerate avatar.xml with `python -m retarget.avatar_builder`"
        )
    return tuple(specs)


@functools.lru_cache(maxsize=4)
def load_avatar(height_m: float | None = None) -> Avatar:
    """Load the avatar (cached).

    Args:
        height_m: body height [m]; ``None`` loads the shipped ``avatar.xml`` (the default height
            of ``avatar.toml``), any other height builds the MJCF anew.

    Raises:
        AvatarError: the model files are missing or inconsistent.
    """
    folder = avatar_model_dir()
    design = load_toml(folder / "avatar.toml")
    try:
        if height_m is None:
            model = mujoco.MjModel.from_xml_path(str(folder / "avatar.xml"))
            height = float(design["body"]["height_m"])
        else:
            from retarget.avatar_builder import build_avatar_xml

            model = mujoco.MjModel.from_xml_string(build_avatar_xml(height_m))
            height = float(height_m)
    except ValueError as err:  # MuJoCo's compile errors
        raise AvatarError(f"cannot compile the avatar model in {folder}: {err}") from err
    joints = _joint_specs(model, design)
    keyframes = {model.key(i).name: model.key(i).qpos.copy() for i in range(model.nkey)}
    if "rest" not in keyframes:
        raise AvatarError("avatar.xml has no <key name='rest'> keyframe")
    data = mujoco.MjData(model)
    data.qpos[:] = keyframes["rest"]
    mujoco.mj_kinematics(model, data)
    fapu = _fapu_from_face(model, data)
    return Avatar(model=model, joints=joints, keyframes=keyframes, fapu=fapu, height_m=height)
