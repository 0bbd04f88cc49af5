"""Building an :class:`~retarget.avatar.Avatar` from a model and a map.

:func:`load_avatar` loads the shipped avatar (``avatar_model/avatar.xml``, its BAP/FAP ids from
``avatar.toml``, its map from :func:`shipped_map`). :func:`load_avatar_model` loads any MJCF
humanoid with a map (``--avatar MODEL.xml [--avatar-map MAP.toml]``): the model is compiled, turned
into the world convention (x = its left, y = backwards, z = up), a free root joint is removed (the
pelvis is fixed, as the shipped avatar's), hand sites and the carrier joints of a FAP-only head are
added where the map asks, and the ``front`` and ``operator`` cameras where the model has none; then
the map is checked against the model (names, arm chains, freedom, the mirror).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar.avatar_map import (
    ADDED_HAND_SITE,
    HEAD_CARRIER_BODY,
    HEAD_CARRIER_JOINTS,
    SIDES,
    ArmMap,
    AvatarMap,
    HeadMap,
    JointIds,
    load_map,
)
from retarget.avatar.kinematics import (
    ancestors,
    arm_reach,
    body_geoms,
    extent_along,
    hand_jacobian_rank,
    subtree_bodies,
)
from retarget.avatar.model import JOINT_KINDS, Avatar, JointSpec
from retarget.exceptions import AvatarError, ConfigError
from retarget.fba.fapu import Fapu
from retarget.resources import avatar_model_dir, load_toml

logger = logging.getLogger(__name__)

#: The shipped avatar's palm-centre sites, by the person's side.
HAND_SITES = {"right": "r_hand", "left": "l_hand"}
#: The shipped avatar's hand centres of gravity as a camera sees them (palm and fingers): what IK
#: drives, since it is what the tracker measures.
HAND_POINT_SITES = {"right": "r_hand_centre", "left": "l_hand_centre"}
#: Geoms of one hand of the shipped avatar (prefix ``r_``/``l_``): what a camera sees as the hand.
HAND_GEOMS = ("palm", "fingers", "thumb")
#: The shipped avatar's face skin geoms: what a skin tracker sees as the face (hair and eyes excluded).
FACE_SKIN_GEOMS = ("head", "lower_face", "nose", "chin", "r_ear", "l_ear")
#: The shipped avatar's arm joints the IK moves, per side (prefix ``r_``/``l_``), shoulder to wrist.
ARM_DOFS = (
    "shoulder_flexion",
    "shoulder_abduct",
    "shoulder_twisting",
    "elbow_flexion",
    "elbow_twisting",
    "wrist_flexion",
    "wrist_pivot",
)
#: The shipped avatar's geoms that must not pass through the body, per side (prefix ``r_``/``l_``).
ARM_GEOMS = ("forearm", "palm", "fingers")
#: The shipped avatar's body geoms the arms must stay out of.
BODY_GEOMS = ("chest", "abdomen", "pelvis", "head", "lower_face", "neck")
#: The shipped avatar's bodies as humanoid bones (Unity's HumanBodyBones names).
SHIPPED_BONES = {
    "Hips": "sacrum",
    "Spine": "l3",
    "Chest": "t6",
    "Neck": "c4",
    "Head": "skull",
    "LeftEye": "l_eyeball",
    "RightEye": "r_eyeball",
    "Jaw": "jaw",
    "LeftShoulder": "l_clavicle",
    "LeftUpperArm": "l_upperarm",
    "LeftLowerArm": "l_forearm",
    "LeftHand": "l_hand",
    "RightShoulder": "r_clavicle",
    "RightUpperArm": "r_upperarm",
    "RightLowerArm": "r_forearm",
    "RightHand": "r_hand",
}
#: Canonical arm poses [deg] the shipped avatar's IK tries when re-seeding, for the right arm (the
#: left one mirrored): relaxed, hand in front of the belly, arm straight forward, out to the side,
#: up, hand to the opposite shoulder, forearm out with the elbow low.
SHIPPED_SEEDS_DEG = (
    (10.0, 8.0, 0.0, 25.0),
    (60.0, 10.0, 20.0, 60.0),
    (90.0, 0.0, 0.0, 0.0),
    (30.0, 60.0, -10.0, 30.0),
    (150.0, 20.0, 0.0, 20.0),
    (60.0, -10.0, 60.0, 120.0),
    (20.0, 30.0, -60.0, 100.0),
)
#: Folder of the maps shipped for known models (``<model file stem>.toml``).
MAPS_DIR = "maps"
#: Per head role, the world axis its joints turn about for a positive angle, and what that does.
HEAD_AXES = {
    "turn": (np.array([0.0, 0.0, 1.0]), "turn the head to its own left"),
    "nick": (np.array([1.0, 0.0, 0.0]), "nod the head down"),
    "roll": (np.array([0.0, -1.0, 0.0]), "lean the head to its right"),
}
HEAD_AXIS_COS = 0.7
#: Smallest |cos| between a right hinge axis, mirrored, and its left partner for the mirror to hold.
MIRROR_COS = 0.98
#: The front camera frames the upper body: its centre this many arm reaches below the shoulders ...
FRONT_CENTRE_REACHES = 0.26
#: ... and half its view this many arm reaches high (the shipped avatar's camera, in its reach).
FRONT_HALF_VIEW_REACHES = 1.39
FRONT_FOVY_DEG = 42.0
#: The smallest offscreen buffer a model gets (the run's avatar panel is up to 960x720).
MIN_OFFSCREEN = (1280, 720)


def shipped_map() -> AvatarMap:
    """The shipped avatar's map: the first map (``avatar_model/maps/avatar.toml`` is this, written out)."""
    return _shipped_map()


@functools.lru_cache(maxsize=1)
def _shipped_map() -> AvatarMap:
    design = load_toml(avatar_model_dir() / "avatar.toml")
    arms = {}
    for side, prefix in (("right", "r"), ("left", "l")):
        arms[side] = ArmMap(
            joints=tuple(f"{prefix}_{dof}" for dof in ARM_DOFS),
            shoulder=f"{prefix}_upperarm",
            hand_site=HAND_POINT_SITES[side],
            elbow=f"{prefix}_forearm",
            wrist=f"{prefix}_hand",
            collision_geoms=tuple(f"{prefix}_{g}" for g in ARM_GEOMS),
            hand_geoms=tuple(f"{prefix}_{g}" for g in HAND_GEOMS),
        )
    head = HeadMap(
        body="skull",
        turn=("skullbase_torsion",),
        nick=("skullbase_tilt",),
        roll=("skullbase_roll",),
        yaw_sum=("vc4_torsion", "skullbase_torsion"),
        pitch_sum=("vc4_tilt", "skullbase_tilt"),
        roll_sum=("vc4_roll", "skullbase_roll"),
        face_geoms=FACE_SKIN_GEOMS,
        aim_sites=("r_pupil", "l_pupil"),
    )
    seeds = tuple(
        {
            "r_shoulder_flexion": flex,
            "r_shoulder_abduct": -abd,
            "r_shoulder_twisting": twist,
            "r_elbow_flexion": elbow,
        }
        for flex, abd, twist, elbow in SHIPPED_SEEDS_DEG
    )
    return AvatarMap(
        name="retarget_avatar",
        arms=arms,
        head=head,
        body_geoms=BODY_GEOMS,
        bones=dict(SHIPPED_BONES),
        joints=tuple(_ids_of_design(entry) for entry in design["joint"]),
        height_m=float(design["body"]["height_m"]),
        floor=False,
        seeds_deg=seeds,
    )


def _ids_of_design(entry: Mapping) -> JointIds:
    return JointIds(
        name=entry["name"],
        bap=entry.get("bap"),
        bap_sum=tuple(entry.get("bap_sum", ())),
        fap=entry.get("fap"),
        fap_alt=entry.get("fap_alt"),
        fap_fallback=tuple(entry.get("fap_fallback", ())),
        lever_site=entry.get("lever_site"),
    )


# -- the shipped avatar ---------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def load_avatar(height_m: float | None = None) -> Avatar:
    """Load the shipped avatar (cached).

    Args:
        height_m: body height [m]; ``None`` loads the shipped ``avatar.xml`` (the default height
            of ``avatar.toml``), any other height builds the MJCF anew.

    Raises:
        AvatarError: the model files are missing or inconsistent.
    """
    folder = avatar_model_dir()
    design = load_toml(folder / "avatar.toml")
    factory: Callable[[], mujoco.MjSpec]
    try:
        if height_m is None:
            model = mujoco.MjModel.from_xml_path(str(folder / "avatar.xml"))
            height = float(design["body"]["height_m"])
            path = folder / "avatar.xml"

            def factory() -> mujoco.MjSpec:
                return mujoco.MjSpec.from_file(str(path))

        else:
            from retarget.avatar_builder import build_avatar_xml

            xml = build_avatar_xml(height_m)
            model = mujoco.MjModel.from_xml_string(xml)
            height = float(height_m)

            def factory() -> mujoco.MjSpec:
                return mujoco.MjSpec.from_string(xml)

    except ValueError as err:  # MuJoCo's compile errors
        raise AvatarError(f"cannot compile the avatar model in {folder}: {err}") from err
    amap = replace(shipped_map(), height_m=height)
    _design_joints_match(model, design)
    return _assemble(model, amap, source=None, spec_factory=factory, height_m=height, shipped=True)


def _design_joints_match(model: mujoco.MjModel, design: dict) -> None:
    """The shipped avatar.xml and avatar.toml describe the same joints of the same kinds."""
    by_name = {j["name"]: j for j in design["joint"]}
    for i in range(model.njnt):
        jnt = model.joint(i)
        entry = by_name.get(jnt.name)
        if entry is None:
            raise AvatarError(
                f"joint {jnt.name!r} of avatar.xml is not described in avatar.toml; "
                "regenerate avatar.xml with `python -m retarget.avatar_builder`"
            )
        if JOINT_KINDS.get(int(jnt.type[0])) != entry["kind"]:
            raise AvatarError(
                f"joint {jnt.name!r} is a {jnt.type} joint in avatar.xml but "
                f"{entry['kind']!r} in avatar.toml; regenerate avatar.xml"
            )
    missing = sorted(set(by_name) - {model.joint(i).name for i in range(model.njnt)})
    if missing:
        raise AvatarError(
            f"avatar.toml describes joints missing from avatar.xml: {missing}; "
            "regenerate avatar.xml with `python -m retarget.avatar_builder`"
        )


# -- any MJCF humanoid ----------------------------------------------------------------------------


def shipped_map_for(model_path: str | Path) -> Path | None:
    """The map shipped for a known model (by file name), or ``None``."""
    path = avatar_model_dir() / MAPS_DIR / f"{Path(model_path).stem}.toml"
    return path if path.is_file() else None


def load_avatar_model(model_path: str | Path, avatar_map: str | Path | AvatarMap | None = None) -> Avatar:
    """Load any MJCF humanoid as the avatar (cached by path and file times).

    Args:
        model_path: the MJCF file.
        avatar_map: its map (a TOML path or an :class:`AvatarMap`); ``None`` takes the map
            shipped for a known model of that file name (``avatar_model/maps/``).

    Raises:
        AvatarError: the model does not compile, there is no map for it, or the map does not fit
            the model (names that do not exist, an arm chain without enough freedom, hinge axes
            that make the mirror ambiguous); the message says which and lists the valid choices.
        ConfigError: the map file is malformed.
    """
    path = Path(model_path).expanduser().resolve()
    if not path.is_file():
        raise AvatarError(f"avatar model not found: {model_path}")
    if avatar_map is None:
        found = shipped_map_for(path)
        if found is None:
            raise AvatarError(
                f"no avatar map for {path.name}: give one with --avatar-map MAP.toml "
                f"(`retarget avatar check {model_path}` proposes one); maps are shipped for: "
                f"{sorted(p.stem + '.xml' for p in (avatar_model_dir() / MAPS_DIR).glob('*.toml'))}"
            )
        avatar_map = found
    if isinstance(avatar_map, AvatarMap):
        return _load_mapped(path, path.stat().st_mtime_ns, avatar_map.to_toml(), "its map")
    map_path = Path(avatar_map).expanduser().resolve()
    if not map_path.is_file():
        raise ConfigError(f"avatar map not found: {avatar_map}")
    load_map(map_path)  # a malformed file is reported with its name
    return _load_mapped(path, path.stat().st_mtime_ns, map_path.read_text(encoding="utf-8"), map_path.name)


@functools.lru_cache(maxsize=8)
def _load_mapped(path: Path, _mtime: int, map_text: str, map_name: str) -> Avatar:
    """Load ``path`` with the map ``map_text`` (TOML; cached on the model's time and the map's text)."""
    from retarget.resources import tomllib

    amap = AvatarMap.from_dict(tomllib.loads(map_text), where=map_name)
    where = f"{path.name} with {map_name}"
    base = _prepared_spec(path, amap, cameras=None)
    try:
        model = base.compile()
    except ValueError as err:
        raise AvatarError(f"cannot compile the avatar model {path}: {_one_line(err)}") from err
    _check_map(model, amap, where)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    lift = -_lowest_point(model, data) if amap.floor else 0.0
    lifted = _prepared_spec(path, amap, cameras=None, lift_m=lift).compile()
    cameras = _camera_poses(lifted, amap)
    spec = _prepared_spec(path, amap, cameras=cameras, lift_m=lift)
    try:
        model = spec.compile()
    except ValueError as err:
        raise AvatarError(
            f"cannot compile the avatar model {path} with its cameras: {_one_line(err)}"
        ) from err

    def factory() -> mujoco.MjSpec:
        return _prepared_spec(path, amap, cameras=cameras, lift_m=lift)

    avatar = _assemble(model, amap, source=path, spec_factory=factory, height_m=None, shipped=False)
    if amap.ready_deg is None and not any(model.key(i).name == "ready" for i in range(model.nkey)):
        avatar = _with_keyframe(avatar, "ready", _computed_ready(avatar))
        logger.info("%s: no [pose.ready] in the map; computed one with the arms hanging", path.name)
    return avatar


def _one_line(err: BaseException) -> str:
    """MuJoCo's multi-line compiler messages as one line."""
    return "; ".join(line.strip() for line in str(err).splitlines() if line.strip())


def _axis_vector(axis: str) -> npt.NDArray[np.float64]:
    v = np.zeros(3)
    v["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return v


def world_rotation(up: str, forward: str) -> npt.NDArray[np.float64]:
    """(3, 3) rotation from a model's axes (``up``, ``forward``) to the world's (x left, y back, z up)."""
    u, f = _axis_vector(up), _axis_vector(forward)
    left = np.cross(u, f)  # world: z x (-y) = x
    model_axes = np.column_stack([left, -f, u])  # the model's directions of world x, y, z
    return model_axes.T


def _quat_of(rotation: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rotation.reshape(-1))
    return q


def _prepared_spec(
    path: Path, amap: AvatarMap, *, cameras: Mapping[str, tuple] | None, lift_m: float = 0.0
) -> mujoco.MjSpec:
    """The model as an MjSpec in the world convention, with the map's additions.

    Args:
        path: the MJCF.
        amap: its map.
        cameras: name -> (position [m], xyaxes, fovy [deg]) of the cameras to add.
        lift_m: raise the model by this [m] (its lowest point to the floor, z = 0); planes stay.
    """
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as err:
        raise AvatarError(f"cannot read the avatar model {path}: {_one_line(err)}") from err
    rotation = world_rotation(amap.up, amap.forward)
    if not np.allclose(rotation, np.eye(3)):
        quat = _quat_of(rotation)
        world = spec.worldbody
        for item in (*world.bodies, *world.geoms, *world.sites, *world.cameras, *world.lights, *world.frames):
            _turn(spec, item, rotation, quat)
        # gravity points down the turned model, however its file had it
        spec.option.gravity = [0.0, 0.0, -float(np.linalg.norm(spec.option.gravity))]
    if lift_m:
        world = spec.worldbody
        for item in (*world.bodies, *world.sites, *world.cameras, *world.lights, *world.frames, *world.geoms):
            if getattr(item, "type", None) == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            item.pos = np.asarray(item.pos, dtype=np.float64) + [0.0, 0.0, lift_m]
    removed_free = False
    for body in spec.worldbody.bodies:
        for joint in list(body.joints):
            if joint.type == mujoco.mjtJoint.mjJNT_FREE:
                spec.delete(joint)
                removed_free = True
    if removed_free:
        for key in list(spec.keys):  # their qpos no longer fit
            spec.delete(key)
    for side in SIDES:
        arm = amap.arm(side)
        if arm.hand_body is not None:
            body = spec.body(arm.hand_body)
            if body is None:
                raise AvatarError(
                    f"[arm.{side}] hand_body {arm.hand_body!r} is not a body of {path.name}; "
                    f"bodies: {[b.name for b in spec.bodies if b.name]}"
                )
            body.add_site(
                name=ADDED_HAND_SITE.format(side=side),
                pos=list(arm.hand_offset_m),
                size=[0.01, 0.01, 0.01],
                group=5,
            )
    if amap.head.fap_only:
        unit = 1.0 if spec.compiler.degree else math.pi / 180.0  # the MJCF's angle unit
        carrier = spec.worldbody.add_body(name=HEAD_CARRIER_BODY, mass=1e-3, inertia=[1e-7] * 3)
        for role, axis, limit_deg in (("turn", [0, 0, 1], 90.0), ("nick", [1, 0, 0], 60.0)):
            carrier.add_joint(
                name=HEAD_CARRIER_JOINTS[role],
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=axis,
                range=[-limit_deg * unit, limit_deg * unit],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            )
    visual = spec.visual.global_
    visual.offwidth = max(int(visual.offwidth), MIN_OFFSCREEN[0])
    visual.offheight = max(int(visual.offheight), MIN_OFFSCREEN[1])
    # The shipped avatar's CPU-cheap quality (avatar.toml [render]): no MSAA, coarser spheres.
    render = load_toml(avatar_model_dir() / "avatar.toml")["render"]
    quality = spec.visual.quality
    quality.offsamples = int(render["offsamples"])
    quality.numslices = int(render["numslices"])
    quality.numstacks = int(render["numstacks"])
    for name, (pos, xyaxes, fovy) in (cameras or {}).items():
        spec.worldbody.add_camera(name=name, pos=list(pos), fovy=fovy, quat=_xyaxes_quat(xyaxes))
    return spec


def _xyaxes_quat(xyaxes: tuple[float, ...]) -> npt.NDArray[np.float64]:
    """The (w, x, y, z) quaternion of a frame given by its x and y axes (MJCF's ``xyaxes``)."""
    x = np.asarray(xyaxes[:3], dtype=np.float64)
    x /= np.linalg.norm(x)
    y = np.asarray(xyaxes[3:], dtype=np.float64)
    y -= (y @ x) * x
    y /= np.linalg.norm(y)
    return _quat_of(np.column_stack([x, y, np.cross(x, y)]))


def _turn(
    spec: mujoco.MjSpec, item: Any, rotation: npt.NDArray[np.float64], quat: npt.NDArray[np.float64]
) -> None:
    """Turn a child of the world body about the world origin (position and orientation).

    ``item``: an MjsBody, MjsGeom, MjsSite, MjsCamera or MjsLight (a light has no frame).
    """
    item.pos = rotation @ np.asarray(item.pos, dtype=np.float64)
    if not hasattr(item, "quat"):  # a light: a direction, no frame
        item.dir = rotation @ np.asarray(item.dir, dtype=np.float64)
        return
    own = np.asarray(item.quat, dtype=np.float64)
    alt = getattr(item, "alt", None)
    if alt is not None and alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
        own = np.asarray(spec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, alt))
        alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, quat, own)
    item.quat = q


# -- checks of a map against its model ------------------------------------------------------------


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or "" for i in range(count)]


def _require(model: mujoco.MjModel, kind: str, name: str, where: str) -> int:
    obj, count = {
        "joint": (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        "body": (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        "site": (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
        "geom": (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
    }[kind]
    index = mujoco.mj_name2id(model, obj, name)
    if index < 0:
        valid = [n for n in _names(model, obj, count) if n]
        raise AvatarError(f"{where}: {kind} {name!r} does not exist; {kind}s in the model: {valid}")
    return int(index)


def _check_map(model: mujoco.MjModel, amap: AvatarMap, where: str) -> None:
    """Every name of the map exists; the arm chains reach; the mirror is unambiguous."""
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        if kind not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            raise AvatarError(
                f"{where}: joint {model.joint(j).name!r} is a {mujoco.mjtJoint(kind).name} joint; an "
                "avatar has hinge and slide joints (and a free root joint, which is removed)"
            )
    for side in SIDES:
        arm = amap.arm(side)
        label = f"{where} [arm.{side}]"
        site = _require(model, "site", arm.resolved_hand_site(side), label)
        hand_body = int(model.site_bodyid[site])
        chain = set(ancestors(model, hand_body))
        _require(model, "body", arm.shoulder, f"{label} shoulder")
        for key in ("elbow", "wrist"):
            if getattr(arm, key) is not None:
                _require(model, "body", getattr(arm, key), f"{label} {key}")
        for name in arm.collision_geoms + arm.hand_geoms:
            _require(model, "geom", name, label)
        dofs, qpos = [], []
        for name in arm.joints:
            j = _require(model, "joint", name, f"{label} joints")
            if int(model.jnt_bodyid[j]) not in chain:
                raise AvatarError(
                    f"{label}: joint {name!r} does not move the hand (its body "
                    f"{model.body(int(model.jnt_bodyid[j])).name!r} is not on the chain to "
                    f"{model.body(hand_body).name!r}); joints on that chain: "
                    f"{[model.joint(k).name for k in range(model.njnt) if int(model.jnt_bodyid[k]) in chain]}"
                )
            dofs.append(int(model.jnt_dofadr[j]))
            qpos.append(int(model.jnt_qposadr[j]))
        rank = hand_jacobian_rank(model, dofs, qpos, site)
        if rank < 3:
            raise AvatarError(
                f"{label}: the arm chain {list(arm.joints)} cannot reach: its joints move the hand "
                f"in {rank} direction(s) only, a hand target needs 3 (add shoulder or elbow joints)"
            )
    head = amap.head
    _require(model, "body", head.body, f"{where} [head] body")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for role in ("turn", "nick", "roll"):
        axis, sense = HEAD_AXES[role]
        for name in getattr(head, role):
            j = _require(model, "joint", name, f"{where} [head] {role}")
            if float(data.xaxis[j] @ axis) < HEAD_AXIS_COS:
                raise AvatarError(
                    f"{where} [head] {role}: joint {name!r} turns about "
                    f"{np.round(data.xaxis[j], 3).tolist()} "
                    f"(world: x left, y back, z up); a positive {role} must {sense}, about "
                    f"{axis.tolist()} (check [model] up/forward, or map another joint)"
                )
    for name in head.yaw_joints + head.pitch_joints + head.roll_joints:
        _require(model, "joint", name, f"{where} [head] sums")
    for name in head.face_geoms + amap.body_geoms:
        _require(model, "geom", name, f"{where} geoms")
    for name in head.aim_sites:
        _require(model, "site", name, f"{where} [head] aim_sites")
    for bone, body in amap.bones.items():
        _require(model, "body", body, f"{where} [bones] {bone}")
    for entry in amap.joints:
        _require(model, "joint", entry.name, f"{where} [[joint]]")
        if entry.lever_site is not None:
            _require(model, "site", entry.lever_site, f"{where} [[joint]] {entry.name} lever_site")
    for table, values in (
        ("[pose.ready]", amap.ready_deg or {}),
        *(("[[ik.seed]]", s) for s in amap.seeds_deg),
    ):
        for name in values:
            _require(model, "joint", name, f"{where} {table}")


def mirror_signs(model: mujoco.MjModel, amap: AvatarMap, where: str = "the avatar map") -> dict:
    """Per pair (right joint, left joint) of arm joints: +1 or -1, the mirror of the right angle.

    The world's mirror plane is x = 0 (left and right). A hinge axis is a pseudovector: mirrored,
    (ax, ay, az) becomes (ax, -ay, -az). The left joint takes the mirrored right angle when its
    axis is that mirror image (+1), or its negative when it is the opposite (-1).

    Raises:
        AvatarError: the arms have different numbers of joints, or an axis pair is neither.
    """
    if not amap.mirror:
        return {}
    right, left = amap.arm("right").joints, amap.arm("left").joints
    if len(right) != len(left):
        raise AvatarError(
            f"{where}: the arms have {len(right)} and {len(left)} IK joints, so the left cannot mirror "
            "the right; list them in the same order on both sides, or set [model] mirror = false"
        )
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = {}
    for r, lft in zip(right, left, strict=True):
        a_r = data.xaxis[model.joint(r).id] * np.array([1.0, -1.0, -1.0])
        a_l = data.xaxis[model.joint(lft).id]
        cos = float(a_r @ a_l / (np.linalg.norm(a_r) * np.linalg.norm(a_l)))
        if abs(cos) < MIRROR_COS:
            raise AvatarError(
                f"{where}: the hinge axes of {r!r} ({np.round(data.xaxis[model.joint(r).id], 3).tolist()}) "
                f"and {lft!r} ({np.round(a_l, 3).tolist()}) make the mirror ambiguous: mirrored "
                f"through the x = 0 plane they are {math.degrees(math.acos(min(abs(cos), 1.0))):.0f} deg "
                "apart (0 or 180 expected); pair the joints in the same order on both sides, check "
                "[model] up/forward, or set [model] mirror = false"
            )
        out[(r, lft)] = 1.0 if cos > 0 else -1.0
    return out


# -- assembling ----------------------------------------------------------------------------------


def _parts(model: mujoco.MjModel, amap: AvatarMap, fap_joints: set[str]) -> dict[str, str]:
    """Joint name -> body part: the arms from their shoulder girdles down, the neck and head, the torso."""
    parts: dict[str, str] = {}

    def joints_of(bodies: set[int]) -> list[str]:
        return [model.joint(j).name for j in range(model.njnt) if int(model.jnt_bodyid[j]) in bodies]

    for side, bone in (("right", "RightShoulder"), ("left", "LeftShoulder")):
        arm = amap.arm(side)
        if bone in amap.bones:
            top = model.body(amap.bones[bone]).id
        else:
            top = int(model.jnt_bodyid[model.joint(arm.joints[0]).id])
        for name in joints_of(set(subtree_bodies(model, top))):
            parts[name] = f"{side}_arm"
    head_body = model.body(amap.head.body).id
    neck_top = model.body(amap.bones["Neck"]).id if "Neck" in amap.bones else head_body
    head = amap.head
    for name in joints_of(set(subtree_bodies(model, neck_top))):
        if name not in fap_joints and name not in parts:
            parts[name] = "head"
    for name in head.turn_joints + head.nick_joints + head.roll + head.yaw_joints + head.pitch_joints:
        parts.setdefault(name, "head")
    for name in head.roll_joints:
        parts.setdefault(name, "head")
    for name in joints_of(set(ancestors(model, head_body))):
        parts.setdefault(name, "torso")
    return parts


def _joint_specs(model: mujoco.MjModel, amap: AvatarMap, where: str) -> tuple[JointSpec, ...]:
    ids = {entry.name: entry for entry in amap.joints}
    carrier_alt = {HEAD_CARRIER_JOINTS["nick"]: 48, HEAD_CARRIER_JOINTS["turn"]: 49}
    fap_joints = {e.name for e in amap.joints if e.fap is not None}
    parts = _parts(model, amap, fap_joints)
    specs = []
    for i in range(model.njnt):
        jnt = model.joint(i)
        kind = JOINT_KINDS.get(int(jnt.type[0]))
        if kind is None:
            raise AvatarError(f"{where}: joint {jnt.name!r} is neither a hinge nor a slide joint")
        entry = ids.get(jnt.name) or JointIds(name=jnt.name, fap_alt=carrier_alt.get(jnt.name))
        limited = bool(model.jnt_limited[i])
        lo, hi = (float(jnt.range[0]), float(jnt.range[1])) if limited else (-math.inf, math.inf)
        specs.append(
            JointSpec(
                name=jnt.name,
                kind=kind,
                qpos_index=int(jnt.qposadr[0]),
                dof_index=int(jnt.dofadr[0]),
                range=(lo, hi),
                bap=entry.bap,
                bap_sum=entry.bap_sum,
                fap=entry.fap,
                fap_alt=entry.fap_alt,
                fap_fallback=entry.fap_fallback,
                lever_site=entry.lever_site,
                bap_scale=entry.bap_scale,
                bap_offset=math.radians(entry.bap_offset_deg),
                part=parts.get(jnt.name),
            )
        )
    return tuple(specs)


def _fapu_from_face(model: mujoco.MjModel, data: mujoco.MjData) -> Fapu:
    """Measure the five FAPU reference distances on the neutral face's sites."""

    def pos(name: str) -> npt.NDArray[np.float64]:
        site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site_id < 0:
            raise AvatarError(f"the avatar's face lacks the FAPU site {name!r}")
        return data.site_xpos[site_id]

    irisd = np.mean([np.linalg.norm(pos(f"{s}_iris_top") - pos(f"{s}_iris_bottom")) for s in ("r", "l")])
    es = np.linalg.norm(pos("r_pupil") - pos("l_pupil"))
    eye_z = 0.5 * (pos("r_pupil")[2] + pos("l_pupil")[2])
    ens = eye_z - pos("nose_bottom")[2]
    mns = pos("nose_bottom")[2] - pos("mouth_centre")[2]
    mw = np.linalg.norm(pos("r_cornerlip_neutral") - pos("l_cornerlip_neutral"))
    return Fapu(irisd=float(irisd), es=float(es), ens=float(ens), mns=float(mns), mw=float(mw))


def _body_geoms_no_planes(model: mujoco.MjModel) -> list[int]:
    geoms = body_geoms(model, range(1, model.nbody))
    return [g for g in geoms if int(model.geom_type[g]) != mujoco.mjtGeom.mjGEOM_PLANE]


def _lowest_point(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Height [m] of the lowest point of the body's geoms (the soles, for a standing humanoid)."""
    return float(-extent_along(model, data, _body_geoms_no_planes(model), [0.0, 0.0, -1.0]))


def _measured_height(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    geoms = _body_geoms_no_planes(model)
    top = extent_along(model, data, geoms, [0.0, 0.0, 1.0])
    return float(top - _lowest_point(model, data))


def _assemble(
    model: mujoco.MjModel,
    amap: AvatarMap,
    *,
    source: Path | None,
    spec_factory: Callable[[], mujoco.MjSpec],
    height_m: float | None,
    shipped: bool,
) -> Avatar:
    where = f"{source.name if source else 'avatar.xml'}"
    joints = _joint_specs(model, amap, where)
    keyframes = {model.key(i).name: model.key(i).qpos.copy() for i in range(model.nkey)}
    if shipped and "rest" not in keyframes:
        raise AvatarError("avatar.xml has no <key name='rest'> keyframe")
    if "rest" not in keyframes:  # the model's zero pose, within its joint limits
        lower = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 0], -np.inf)
        upper = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 1], np.inf)
        keyframes["rest"] = np.clip(model.qpos0, lower[_qpos_joint(model)], upper[_qpos_joint(model)])
    if amap.ready_deg is not None:
        keyframes["ready"] = _pose_from_deg(model, keyframes["rest"], amap.ready_deg)
    elif "ready" not in keyframes:
        keyframes["ready"] = keyframes["rest"].copy()  # replaced by a computed one (loader)
    data = mujoco.MjData(model)
    data.qpos[:] = keyframes["rest"]
    mujoco.mj_kinematics(model, data)
    try:
        fapu: Fapu | None = _fapu_from_face(model, data)
    except AvatarError:
        if shipped:
            raise
        fapu = None
    signs = mirror_signs(model, amap, where)
    height = height_m if height_m is not None else amap.height_m
    if height is None:
        height = _measured_height(model, data)
    avatar = Avatar(
        model=model,
        joints=joints,
        keyframes=keyframes,
        fapu=fapu,
        height_m=float(height),
        map=amap,
        source=source,
        mirror_signs=signs,
        spec_factory=spec_factory,
    )
    if not shipped:
        avatar = replace(avatar, size_ratio=arm_length(avatar) / arm_length(load_avatar()))
    return avatar


def _qpos_joint(model: mujoco.MjModel) -> npt.NDArray[np.intp]:
    """The joint of each qpos entry (hinge and slide joints: one entry each)."""
    return np.array([int(np.flatnonzero(model.jnt_qposadr == i)[0]) for i in range(model.nq)], dtype=np.intp)


def _pose_from_deg(
    model: mujoco.MjModel, base: npt.ArrayLike, values: Mapping[str, float]
) -> npt.NDArray[np.float64]:
    q = np.array(base, dtype=np.float64)
    for name, deg in values.items():
        j = model.joint(name)
        value = math.radians(deg) if int(j.type[0]) == int(mujoco.mjtJoint.mjJNT_HINGE) else deg
        q[int(j.qposadr[0])] = value
    return q


def arm_length(avatar: Avatar) -> float:
    """Mean over the arms of the largest shoulder-to-hand distance [m] (the size a person is scaled to)."""
    return _arm_length(avatar)


@functools.lru_cache(maxsize=8)
def _arm_length(avatar: Avatar) -> float:
    model = avatar.model
    reaches = []
    for side in SIDES:
        arm = avatar.map.arm(side)
        reaches.append(
            arm_reach(
                model,
                [avatar.joint(n).qpos_index for n in arm.joints],
                model.site(avatar.hand_site(side)).id,
                avatar.body_id(arm.shoulder),
                base_qpos=avatar.rest_qpos,
            )
        )
    return float(np.mean(reaches))


def _with_keyframe(avatar: Avatar, name: str, qpos: npt.NDArray[np.float64]) -> Avatar:
    keyframes = dict(avatar.keyframes)
    keyframes[name] = np.array(qpos, dtype=np.float64)
    return replace(avatar, keyframes=keyframes)


#: Where a hanging hand is put to compute a ready pose: from the shoulder, in arm lengths, along
#: (outwards, forwards, down) -- the shipped avatar's ready hand is at (0.07, 0.28, -0.93).
READY_HAND_REACHES = (0.10, 0.30, -0.88)


def _computed_ready(avatar: Avatar) -> npt.NDArray[np.float64]:
    """Arms hanging a little forward: the IK's solution for hands below the shoulders."""
    from retarget.ik import HandIK

    ik = HandIK(avatar)
    data = avatar.new_data()
    out_x, fwd, down = READY_HAND_REACHES
    targets = {}
    for side in SIDES:
        shoulder = avatar.shoulder_position(data, side)
        outward = 1.0 if side == "left" else -1.0  # x is the avatar's left
        reach = ik.reach_m[side]
        targets[side] = shoulder + reach * np.array([outward * out_x, -fwd, down])
    result = None
    for _ in range(60):
        result = ik.solve(targets)
    assert result is not None
    return result.qpos


def head_top(model: mujoco.MjModel, data: mujoco.MjData, head_body: int) -> float:
    """Height [m] of the highest point of the head's geoms (its subtree's) in ``data``."""
    geoms = body_geoms(model, subtree_bodies(model, head_body))
    if not geoms:
        return float(data.xpos[head_body][2])
    return extent_along(model, data, geoms, [0.0, 0.0, 1.0])


def _camera_poses(model: mujoco.MjModel, amap: AvatarMap) -> dict[str, tuple]:
    """The ``front`` and ``operator`` cameras for a model that has neither (as the shipped avatar's)."""
    names = {model.camera(i).name for i in range(model.ncam)}
    design = load_toml(avatar_model_dir() / "avatar.toml")["camera"]
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    shoulders = np.array([data.xpos[model.body(amap.arm(s).shoulder).id] for s in SIDES])
    reach = _rough_reach(model, amap, data)
    centre_x, centre_y = float(shoulders[:, 0].mean()), float(shoulders[:, 1].mean())
    top = head_top(model, data, model.body(amap.head.body).id)
    out: dict[str, tuple] = {}
    if "front" not in names:
        centre_z = float(shoulders[:, 2].mean()) - FRONT_CENTRE_REACHES * reach
        half_view = FRONT_HALF_VIEW_REACHES * reach
        distance = half_view / math.tan(math.radians(FRONT_FOVY_DEG / 2))
        out["front"] = ((centre_x, centre_y - distance, centre_z), (1, 0, 0, 0, 0, 1), FRONT_FOVY_DEG)
    if "operator" not in names:
        op = design["operator"]
        tilt = math.radians(op["tilt_down_deg"])
        position = (centre_x, centre_y - float(op["distance_m"]), top + float(op["above_head_m"]))
        out["operator"] = (position, (1, 0, 0, 0, math.sin(tilt), math.cos(tilt)), float(op["fovy_deg"]))
    return out


def _rough_reach(model: mujoco.MjModel, amap: AvatarMap, data: mujoco.MjData) -> float:
    """Shoulder-to-hand distance summed along the chain at rest [m] (an arm's length, before checks)."""
    lengths = []
    for side in SIDES:
        arm = amap.arm(side)
        site = model.site(arm.resolved_hand_site(side)).id
        points = [data.site_xpos[site]]
        body = int(model.site_bodyid[site])
        shoulder = model.body(arm.shoulder).id
        while body not in (shoulder, 0):
            points.append(data.xpos[body])
            body = int(model.body_parentid[body])
        points.append(data.xpos[shoulder])
        lengths.append(sum(float(np.linalg.norm(a - b)) for a, b in zip(points, points[1:], strict=False)))
    return float(np.mean(lengths))
