"""An avatar's map: what the parts of an MJCF humanoid are, as data (a TOML file).

The pipeline knows a humanoid only through its map: per side the hand the IK drives and the arm
joints it may move, the shoulder and head landmarks for scale and framing, the joints that take the
tracked head turn and nick (or a FAP-only head), the geoms kept apart by collision avoidance, the
humanoid bones (Unity's HumanBodyBones names, for VMC and BVH retargeting), optionally a BAP/FAP id
per joint, and the model's axis and mirror convention. The shipped avatar is the first map
(``avatar_model/maps/avatar.toml`` describes it); ``retarget avatar check MODEL.xml`` proposes one
for another model. The format::

    [model]
    name = "humanoid_CMU_V2020"
    up = "+y"            # the model's up axis, and where its face looks: turned into x = left,
    forward = "+z"       #   y = backwards, z = up on loading
    mirror = true        # the left arm mirrors the right: checked from the hinge axes
    height_m = 1.60      # optional; default measured from the geoms
    floor = true         # raise or lower the model until its lowest point is at z = 0 (default)

    [arm.right]          # and [arm.left]
    hand_site = "..."    # the site the IK drives, or hand_body = "..." (+ hand_offset_m = [x, y, z],
                         #   in that body's frame, where a site is added)
    joints = [...]       # the joints the IK may move, shoulder to hand (the rest keep their pose)
    shoulder = "..."     # body whose origin is the shoulder joint centre
    elbow = "..."        # body at the elbow (optional)
    wrist = "..."        # body at the wrist (optional)
    collision_geoms = [] # geoms kept out of the body (default: the geoms from the elbow down)
    hand_geoms = []      # what a camera sees as the hand (default: the hand body's geoms)

    [head]
    body = "..."         # the head's body (landmark: its geoms' top is the head top)
    turn = [...]         # joints that take the tracked head turn (> 0: to its own left) ...
    nick = [...]         #   ... and nick (> 0: down); roll = [...] for idle motion
    fap_only = false     # true: the head has no joints; turn and nick go to FAPs 48/49 only
    yaw_sum = [...]      # optional: the joints whose angles add up to FAP 49 (default: turn) ...
    pitch_sum = [...]    #   ... FAP 48 (default: nick) and roll_sum, FAP 50 (default: roll)
    face_geoms = [...]   # what a camera sees as the face (default: the head body's geoms)
    aim_sites = [...]    # the face is measured around the mean of these (default: face geoms' centre)

    [body]
    collision_geoms = [...]  # the torso and head geoms the arms must stay out of

    [bones]              # humanoid bone -> body, Unity HumanBodyBones names (see BONES)
    Hips = "..."

    [pose.ready]         # the IK's posture target and seed [deg] (default: computed, arms hanging)
    joint_name = 10.0

    [[ik.seed]]          # right-arm poses [deg] tried when re-seeding (the left arm mirrored)
    joint_name = 10.0

    [[joint]]            # optional MPEG-4 ids
    name = "..."
    bap = 39             # also: bap_sum, bap_scale, bap_offset_deg, fap, fap_alt, fap_fallback,
                         #   lever_site (see retarget.avatar.JointSpec)

Unknown keys are errors (a typo must not be ignored); the messages name the file and list the
valid keys.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from retarget.exceptions import ConfigError

SIDES = ("right", "left")

#: Humanoid bone names (Unity's HumanBodyBones, the names VMC sends), parents before children.
BONES = (
    "Hips",
    "Spine",
    "Chest",
    "UpperChest",
    "Neck",
    "Head",
    "LeftEye",
    "RightEye",
    "Jaw",
    "LeftShoulder",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightShoulder",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
    "LeftUpperLeg",
    "LeftLowerLeg",
    "LeftFoot",
    "LeftToes",
    "RightUpperLeg",
    "RightLowerLeg",
    "RightFoot",
    "RightToes",
)

#: Axis names of the ``up``/``forward`` convention.
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
#: The world convention every avatar is turned into: x = its left, y = backwards, z = up.
WORLD_UP = "+z"
WORLD_FORWARD = "-y"
#: Name of the site added on a hand body (``hand_body``) for the IK to drive.
ADDED_HAND_SITE = "retarget_{side}_hand"
#: Joints added for a FAP-only head: they carry head turn and nick, and move nothing.
HEAD_CARRIER_BODY = "retarget_head_carrier"
HEAD_CARRIER_JOINTS = {"turn": "retarget_head_turn", "nick": "retarget_head_nick"}


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if not isinstance(value, Sequence) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} must be a name or a list of names; got {value!r}")
    return tuple(value)


def _ints(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, bool) or isinstance(value, int):
        value = [value]
    if not isinstance(value, Sequence) or not all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    ):
        raise ConfigError(f"{where} must be an id or a list of ids; got {value!r}")
    return tuple(value)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number; got {value!r}")
    return float(value)


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table; got {table!r}")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {where}; valid keys: {list(allowed)}")


def _angles(table: Any, where: str) -> dict[str, float]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table of joint = degrees; got {table!r}")
    return {str(k): _number(v, f"{where}.{k}") for k, v in table.items()}


@dataclass(frozen=True)
class ArmMap:
    """One arm of the map (see the module docstring for the TOML keys).

    Attributes:
        joints: the joints the IK moves, shoulder to hand.
        shoulder: body whose origin is the shoulder joint centre.
        hand_site: the site the IK drives, or ``None`` with ``hand_body``.
        hand_body: the body on which a site is added at ``hand_offset_m``, or ``None``.
        hand_offset_m: (3,) the added site in the hand body's frame [m].
        elbow: body at the elbow, or ``None``.
        wrist: body at the wrist, or ``None``.
        collision_geoms: geoms kept out of the body (empty: the geoms from the elbow body down).
        hand_geoms: what a camera sees as the hand (empty: the geoms of the hand's body).
    """

    joints: tuple[str, ...]
    shoulder: str
    hand_site: str | None = None
    hand_body: str | None = None
    hand_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    elbow: str | None = None
    wrist: str | None = None
    collision_geoms: tuple[str, ...] = ()
    hand_geoms: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if (self.hand_site is None) == (self.hand_body is None):
            raise ConfigError("an arm of the avatar map needs exactly one of hand_site and hand_body")
        if not self.joints:
            raise ConfigError("an arm of the avatar map needs the joints the IK may move (joints = [...])")
        if len(set(self.joints)) != len(self.joints):
            raise ConfigError(f"an arm of the avatar map lists a joint twice: {list(self.joints)}")
        if len(self.hand_offset_m) != 3:
            raise ConfigError(f"hand_offset_m must be [x, y, z] [m]; got {list(self.hand_offset_m)}")

    def resolved_hand_site(self, side: str) -> str:
        """The site the IK drives: ``hand_site``, or the one added on ``hand_body``."""
        return self.hand_site if self.hand_site is not None else ADDED_HAND_SITE.format(side=side)


@dataclass(frozen=True)
class HeadMap:
    """The head of the map.

    Attributes:
        body: the head's body.
        turn: joints that take the tracked head turn [rad] (split evenly, each within its limits).
        nick: joints that take the tracked head nick.
        roll: joints that take the idle head roll.
        fap_only: the head has no joints: turn and nick reach FAPs 48/49 only (through two
            joints added on a body of their own that move nothing).
        yaw_sum: joints whose angles add up to head yaw FAP 49 (``None``: ``turn``).
        pitch_sum: joints whose angles add up to head pitch FAP 48 (``None``: ``nick``).
        roll_sum: joints whose angles add up to head roll FAP 50 (``None``: ``roll``).
        face_geoms: what a camera sees as the face (empty: the head body's geoms).
        aim_sites: sites the face is measured around (their mean; empty: the face geoms' centre).
    """

    body: str
    turn: tuple[str, ...] = ()
    nick: tuple[str, ...] = ()
    roll: tuple[str, ...] = ()
    fap_only: bool = False
    yaw_sum: tuple[str, ...] | None = None
    pitch_sum: tuple[str, ...] | None = None
    roll_sum: tuple[str, ...] | None = None
    face_geoms: tuple[str, ...] = ()
    aim_sites: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.fap_only and (self.turn or self.nick or self.roll):
            raise ConfigError("a FAP-only head ([head] fap_only = true) takes no turn, nick or roll joints")
        if not self.fap_only and not (self.turn and self.nick):
            raise ConfigError(
                "the avatar map's [head] needs the joints that take the head turn and nick "
                "(turn = [...], nick = [...]), or fap_only = true for a head without joints"
            )

    @property
    def yaw_joints(self) -> tuple[str, ...]:
        """Joints summed into FAP 49."""
        if self.fap_only:
            return (HEAD_CARRIER_JOINTS["turn"],)
        return self.turn if self.yaw_sum is None else self.yaw_sum

    @property
    def pitch_joints(self) -> tuple[str, ...]:
        """Joints summed into FAP 48."""
        if self.fap_only:
            return (HEAD_CARRIER_JOINTS["nick"],)
        return self.nick if self.pitch_sum is None else self.pitch_sum

    @property
    def roll_joints(self) -> tuple[str, ...]:
        """Joints summed into FAP 50."""
        return self.roll if self.roll_sum is None else self.roll_sum

    @property
    def turn_joints(self) -> tuple[str, ...]:
        """Where the tracked turn goes (the carrier joint for a FAP-only head)."""
        return (HEAD_CARRIER_JOINTS["turn"],) if self.fap_only else self.turn

    @property
    def nick_joints(self) -> tuple[str, ...]:
        """Where the tracked nick goes (the carrier joint for a FAP-only head)."""
        return (HEAD_CARRIER_JOINTS["nick"],) if self.fap_only else self.nick


@dataclass(frozen=True)
class JointIds:
    """The MPEG-4 ids one joint carries (see :class:`retarget.avatar.JointSpec`).

    Attributes:
        name: the joint.
        bap: BAP id or ``None``.
        bap_sum: BAP ids added onto it on import.
        bap_scale: BAP value = ``bap_scale * (angle - bap_offset_deg)``.
        bap_offset_deg: the joint angle at BAP 0 [deg].
        fap: FAP id or ``None``.
        fap_alt: FAP read into it when its BAP is not animated.
        fap_fallback: FAPs read into it when its own is not animated.
        lever_site: site whose displacement a hinge's displacement FAP is.
    """

    name: str
    bap: int | None = None
    bap_sum: tuple[int, ...] = ()
    bap_scale: float = 1.0
    bap_offset_deg: float = 0.0
    fap: int | None = None
    fap_alt: int | None = None
    fap_fallback: tuple[int, ...] = ()
    lever_site: str | None = None

    def __post_init__(self) -> None:
        from retarget.fba.tables import NUM_BAPS, NUM_FAPS

        for what, ids, limit in (
            ("bap", (self.bap,) if self.bap is not None else (), NUM_BAPS),
            ("bap_sum", self.bap_sum, NUM_BAPS),
            ("fap", (self.fap,) if self.fap is not None else (), NUM_FAPS),
            ("fap_alt", (self.fap_alt,) if self.fap_alt is not None else (), NUM_FAPS),
            ("fap_fallback", self.fap_fallback, NUM_FAPS),
        ):
            bad = [i for i in ids if not 1 <= i <= limit]
            if bad:
                raise ConfigError(f"joint {self.name!r}: {what} ids must be 1-{limit}; got {bad}")
        if self.bap_scale == 0.0 or not math.isfinite(self.bap_scale):
            raise ConfigError(f"joint {self.name!r}: bap_scale must be a finite non-zero number")


@dataclass(frozen=True)
class AvatarMap:
    """What the parts of an MJCF humanoid are (see the module docstring for the TOML form).

    Attributes:
        name: the avatar's name.
        arms: per side ("right", "left") its :class:`ArmMap`.
        head: the head.
        body_geoms: the torso and head geoms the arms must stay out of.
        bones: humanoid bone (:data:`BONES`) -> body.
        joints: optional MPEG-4 ids per joint.
        up: the model's up axis (one of :data:`AXES`).
        forward: the direction its face looks.
        mirror: the left arm mirrors the right (checked from the hinge axes on loading).
        height_m: body height [m], or ``None`` to measure it from the geoms.
        floor: put the model's lowest point at z = 0 (feet on the floor, as the desk and the cameras
            of a scene expect); the shipped avatar, an upper body at standing height, has ``False``.
        ready_deg: the ready pose [deg] by joint, or ``None`` to compute one.
        seeds_deg: right-arm poses [deg] tried when the IK re-seeds (the left arm mirrored).
    """

    name: str
    arms: Mapping[str, ArmMap]
    head: HeadMap
    body_geoms: tuple[str, ...] = ()
    bones: Mapping[str, str] = field(default_factory=dict)
    joints: tuple[JointIds, ...] = ()
    up: str = WORLD_UP
    forward: str = WORLD_FORWARD
    mirror: bool = True
    height_m: float | None = None
    floor: bool = True
    ready_deg: Mapping[str, float] | None = None
    seeds_deg: tuple[Mapping[str, float], ...] = ()

    def __post_init__(self) -> None:
        if sorted(self.arms) != sorted(SIDES):
            raise ConfigError(f"the avatar map needs [arm.right] and [arm.left]; got {sorted(self.arms)}")
        for key, value in (("up", self.up), ("forward", self.forward)):
            if value not in AXES:
                raise ConfigError(f"[model] {key} = {value!r} is not an axis; axes: {list(AXES)}")
        if self.up[1] == self.forward[1]:
            raise ConfigError(f"[model] up ({self.up}) and forward ({self.forward}) must be different axes")
        unknown = sorted(set(self.bones) - set(BONES))
        if unknown:
            raise ConfigError(f"unknown bone(s) {unknown} in [bones]; bones: {list(BONES)}")
        names = [j.name for j in self.joints]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ConfigError(f"[[joint]] entries repeat joint(s) {repeated}")
        if self.height_m is not None and not 0.1 <= self.height_m <= 10.0:
            raise ConfigError(f"[model] height_m must be within [0.1, 10] m; got {self.height_m}")

    def arm(self, side: str) -> ArmMap:
        """The :class:`ArmMap` of ``side``."""
        if side not in self.arms:
            raise ConfigError(f"unknown side {side!r}; sides: {list(SIDES)}")
        return self.arms[side]

    # -- TOML -------------------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "the avatar map") -> AvatarMap:
        """Build a map from a parsed TOML document.

        Raises:
            ConfigError: a key is unknown, missing or of the wrong type; the message names ``where``.
        """
        _check_keys(data, ("model", "arm", "head", "body", "bones", "pose", "ik", "joint"), where)
        model = data.get("model", {})
        _check_keys(model, ("name", "up", "forward", "mirror", "height_m", "floor"), f"{where} [model]")
        arms_table = data.get("arm", {})
        _check_keys(arms_table, SIDES, f"{where} [arm]")
        arms = {}
        for side in SIDES:
            if side not in arms_table:
                raise ConfigError(f"{where} has no [arm.{side}]")
            arms[side] = _arm_from(arms_table[side], f"{where} [arm.{side}]")
        head = data.get("head")
        if head is None:
            raise ConfigError(f"{where} has no [head]")
        body = data.get("body", {})
        _check_keys(body, ("collision_geoms",), f"{where} [body]")
        bones = data.get("bones", {})
        if not isinstance(bones, Mapping) or not all(isinstance(v, str) for v in bones.values()):
            raise ConfigError(f"{where} [bones] must map bone names to body names")
        pose = data.get("pose", {})
        _check_keys(pose, ("ready",), f"{where} [pose]")
        ik = data.get("ik", {})
        _check_keys(ik, ("seed",), f"{where} [ik]")
        seeds = ik.get("seed", [])
        if not isinstance(seeds, list):
            raise ConfigError(f"{where} [[ik.seed]] must be an array of tables of joint = degrees")
        joints = data.get("joint", [])
        if not isinstance(joints, list):
            raise ConfigError(f"{where} [[joint]] must be an array of tables")
        height = model.get("height_m")
        mirror, floor = model.get("mirror", True), model.get("floor", True)
        for key, value in (("mirror", mirror), ("floor", floor)):
            if not isinstance(value, bool):
                raise ConfigError(f"{where} [model] {key} must be true or false; got {value!r}")
        return cls(
            name=str(model.get("name", "avatar")),
            arms=arms,
            head=_head_from(head, f"{where} [head]"),
            body_geoms=_strings(body.get("collision_geoms", ()), f"{where} [body] collision_geoms"),
            bones=dict(bones),
            joints=tuple(_ids_from(j, f"{where} [[joint]] #{k + 1}") for k, j in enumerate(joints)),
            up=str(model.get("up", WORLD_UP)),
            forward=str(model.get("forward", WORLD_FORWARD)),
            mirror=mirror,
            floor=floor,
            height_m=None if height is None else _number(height, f"{where} [model] height_m"),
            ready_deg=_angles(pose["ready"], f"{where} [pose.ready]") if "ready" in pose else None,
            seeds_deg=tuple(_angles(s, f"{where} [[ik.seed]] #{k + 1}") for k, s in enumerate(seeds)),
        )

    def to_toml(self, *, header: str = "") -> str:
        """The map as TOML text (what :func:`load_map` reads back to an equal map)."""
        out = [f"# {line}".rstrip() for line in header.splitlines()]
        if out:
            out.append("")
        model: dict[str, Any] = {"name": self.name, "up": self.up, "forward": self.forward}
        model["mirror"] = self.mirror
        model["floor"] = self.floor
        if self.height_m is not None:
            model["height_m"] = self.height_m
        _table(out, "model", model)
        for side in SIDES:
            arm = self.arms[side]
            values: dict[str, Any] = {}
            if arm.hand_site is not None:
                values["hand_site"] = arm.hand_site
            else:
                values["hand_body"] = arm.hand_body
                values["hand_offset_m"] = list(arm.hand_offset_m)
            values["joints"] = list(arm.joints)
            values["shoulder"] = arm.shoulder
            for key in ("elbow", "wrist"):
                if getattr(arm, key) is not None:
                    values[key] = getattr(arm, key)
            for key in ("collision_geoms", "hand_geoms"):
                if getattr(arm, key):
                    values[key] = list(getattr(arm, key))
            _table(out, f"arm.{side}", values)
        head: dict[str, Any] = {"body": self.head.body}
        if self.head.fap_only:
            head["fap_only"] = True
        for key in ("turn", "nick", "roll"):
            if getattr(self.head, key):
                head[key] = list(getattr(self.head, key))
        for key in ("yaw_sum", "pitch_sum", "roll_sum"):
            if getattr(self.head, key) is not None:
                head[key] = list(getattr(self.head, key))
        if self.head.face_geoms:
            head["face_geoms"] = list(self.head.face_geoms)
        if self.head.aim_sites:
            head["aim_sites"] = list(self.head.aim_sites)
        _table(out, "head", head)
        if self.body_geoms:
            _table(out, "body", {"collision_geoms": list(self.body_geoms)})
        if self.bones:
            _table(out, "bones", {b: self.bones[b] for b in BONES if b in self.bones})
        if self.ready_deg is not None:
            _table(out, "pose.ready", dict(self.ready_deg))
        for seed in self.seeds_deg:
            _table(out, "ik.seed", dict(seed), array=True)
        defaults = {f.name: f.default for f in fields(JointIds)}
        for entry in self.joints:
            values = {"name": entry.name}
            for f in fields(JointIds)[1:]:
                value = getattr(entry, f.name)
                if value != defaults[f.name]:
                    values[f.name] = list(value) if isinstance(value, tuple) else value
            _table(out, "joint", values, array=True)
        return "\n".join(out) + "\n"


def _arm_from(table: Any, where: str) -> ArmMap:
    keys = (
        "hand_site",
        "hand_body",
        "hand_offset_m",
        "joints",
        "shoulder",
        "elbow",
        "wrist",
        "collision_geoms",
        "hand_geoms",
    )
    _check_keys(table, keys, where)
    for key in ("joints", "shoulder"):
        if key not in table:
            raise ConfigError(f"{where} has no {key}")
    offset = table.get("hand_offset_m", (0.0, 0.0, 0.0))
    if not isinstance(offset, Sequence) or len(offset) != 3:
        raise ConfigError(f"{where} hand_offset_m must be [x, y, z] [m]; got {offset!r}")
    try:
        return ArmMap(
            joints=_strings(table["joints"], f"{where} joints"),
            shoulder=str(table["shoulder"]),
            hand_site=table.get("hand_site"),
            hand_body=table.get("hand_body"),
            hand_offset_m=tuple(_number(v, f"{where} hand_offset_m") for v in offset),  # type: ignore[arg-type]
            elbow=table.get("elbow"),
            wrist=table.get("wrist"),
            collision_geoms=_strings(table.get("collision_geoms", ()), f"{where} collision_geoms"),
            hand_geoms=_strings(table.get("hand_geoms", ()), f"{where} hand_geoms"),
        )
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from err


def _head_from(table: Any, where: str) -> HeadMap:
    keys = (
        "body", "turn", "nick", "roll", "fap_only", "yaw_sum", "pitch_sum", "roll_sum", "face_geoms",
        "aim_sites",
    )  # fmt: skip
    _check_keys(table, keys, where)
    if "body" not in table:
        raise ConfigError(f"{where} has no body (the head's body)")
    sums = {
        key: _strings(table[key], f"{where} {key}") if key in table else None
        for key in ("yaw_sum", "pitch_sum", "roll_sum")
    }
    fap_only = table.get("fap_only", False)
    if not isinstance(fap_only, bool):
        raise ConfigError(f"{where} fap_only must be true or false; got {fap_only!r}")
    try:
        return HeadMap(
            body=str(table["body"]),
            turn=_strings(table.get("turn", ()), f"{where} turn"),
            nick=_strings(table.get("nick", ()), f"{where} nick"),
            roll=_strings(table.get("roll", ()), f"{where} roll"),
            fap_only=fap_only,
            yaw_sum=sums["yaw_sum"],
            pitch_sum=sums["pitch_sum"],
            roll_sum=sums["roll_sum"],
            face_geoms=_strings(table.get("face_geoms", ()), f"{where} face_geoms"),
            aim_sites=_strings(table.get("aim_sites", ()), f"{where} aim_sites"),
        )
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from err


def _ids_from(table: Any, where: str) -> JointIds:
    keys = [f.name for f in fields(JointIds)]
    _check_keys(table, keys, where)
    if "name" not in table:
        raise ConfigError(f"{where} has no name")
    name = str(table["name"])
    where = f"{where} ({name})"

    def optional_id(key: str) -> int | None:
        return _ints(table[key], f"{where} {key}")[0] if key in table else None

    return JointIds(
        name=name,
        bap=optional_id("bap"),
        bap_sum=_ints(table.get("bap_sum", ()), f"{where} bap_sum"),
        bap_scale=_number(table.get("bap_scale", 1.0), f"{where} bap_scale"),
        bap_offset_deg=_number(table.get("bap_offset_deg", 0.0), f"{where} bap_offset_deg"),
        fap=optional_id("fap"),
        fap_alt=optional_id("fap_alt"),
        fap_fallback=_ints(table.get("fap_fallback", ()), f"{where} fap_fallback"),
        lever_site=table.get("lever_site"),
    )


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else _value(key)


def _table(out: list[str], name: str, values: Mapping[str, Any], *, array: bool = False) -> None:
    out.append(f"[[{name}]]" if array else f"[{name}]")
    out.extend(f"{_key(k)} = {_value(v)}" for k, v in values.items())
    out.append("")


def load_map(path: str | Path) -> AvatarMap:
    """Read an avatar map TOML file.

    Raises:
        ConfigError: the file is missing, not TOML, or not a valid map (the message names the file).
    """
    from retarget.resources import load_toml

    path = Path(path)
    return AvatarMap.from_dict(load_toml(path), where=str(path))
