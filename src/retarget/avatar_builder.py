"""Build the avatar's MJCF from its design data (``avatar_model/avatar.toml``).

The skeleton's segment lengths are fractions of body height (Winter 2009, see ``avatar.toml``), so
``build_avatar_xml(height_m=1.60)`` gives the same avatar at another height. The shipped
``avatar_model/avatar.xml`` is this module's output for the default height; regenerate it with
``python -m retarget.avatar_builder`` after editing ``avatar.toml``.

``build_avatar_xml(physics=True)`` gives the simulated body, shipped as ``avatar_physics.xml``: the
same bodies, joints, geoms, sites, cameras and keyframes (the same qpos layout), plus masses and
inertias from Winter's segment tables, gravity, joint damping and armature, contacts between the
arms and the body, and one actuator per spine, neck, head and arm joint with a force limit from
the rule in ``avatar.toml [dynamics.actuation]``. The face rig has no actuators: it stays
kinematic. The kinematic ``avatar.xml`` is unchanged by all this (IK, rendering and the FBA
conversion keep using it).

World frame: x = the avatar's left, y = backwards, z = up (the avatar faces -y). Every body frame is
aligned with the world at rest, so joint axes are given in world coordinates.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from retarget.exceptions import AvatarError
from retarget.resources import avatar_model_dir, load_toml

#: Collision classes (MuJoCo contype/conaffinity bits): arm geoms collide with body geoms only.
ARM_COLLISION = 'contype="2" conaffinity="1"'
BODY_COLLISION = 'contype="1" conaffinity="2"'
NO_COLLISION = 'contype="0" conaffinity="0"'
#: Standard gravity [m/s^2] of the simulated body.
GRAVITY_M_S2 = 9.81
#: Mass [kg] and inertia [kg m^2] of each face-rig body in the simulated model: a token MuJoCo needs
#: for a jointed body; the face is kinematic (its joints follow the animation, see retarget.physics).
FACE_TOKEN_MASS_KG = 1e-3
FACE_TOKEN_INERTIA = 1e-7


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" if abs(v) > 1e-12 else "0" for v in values)


@dataclass(frozen=True)
class _Landmarks:
    """World positions [m] of the skeleton's joint centres at rest, for one body height.

    Attributes:
        H: body height [m].
        p: proportions (fractions of ``H``).
        M: body mass [kg].
        dyn: ``avatar.toml [dynamics]``.
    """

    H: float
    p: dict[str, float]
    M: float = 0.0
    dyn: dict[str, Any] = field(default_factory=dict)

    def f(self, key: str) -> float:
        """Length [m] of a proportion given as a fraction of body height."""
        return self.H * self.p[key]

    def mass(self, segment: str) -> float:
        """Mass [kg] of a segment of ``[dynamics.mass_fraction]``."""
        return self.M * self.dyn["mass_fraction"][segment]


@dataclass(frozen=True)
class _Inertial:
    """A body's mass properties at rest (body frames are aligned with the world at rest).

    Attributes:
        mass: [kg].
        com: centre of mass, world [m].
        diag: principal moments about the centre of mass along the world axes [kg m^2].
    """

    mass: float
    com: tuple[float, float, float]
    diag: tuple[float, float, float]


@dataclass(frozen=True)
class JointDynamics:
    """What the actuation rules of ``avatar.toml [dynamics.actuation]`` give one joint.

    Attributes:
        inertia: effective inertia about the axis at rest (the diagonal of ``M``) [kg m^2].
        coupled_inertia: the largest row sum ``sum_i |M_ji|`` over the joint's part and the rule's
            poses [kg m^2].
        gravity_torque: the largest gravity torque on the joint over the rule's poses [N m].
        damping: joint damping [N m s/rad].
        armature: armature inertia [kg m^2].
        force_limit: actuator force limit [N m]; 0 for an unactuated (face) joint.
    """

    inertia: float
    coupled_inertia: float
    gravity_torque: float
    damping: float
    armature: float
    force_limit: float


class _Xml:
    """A tiny indenting XML writer (the MJCF is simple enough not to need a DOM)."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0

    def open(self, tag: str, attrs: str = "") -> None:
        self.lines.append("  " * self.depth + f"<{tag}{' ' + attrs if attrs else ''}>")
        self.depth += 1

    def close(self, tag: str) -> None:
        self.depth -= 1
        self.lines.append("  " * self.depth + f"</{tag}>")

    def leaf(self, tag: str, attrs: str) -> None:
        self.lines.append("  " * self.depth + f"<{tag} {attrs}/>")

    def comment(self, text: str) -> None:
        self.lines.append("  " * self.depth + f"<!-- {text} -->")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


class _BodyWriter:
    """Writes nested bodies given absolute rest positions, adding the joints from the design."""

    def __init__(
        self,
        xml: _Xml,
        joints_by_body: dict[str, list[dict[str, Any]]],
        fapu: dict,
        *,
        physics: bool = False,
        joint_dynamics: dict[str, JointDynamics] | None = None,
        margin: float = 0.0,
    ):
        self.xml = xml
        self.margin = margin  # contact margin of every colliding geom [m], physics only
        self.joints_by_body = joints_by_body
        self.fapu = fapu
        self.physics = physics
        self.joint_dynamics = joint_dynamics or {}
        self.stack: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)]
        self.names: list[str] = []
        self.joint_order: list[dict[str, Any]] = []  # MJCF order = the order of qpos

    def open(self, name: str, pos_world: tuple[float, float, float]) -> None:
        parent = self.stack[-1]
        rel = tuple(a - b for a, b in zip(pos_world, parent, strict=True))
        self.xml.open("body", f'name="{name}" pos="{_fmt(*rel)}"')
        self.stack.append(pos_world)
        self.names.append(name)
        for joint in self.joints_by_body.pop(name, []):
            self._joint(joint)

    def close(self) -> None:
        self.stack.pop()
        self.names.pop()
        self.xml.close("body")

    def inertial(self, inertial: _Inertial) -> None:
        """The open body's mass properties (written in the simulated model only)."""
        if not self.physics:
            return
        rel = tuple(a - b for a, b in zip(inertial.com, self.stack[-1], strict=True))
        self.xml.leaf(
            "inertial",
            f'pos="{_fmt(*rel)}" mass="{_fmt(inertial.mass)}" diaginertia="{_fmt(*inertial.diag)}"',
        )

    def face_token(self) -> None:
        """A face-rig body's token mass at its origin (the simulated model only)."""
        d = FACE_TOKEN_INERTIA
        self.inertial(_Inertial(FACE_TOKEN_MASS_KG, self.stack[-1], (d, d, d)))

    @property
    def body_collision(self) -> str:
        """The attributes of a torso, neck or head geom that collides (its margin in physics)."""
        return BODY_COLLISION + (f' margin="{_fmt(self.margin)}"' if self.physics else "")

    @property
    def arm_collision(self) -> str:
        """The attributes of an arm geom that collides (its margin in physics)."""
        return ARM_COLLISION + (f' margin="{_fmt(self.margin)}"' if self.physics else "")

    def geom(self, attrs: str) -> None:
        self.xml.leaf("geom", attrs)

    def site(self, name: str, pos_world: tuple[float, float, float], size: float = 0.005) -> None:
        rel = tuple(a - b for a, b in zip(pos_world, self.stack[-1], strict=True))
        self.xml.leaf("site", f'name="{name}" pos="{_fmt(*rel)}" size="{size:.4g}" group="4"')

    def _joint(self, joint: dict[str, Any]) -> None:
        self.joint_order.append(joint)
        axis = _fmt(*joint["axis"])
        name = joint["name"]
        dynamics = self.joint_dynamics.get(name)
        extra = ""
        if dynamics is not None:
            extra = f' damping="{_fmt(dynamics.damping)}" armature="{_fmt(dynamics.armature)}"'
        if joint["kind"] == "hinge":
            lo, hi = joint["range_deg"]
            rng = _fmt(lo, hi)
            self.xml.leaf(
                "joint", f'name="{name}" type="hinge" axis="{axis}" range="{rng}" limited="true"{extra}'
            )
        elif joint["kind"] == "slide":
            unit = self.fapu[_fap_unit_of(joint["fap"])]
            lo, hi = (v * unit / 1024.0 for v in joint["range_fapu"])
            self.xml.leaf(
                "joint",
                f'name="{name}" type="slide" axis="{axis}" range="{_fmt(lo, hi)}" limited="true"{extra}',
            )
        else:
            raise AvatarError(
                f"joint {name!r} in avatar.toml has kind {joint['kind']!r}; expected 'hinge' or 'slide'"
            )


# FAP units of the face rig's slide joints (from the MPEG-4 FAP table).
_FAP_UNITS = {
    4: "MNS", 5: "MNS", 6: "MW", 7: "MW", 12: "MNS", 13: "MNS", 19: "IRISD", 20: "IRISD",
    31: "ENS", 32: "ENS", 33: "ENS", 34: "ENS", 35: "ENS", 36: "ENS",
    51: "MNS", 52: "MNS", 53: "MW", 54: "MW", 59: "MNS", 60: "MNS",
}  # fmt: skip


def _fap_unit_of(fap_id: int) -> str:
    try:
        return _FAP_UNITS[fap_id]
    except KeyError as err:
        raise AvatarError(
            f"slide joint carries FAP {fap_id}, which the avatar builder has no unit for; "
            f"slide FAPs it knows: {sorted(_FAP_UNITS)}"
        ) from err


def _face_geometry(H: float) -> dict[str, float]:
    """Neutral-face measures [m]; they define the FAPU (see :mod:`retarget.fba.fapu`)."""
    s = H / 1.75  # the face was designed at 1.75 m and scales with height
    return {
        "IRISD": 0.011 * s,  # iris diameter = distance between the eyelids at rest
        "ES": 0.063 * s,  # eye separation (pupil to pupil)
        "ENS": 0.045 * s,  # eye to nose-tip separation (vertical)
        "MNS": 0.023 * s,  # mouth to nose separation
        "MW": 0.050 * s,  # mouth width (corner to corner)
    }


def build_avatar_xml(height_m: float | None = None, *, physics: bool = False) -> str:
    """Return the avatar's MJCF text.

    Args:
        height_m: body height [m]; ``None`` takes ``[body] height_m`` of ``avatar.toml``.
        physics: the simulated body (``avatar_physics.xml``) instead of the kinematic avatar.

    Raises:
        AvatarError: the design data is inconsistent or the height is implausible.
    """
    design = load_toml(avatar_model_dir() / "avatar.toml")
    H = float(height_m if height_m is not None else design["body"]["height_m"])
    if not 1.0 <= H <= 2.5:
        raise AvatarError(f"avatar height must be within [1.0, 2.5] m; got {H} m")
    body = design["body"]
    mass = float(body["mass_kg"]) * (H / float(body["height_m"])) ** 2  # the same body-mass index
    lm = _Landmarks(H, design["proportions"], mass, design.get("dynamics", {}))
    if not physics:
        return _write(design, lm, physics=False)
    dynamics = joint_dynamics_of(_write(design, lm, physics=True), design)
    return _write(design, lm, physics=True, joint_dynamics=dynamics)


def _joints_by_body(design: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    joints_by_body: dict[str, list[dict[str, Any]]] = {}
    for joint in design["joint"]:
        joints_by_body.setdefault(joint["body"], []).append(joint)
    return joints_by_body


def _write(
    design: dict[str, Any],
    lm: _Landmarks,
    *,
    physics: bool,
    joint_dynamics: dict[str, JointDynamics] | None = None,
) -> str:
    H = lm.H
    joints_by_body = _joints_by_body(design)
    face = _face_geometry(H)
    xml = _Xml()
    what = ", the simulated body" if physics else ""
    xml.lines.append(f"<!-- Generated by retarget.avatar_builder for a height of {H:.3f} m{what}. -->")
    xml.lines.append("<!-- Do not edit: change avatar.toml and run python -m retarget.avatar_builder -->")
    xml.open("mujoco", 'model="retarget_avatar"')
    if physics:
        # Every moving body has an explicit <inertial> (Winter's tables); geoms add no mass.
        xml.leaf("compiler", 'angle="degree" autolimits="true" inertiafromgeom="false"')
        xml.leaf(
            "option",
            f'timestep="0.002" gravity="0 0 {_fmt(-GRAVITY_M_S2)}" integrator="implicitfast"',
        )
    else:
        xml.leaf("compiler", 'angle="degree" autolimits="true"')
        xml.leaf("option", 'gravity="0 0 0" integrator="implicitfast"')
    _visual(xml, design)
    _assets(xml, design, physics=physics)
    xml.open("default")
    if physics:
        contact = lm.dyn["contact"]
        xml.leaf(
            "geom",
            f'{NO_COLLISION} density="1000" solref="{_fmt(contact["timeconst_s"], contact["dampratio"])}" '
            f'friction="{_fmt(contact["friction"], 0.005, 0.0001)}"',
        )
        # Joint limits as stiff as the contacts: softer (MuJoCo's 20 ms), a hand pressed against the
        # body bent the wrist 28 degrees past its limit.
        xml.leaf(
            "joint",
            f'damping="1" armature="0.01" solreflimit="{_fmt(contact["timeconst_s"], contact["dampratio"])}"',
        )
    else:
        xml.leaf("geom", f'{NO_COLLISION} density="1000"')
        xml.leaf("joint", 'damping="1" armature="0.01"')
    xml.close("default")
    xml.open("worldbody")
    _world(xml, design, lm)
    margin = float(lm.dyn["contact"]["margin_m"]) if physics else 0.0
    writer = _BodyWriter(
        xml, joints_by_body, face, physics=physics, joint_dynamics=joint_dynamics, margin=margin
    )
    _skeleton(writer, lm, face)
    xml.close("worldbody")
    if joints_by_body:
        raise AvatarError(f"avatar.toml names bodies the builder does not make: {sorted(joints_by_body)}")
    if joint_dynamics is not None:
        _actuators(xml, writer.joint_order, joint_dynamics)
    _keyframes(xml, design, writer.joint_order)
    xml.close("mujoco")
    return xml.text()


#: Random poses over which the actuation rules take their maxima (seeded: the file is reproducible).
RULE_POSES = 4096
#: The parts whose joints accelerate together in the force-limit rule, by joint-name prefix.
RULE_PARTS = {
    "right arm": ("r_",),
    "left arm": ("l_",),
    "neck and head": ("vc4_", "skullbase_"),
    "spine": ("vl3_", "vt6_"),
}


def _part(name: str) -> str:
    for part, prefixes in RULE_PARTS.items():
        if name.startswith(prefixes):
            return part
    raise AvatarError(f"joint {name!r} carries a BAP but belongs to no part of RULE_PARTS (avatar_builder)")


def joint_dynamics_of(model_xml: str, design: dict[str, Any]) -> dict[str, JointDynamics]:
    """The actuation rules of ``[dynamics.actuation]`` for every joint that carries a BAP.

    The force limit of joint ``j`` is the largest torque it needs, in any pose, to hold the body
    against gravity while every joint of its part (an arm with its clavicle, the neck and head,
    the spine: :data:`RULE_PARTS`) accelerates at up to ``a = peak_acceleration``: inverse dynamics
    ``tau = M(q) qdd + g(q)`` is linear in ``qdd``, so over the box ``|qdd_i| <= a`` that is
    ``|g_j(q)| + a * sum_i |M_ji(q)|``, ``i`` over the part; the maximum is taken over
    :data:`RULE_POSES` random poses
    within the joint ranges (seed 0; the face at rest) of the simulated model ``model_xml``
    (compiled without actuators, armature and damping). The row sum counts the coupling: a wrist
    must also hold the hand when the elbow and shoulder accelerate. Damping is ``I_rest /
    damping_time`` and armature ``armature_fraction * I_rest``, ``I_rest`` the joint's effective
    inertia at rest (its diagonal entry of ``M``). A joint and its mirror on the other side take
    the larger of their sampled maxima. Face joints (FAPs) get none: the face rig is kinematic.
    """
    import mujoco
    import numpy as np

    rules = design["dynamics"]["actuation"]
    model = mujoco.MjModel.from_xml_string(model_xml)
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    bap_joints = [j["name"] for j in design["joint"] if "bap" in j]
    ids = [model.joint(name).id for name in bap_joints]
    index = {name: k for k, name in enumerate(bap_joints)}
    mirrors = [
        (k, index[mirror])
        for k, name in enumerate(bap_joints)
        if (mirror := {"r_": "l_", "l_": "r_"}.get(name[:2], "") + name[2:]) in index
    ]
    inertia_rest, gravity, coupled, limit = sampled_joint_demand(
        model,
        model.jnt_dofadr[ids],
        model.jnt_qposadr[ids],
        [_part(name) for name in bap_joints],
        (model.jnt_range[ids, 0], model.jnt_range[ids, 1]),
        base_qpos=np.zeros(model.nq),
        peak_acceleration=float(rules["peak_acceleration_rad_s2"]),
        poses=RULE_POSES,
        mirrors=mirrors,
    )
    return {
        name: JointDynamics(
            inertia=float(inertia_rest[k]),
            coupled_inertia=float(coupled[k]),
            gravity_torque=float(gravity[k]),
            damping=float(inertia_rest[k]) / float(rules["damping_time_s"]),
            armature=float(rules["armature_fraction"]) * float(inertia_rest[k]),
            force_limit=float(limit[k]),
        )
        for k, name in enumerate(bap_joints)
    }


def sampled_joint_demand(
    model: Any,
    dofs: Any,
    qadr: Any,
    parts: list[str],
    ranges: tuple[Any, Any],
    *,
    base_qpos: Any,
    peak_acceleration: float,
    poses: int,
    sample_base: bool = False,
    mirrors: Sequence[tuple[int, int]] = (),
) -> tuple[Any, Any, Any, Any]:
    """The sampling behind the force-limit rule (:func:`joint_dynamics_of`), for any model.

    Over ``poses`` random poses (seed 0; the joints at ``qadr`` uniform in ``ranges``, every other
    joint at ``base_qpos``; with ``sample_base``, ``base_qpos`` itself first) the largest
    ``|g_j(q)|``, ``sum_i |M_ji(q)|`` (``i`` over joint ``j``'s part) and ``|g_j| + a * sum_i
    |M_ji|``; a joint and its mirror (``mirrors``: index pairs) take the larger of the two. The
    model should have no armature (``M`` counts it); damping does not enter.

    Returns:
        (effective inertia at ``base_qpos``, gravity, coupled inertia, force limit), each (n,).
    """
    import mujoco
    import numpy as np

    data = mujoco.MjData(model)
    same_part = np.zeros((len(dofs), model.nv))  # row k: 1 on the dofs of joint k's part
    for k, part in enumerate(parts):
        same_part[k, dofs[[i for i, other in enumerate(parts) if other == part]]] = 1.0
    full = np.zeros((model.nv, model.nv))
    data.qpos[:] = base_qpos
    mujoco.mj_forward(model, data)
    mujoco.mj_fullM(model, data, full)
    inertia = np.diag(full)[dofs].copy()
    rng = np.random.default_rng(0)
    gravity, coupled, limit = np.zeros(len(dofs)), np.zeros(len(dofs)), np.zeros(len(dofs))
    for k in range(poses + sample_base):
        data.qpos[:] = base_qpos
        if k or not sample_base:
            data.qpos[qadr] = rng.uniform(*ranges)
        mujoco.mj_forward(model, data)  # qvel = 0: qfrc_bias is gravity alone
        mujoco.mj_fullM(model, data, full)
        g = np.abs(data.qfrc_bias[dofs])
        rows = (np.abs(full[dofs]) * same_part).sum(axis=1)
        gravity = np.maximum(gravity, g)
        coupled = np.maximum(coupled, rows)
        limit = np.maximum(limit, g + peak_acceleration * rows)
    # The two sides are mirror images: each takes the larger of its own and its mirror's sampled maxima.
    for a, b in mirrors:
        for values in (gravity, coupled, limit):
            values[a] = values[b] = max(values[a], values[b])
    return inertia, gravity, coupled, limit


def _actuators(xml: _Xml, joints: list[dict[str, Any]], dynamics: dict[str, JointDynamics]) -> None:
    """One actuator per joint with dynamics: force = ctrl + b1 q + b2 qdot, clamped to the limit.

    ``retarget.physics`` makes each a PD servo with feed-forward by setting ``biasprm`` (-kp, -kv)
    and ``ctrl`` (kp q_ref + kv qdot_ref + tau_ff); the damping term is then integrated implicitly.
    """
    xml.open("actuator")
    xml.comment(
        "force limit: max over poses of |gravity torque| + peak acceleration * sum_i |M_ji|, i in the part"
    )
    for joint in joints:
        d = dynamics.get(joint["name"])
        if d is None:
            continue
        name = joint["name"]
        xml.comment(
            f"{name}: I = {d.inertia:.4g} kg m^2 at rest, sum |M_j.| <= {d.coupled_inertia:.4g} kg m^2, "
            f"tau_g <= {d.gravity_torque:.4g} N m"
        )
        xml.leaf(
            "general",
            f'name="{name}" joint="{name}" gainprm="1" biastype="affine" biasprm="0 0 0" '
            f'forcelimited="true" forcerange="{_fmt(-d.force_limit, d.force_limit)}"',
        )
    xml.close("actuator")


def _visual(xml: _Xml, design: dict[str, Any]) -> None:
    render = design["render"]
    xml.open("visual")
    xml.leaf(
        "global",
        f'offwidth="{render["offwidth"]}" offheight="{render["offheight"]}" fovy="45"',
    )
    xml.leaf(
        "quality",
        f'shadowsize="{render["shadowsize"]}" offsamples="{render["offsamples"]}" '
        f'numslices="{render["numslices"]}" numstacks="{render["numstacks"]}"',
    )
    xml.leaf("headlight", 'ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0 0 0"')
    xml.leaf("map", 'znear="0.01" zfar="20"')
    xml.close("visual")


def _assets(xml: _Xml, design: dict[str, Any], *, physics: bool = False) -> None:
    looks = design["looks"]
    xml.open("asset")
    # A plain colour, not a texture: sampling a texture on every background pixel made a CPU
    # (llvmpipe) render at 640x480 cost about 13 ms instead of 8.
    xml.leaf(
        "material",
        f'name="backdrop" rgba="{_fmt(*looks["background"])}" specular="0" shininess="0"',
    )
    for name in ("skin", "shirt", "trousers", "hair", "lips", "eye_white", "iris", "brow"):
        spec = "0.25" if name in ("skin", "lips") else "0.1"
        xml.leaf(
            "material",
            f'name="{name}" rgba="{_fmt(*looks[name])}" specular="{spec}" shininess="0.2" reflectance="0"',
        )
    xml.leaf("material", 'name="pupil" rgba="0.02 0.02 0.02 1" specular="0.5"')
    xml.leaf("material", 'name="mouth" rgba="0.25 0.05 0.06 1" specular="0"')
    if physics:  # for the optional desk that retarget.physics adds to the scene
        xml.leaf("material", f'name="desk" rgba="{_fmt(*looks["desk"])}" specular="0.1" shininess="0.1"')
    xml.close("asset")


def _world(xml: _Xml, design: dict[str, Any], lm: _Landmarks) -> None:
    H = lm.H
    xml.leaf(
        "light",
        f'name="key" pos="{_fmt(-1.0, -2.5, H + 0.8)}" dir="{_fmt(0.35, 0.85, -0.4)}" '
        'diffuse="0.6 0.6 0.6" castshadow="false"',
    )
    # A thin box rather than a plane: MuJoCo draws a plane as a grid of quads.
    xml.leaf(
        "geom",
        f'name="backdrop" type="box" size="4 0.01 4" pos="{_fmt(0, 1.01, 1.5)}" '
        'material="backdrop" group="1" contype="0" conaffinity="0"',
    )
    front = design["camera"]["front"]
    xml.leaf(
        "camera",
        f'name="front" pos="{_fmt(0, -front["distance_m"], front["height_m"] * H / 1.75)}" '
        f'xyaxes="1 0 0 0 0 1" fovy="{front["fovy_deg"]}"',
    )
    op = design["camera"]["operator"]
    tilt = math.radians(op["tilt_down_deg"])
    xml.comment(
        f"the paper's operator camera: {op['above_head_m']} m above the head, "
        f"looking down {op['tilt_down_deg']} deg"
    )
    xml.leaf(
        "camera",
        f'name="operator" pos="{_fmt(0, -op["distance_m"], H + op["above_head_m"])}" '
        f'xyaxes="1 0 0 0 {_fmt(math.sin(tilt), math.cos(tilt))}" fovy="{op["fovy_deg"]}"',
    )


def _solid_ellipsoid(
    mass: float, centre: tuple[float, float, float], size: tuple[float, float, float]
) -> _Inertial:
    a, b, c = size
    diag = (mass * (b * b + c * c) / 5, mass * (a * a + c * c) / 5, mass * (a * a + b * b) / 5)
    return _Inertial(mass, centre, diag)


def _solid_cylinder(
    mass: float, centre: tuple[float, float, float], radius: float, length: float, axis: int
) -> _Inertial:
    """A solid cylinder along world axis ``axis`` (0 = x, 2 = z)."""
    transverse = mass * (3 * radius * radius + length * length) / 12
    diag = [transverse, transverse, transverse]
    diag[axis] = mass * radius * radius / 2
    return _Inertial(mass, centre, (diag[0], diag[1], diag[2]))


def _limb(
    mass: float,
    top: tuple[float, float, float],
    length: float,
    com_fraction: float,
    gyration_fraction: float,
    longitudinal: float,
) -> _Inertial:
    """A segment hanging along -z from ``top``.

    Winter's centre of mass and transverse radius of gyration; ``longitudinal`` is the moment about
    the long axis [kg m^2].
    """
    transverse = mass * (gyration_fraction * length) ** 2
    centre = (top[0], top[1], top[2] - com_fraction * length)
    return _Inertial(mass, centre, (transverse, transverse, longitudinal))


def _skeleton(w: _BodyWriter, lm: _Landmarks, face: dict[str, float]) -> None:
    H, f = lm.H, lm.f
    hip_z, sh_z = f("hip"), f("shoulder")
    w.open("sacrum", (0.0, 0.0, hip_z))
    pelvis = (f("hip_width") * 0.5, 0.062 * H, 0.06 * H)
    w.geom(
        f'name="pelvis" type="ellipsoid" size="{_fmt(*pelvis)}" '
        f'pos="{_fmt(0, 0.005 * H, 0.02 * H)}" material="trousers" {w.body_collision}'
    )
    w.inertial(_solid_ellipsoid(lm.mass("pelvis"), (0.0, 0.005 * H, hip_z + 0.02 * H), pelvis))
    w.open("l3", (0.0, 0.0, 0.58 * H))
    abdomen = (0.085 * H, 0.057 * H, 0.1 * H)
    w.geom(
        f'name="abdomen" type="ellipsoid" size="{_fmt(*abdomen)}" '
        f'pos="{_fmt(0, 0.003 * H, 0.04 * H)}" material="shirt" {w.body_collision}'
    )
    w.inertial(_solid_ellipsoid(lm.mass("abdomen"), (0.0, 0.003 * H, 0.62 * H), abdomen))
    w.open("t6", (0.0, 0.0, 0.69 * H))
    chest = (f("chest_width") * 0.53, f("chest_depth") / 2, 0.11 * H)
    w.geom(
        f'name="chest" type="ellipsoid" size="'
        f'{_fmt(*chest)}" '
        f'pos="{_fmt(0, 0.004 * H, 0.045 * H)}" material="shirt" {w.body_collision}'
    )
    thorax = lm.mass("thorax") - 2 * lm.mass("clavicle") if w.physics else 0.0
    w.inertial(_solid_ellipsoid(thorax, (0.0, 0.004 * H, 0.735 * H), chest))
    half_sh = f("shoulder_width") / 2 - f("shoulder_inset")
    w.geom(
        f'name="shoulders" type="capsule" size="{_fmt(0.032 * H)}" '
        f'fromto="{_fmt(-half_sh + 0.02 * H, 0.006 * H, sh_z - 0.69 * H - 0.005 * H, half_sh - 0.02 * H, 0.006 * H, sh_z - 0.69 * H - 0.005 * H)}" '  # noqa: E501
        'material="shirt"'
    )
    _head(w, lm, face)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        _arm(w, lm, side, sign)
    w.close()  # t6
    w.close()  # l3
    w.close()  # sacrum


@dataclass(frozen=True)
class _Ellipsoid:
    """An ellipsoid in world coordinates at rest [m]."""

    centre: tuple[float, float, float]
    size: tuple[float, float, float]

    def front_y(self, x: float, z: float) -> float | None:
        """World y of the surface facing the viewer (-y) at (x, z), or None off the ellipsoid."""
        (cx, cy, cz), (ax, ay, az) = self.centre, self.size
        r = ((x - cx) / ax) ** 2 + ((z - cz) / az) ** 2
        return None if r >= 1.0 else cy - ay * math.sqrt(1.0 - r)


def _face_front(shapes: list[_Ellipsoid], x: float, z: float) -> float:
    """The front surface of the head (the union of its ellipsoids) at (x, z) [m]."""
    ys = [y for y in (e.front_y(x, z) for e in shapes) if y is not None]
    if not ys:
        raise AvatarError(f"face feature at x={x:.3f} z={z:.3f} m lies off the head")
    return min(ys)


def _head(w: _BodyWriter, lm: _Landmarks, face: dict[str, float]) -> None:
    H, f = lm.H, lm.f
    s = H / 1.75  # the face was designed at 1.75 m and scales with height
    neck_z, skull_z, y0 = 0.845 * H, 0.885 * H, 0.004 * H
    w.open("c4", (0.0, y0, neck_z))
    w.geom(
        f'name="neck" type="capsule" size="{_fmt(f("neck_radius"))}" '
        f'fromto="{_fmt(0, 0, -0.03 * H, 0, 0, 0.04 * H)}" material="skin" {w.body_collision}'
    )
    if w.physics:
        share = lm.dyn["mass_fraction"]["neck_share"]
        neck_mass = lm.mass("head_and_neck") * share
        w.inertial(_solid_cylinder(neck_mass, (0.0, y0, neck_z + 0.005 * H), f("neck_radius"), 0.07 * H, 2))
    w.open("skull", (0.0, y0, skull_z))
    eye_z = f("eye")
    if w.physics:
        # Winter's head and neck: centre of mass at the ear canal (the ears' centre), segment
        # length from C7-T1 (design: at shoulder height) to the ear canal.
        ear_z = eye_z - 0.018 * s
        length = ear_z - f("shoulder")
        mass = lm.mass("head_and_neck") * (1.0 - share)
        k = lm.dyn["gyration_fraction"]["head_and_neck"] * length
        com_z = f("shoulder") + lm.dyn["com_fraction"]["head_and_neck"] * length
        w.inertial(_Inertial(mass, (0.0, y0 + 0.006 * s, com_z), (mass * k * k,) * 3))
    nose_bottom = eye_z - face["ENS"]
    mouth_z = nose_bottom - face["MNS"]
    hx, hy = f("head_width") / 2, f("head_depth") / 2
    cranium = _Ellipsoid((0.0, y0, eye_z + 0.012 * s), (hx, hy, 0.112 * s))
    lower_face = _Ellipsoid((0.0, y0 - 0.018 * s, mouth_z + 0.012 * s), (0.86 * hx, 0.078 * s, 0.062 * s))
    shapes = [cranium, lower_face]
    for name, e in (("head", cranium), ("lower_face", lower_face)):
        rel = (e.centre[0], e.centre[1] - y0, e.centre[2] - skull_z)
        w.geom(
            f'name="{name}" type="ellipsoid" size="{_fmt(*e.size)}" pos="{_fmt(*rel)}" '
            f'material="skin" {w.body_collision}'
        )
    w.geom(
        f'name="hair" type="ellipsoid" size="{_fmt(hx * 1.06, hy * 1.0, 0.09 * s)}" '
        f'pos="{_fmt(0, 0.016 * s, cranium.centre[2] + 0.036 * s - skull_z)}" material="hair"'
    )
    for side, sign in (("r", -1.0), ("l", 1.0)):
        w.geom(
            f'name="{side}_ear" type="ellipsoid" size="{_fmt(0.008 * s, 0.016 * s, 0.026 * s)}" '
            f'pos="{_fmt(sign * hx * 0.97, 0.006 * s, eye_z - 0.018 * s - skull_z)}" material="skin"'
        )
    nose_top_y = _face_front(shapes, 0.0, eye_z - 0.012 * s)
    nose_tip_y = _face_front(shapes, 0.0, nose_bottom) - 0.017 * s
    w.geom(
        f'name="nose" type="capsule" size="{_fmt(0.0065 * s)}" '
        f'fromto="{_fmt(0, nose_top_y + 0.006 * s - y0, eye_z - 0.01 * s - skull_z, 0, nose_tip_y - y0, nose_bottom + 0.0065 * s - skull_z)}" '  # noqa: E501
        'material="skin"'
    )
    mouth_front = _face_front(shapes, 0.0, mouth_z)
    w.geom(
        f'name="mouth_cavity" type="ellipsoid" size="{_fmt(face["MW"] * 0.4, 0.004 * s, 0.0055 * s)}" '
        f'pos="{_fmt(0, mouth_front + 0.0025 * s - y0, mouth_z - skull_z)}" material="mouth"'
    )
    # FAPU landmarks on the neutral face (used by retarget.fba to compute the FAP units).
    iris_r = face["IRISD"] / 2
    eye_r = 0.0125 * s
    for side, sign in (("r", -1.0), ("l", 1.0)):
        ex = sign * face["ES"] / 2
        eye_front = _face_front(shapes, ex, eye_z) + 0.45 * eye_r  # eyeball set into the face
        w.site(f"{side}_pupil", (ex, eye_front - eye_r, eye_z))
        w.site(f"{side}_iris_top", (ex, eye_front - eye_r, eye_z + iris_r))
        w.site(f"{side}_iris_bottom", (ex, eye_front - eye_r, eye_z - iris_r))
        corner_x = sign * face["MW"] / 2
        w.site(f"{side}_cornerlip_neutral", (corner_x, _face_front(shapes, corner_x, mouth_z), mouth_z))
    w.site("nose_bottom", (0.0, nose_tip_y, nose_bottom))
    w.site("mouth_centre", (0.0, mouth_front, mouth_z))
    _eyes(w, face, shapes, eye_z, eye_r)
    _mouth(w, lm, face, shapes, mouth_z)
    w.close()  # skull
    w.close()  # c4


def _eyes(
    w: _BodyWriter, face: dict[str, float], shapes: list[_Ellipsoid], eye_z: float, eye_r: float
) -> None:
    s = eye_r / 0.0125
    iris_r = face["IRISD"] / 2
    for side, sign in (("r", -1.0), ("l", 1.0)):
        ex = sign * face["ES"] / 2
        ey = _face_front(shapes, ex, eye_z) + 0.45 * eye_r
        w.open(f"{side}_eyeball", (ex, ey, eye_z))
        w.face_token()
        w.geom(f'type="sphere" size="{_fmt(eye_r)}" material="eye_white"')
        w.geom(
            f'type="ellipsoid" size="{_fmt(iris_r, 0.25 * eye_r, iris_r)}" '
            f'pos="{_fmt(0, -0.82 * eye_r, 0)}" material="iris"'
        )
        w.geom(
            f'type="ellipsoid" size="{_fmt(iris_r * 0.42, 0.26 * eye_r, iris_r * 0.42)}" '
            f'pos="{_fmt(0, -0.86 * eye_r, 0)}" material="pupil"'
        )
        w.close()
        # Upper eyelid: a skin shutter in front of the eyeball; sliding down one IRISD closes it.
        lid_half = iris_r + 0.0012 * s
        w.open(f"{side}_upper_eyelid", (ex, ey - 0.62 * eye_r, eye_z + iris_r + lid_half - 0.002 * s))
        w.face_token()
        w.geom(f'type="ellipsoid" size="{_fmt(0.95 * eye_r, 0.55 * eye_r, lid_half)}" material="skin"')
        w.close()
        brow_z = eye_z + 0.021 * s
        for part, offset in (("inner", 0.45), ("outer", 1.3)):
            bx = sign * (abs(ex) + (offset - 0.9) * 0.022 * s)
            w.open(f"{side}_{part}_eyebrow", (bx, _face_front(shapes, bx, brow_z) - 0.001 * s, brow_z))
            w.face_token()
            w.geom(
                f'type="capsule" size="{_fmt(0.0022 * s)}" '
                f'fromto="{_fmt(-0.0085 * s, 0, 0, 0.0085 * s, 0, 0)}" material="brow"'
            )
            w.close()


def _mouth(
    w: _BodyWriter, lm: _Landmarks, face: dict[str, float], shapes: list[_Ellipsoid], mouth_z: float
) -> None:
    s = lm.H / 1.75
    lip_r = 0.0028 * s
    half_mw = face["MW"] / 2
    front = _face_front(shapes, 0.0, mouth_z)
    w.open("upper_lip", (0.0, front + 0.0005 * s, mouth_z + lip_r))
    w.face_token()
    w.geom(
        f'type="capsule" size="{_fmt(lip_r)}" '
        f'fromto="{_fmt(-half_mw * 0.78, 0.004 * s, 0, half_mw * 0.78, 0.004 * s, 0)}" material="lips"'
    )
    w.close()
    # Jaw: hinged near the ear; the chin's displacement is FAP 3 (open_jaw) [MNS].
    chin_z = lm.f("chin")
    hinge = (0.0, front + 0.08 * s, mouth_z + 0.03 * s)
    w.open("jaw", hinge)
    w.face_token()
    chin_centre = (0.0, front + 0.036 * s, chin_z + 0.024 * s)
    w.geom(
        f'name="chin" type="ellipsoid" size="{_fmt(0.036 * s, 0.04 * s, 0.027 * s)}" '
        f'pos="{_fmt(*(a - b for a, b in zip(chin_centre, hinge, strict=True)))}" material="skin"'
    )
    w.site("chin_tip", (0.0, chin_centre[1] - 0.037 * s, chin_z + 0.012 * s))
    w.open("lower_lip", (0.0, front + 0.001 * s, mouth_z - lip_r * 1.1))
    w.face_token()
    w.geom(
        f'type="capsule" size="{_fmt(lip_r * 1.1)}" '
        f'fromto="{_fmt(-half_mw * 0.72, 0.004 * s, 0, half_mw * 0.72, 0.004 * s, 0)}" material="lips"'
    )
    w.close()
    w.close()  # jaw
    for side, sign in (("r", -1.0), ("l", 1.0)):
        cx = sign * half_mw
        w.open(f"{side}_cornerlip", (cx, _face_front(shapes, cx, mouth_z) + 0.002 * s, mouth_z))
        w.face_token()
        w.geom(f'type="sphere" size="{_fmt(lip_r * 0.95)}" material="lips"')
        w.close()


def _arm(w: _BodyWriter, lm: _Landmarks, side: str, sign: float) -> None:
    H, f = lm.H, lm.f
    sh_z = f("shoulder")
    sh_x = sign * (f("shoulder_width") / 2 - f("shoulder_inset"))
    sh_x = sign * (f("shoulder_width") / 2 - f("shoulder_inset"))
    clav = (sign * 0.015 * H, -0.012 * H, sh_z + 0.004 * H)
    w.open(f"{side}_clavicle", clav)
    w.geom(
        f'name="{side}_clavicle" type="capsule" size="{_fmt(0.012 * H)}" '
        f'fromto="{_fmt(0, 0, 0, sh_x - clav[0], 0.016 * H, -0.004 * H)}" material="shirt"'
    )
    clavicle_end = (sh_x, clav[1] + 0.016 * H, clav[2] - 0.004 * H)
    middle = ((clav[0] + sh_x) / 2, clav[1] + 0.008 * H, clav[2] - 0.002 * H)
    if w.physics:
        w.inertial(_solid_cylinder(lm.mass("clavicle"), middle, 0.012 * H, math.dist(clav, clavicle_end), 0))
    com, gyr = lm.dyn.get("com_fraction", {}), lm.dyn.get("gyration_fraction", {})
    w.open(f"{side}_upperarm", (sh_x, 0.004 * H, sh_z))
    elbow_z = sh_z - f("upper_arm")
    w.geom(
        f'name="{side}_upperarm" type="capsule" size="{_fmt(f("arm_radius"))}" '
        f'fromto="{_fmt(0, 0, -0.01 * H, 0, 0, elbow_z - sh_z + 0.02 * H)}" material="shirt"'
        + (f" {w.arm_collision}" if w.physics else "")
    )  # kinematic avatar: no collision class, the IK keeps the forearms and hands out of the body
    if w.physics:
        m = lm.mass("upper_arm")
        top = (sh_x, 0.004 * H, sh_z)
        w.inertial(
            _limb(m, top, f("upper_arm"), com["upper_arm"], gyr["upper_arm"], m * f("arm_radius") ** 2 / 2)
        )
    w.open(f"{side}_forearm", (sh_x, 0.004 * H, elbow_z))
    wrist_z = elbow_z - f("forearm")
    w.geom(
        f'name="{side}_forearm" type="capsule" size="{_fmt(f("forearm_radius"))}" '
        f'fromto="{_fmt(0, 0, 0, 0, 0, wrist_z - elbow_z + 0.006 * H)}" material="skin" '
        f"{w.arm_collision}"
    )
    if w.physics:
        m = lm.mass("forearm")
        top = (sh_x, 0.004 * H, elbow_z)
        w.inertial(
            _limb(m, top, f("forearm"), com["forearm"], gyr["forearm"], m * f("forearm_radius") ** 2 / 2)
        )
    w.open(f"{side}_hand", (sh_x, 0.004 * H, wrist_z))
    hand = f("hand")
    palm = 0.47 * hand
    if w.physics:  # Winter's hand segment ends at knuckle II: the palm
        m = lm.mass("hand")
        top = (sh_x, 0.004 * H, wrist_z)
        width, depth = 2 * 0.0075 * H, 2 * 0.024 * H
        w.inertial(_limb(m, top, palm, com["hand"], gyr["hand"], m * (width**2 + depth**2) / 12))
    w.geom(
        f'name="{side}_palm" type="box" size="{_fmt(0.0075 * H, 0.024 * H, palm / 2)}" '
        f'pos="{_fmt(0, 0, -palm / 2)}" material="skin" {w.arm_collision}'
    )
    w.geom(
        f'name="{side}_fingers" type="box" size="{_fmt(0.0065 * H, 0.022 * H, (hand - palm) / 2)}" '
        f'pos="{_fmt(0, 0.001 * H, -palm - (hand - palm) / 2 + 0.004 * H)}" '
        f'euler="{_fmt(0, sign * -12, 0)}" material="skin" {w.arm_collision}'
    )
    w.geom(
        f'name="{side}_thumb" type="capsule" size="{_fmt(0.0055 * H)}" '
        f'fromto="{_fmt(-sign * 0.004 * H, -0.02 * H, -0.2 * palm, -sign * 0.011 * H, -0.03 * H, -0.85 * palm)}" '  # noqa: E501
        'material="skin"' + (f" {w.arm_collision}" if w.physics else "")
    )
    w.site(f"{side}_hand", (sh_x, 0.004 * H, wrist_z - palm / 2), size=0.01)
    # The hand's centre of gravity as a camera sees it (palm and fingers by area): the point a
    # skin tracker measures and IK therefore drives.
    finger_len = hand - palm
    finger_centre = palm + finger_len / 2 - 0.004 * H
    area_palm, area_fingers = 0.048 * palm, 0.044 * finger_len
    centre = (area_palm * palm / 2 + area_fingers * finger_centre) / (area_palm + area_fingers)
    w.site(f"{side}_hand_centre", (sh_x, 0.004 * H, wrist_z - centre), size=0.01)
    w.close()  # hand
    w.close()  # forearm
    w.close()  # upperarm
    w.close()  # clavicle


def _keyframes(xml: _Xml, design: dict[str, Any], joint_order: list[dict[str, Any]]) -> None:
    names = [j["name"] for j in joint_order]
    by_name = {j["name"]: j for j in joint_order}
    xml.open("keyframe")
    xml.leaf("key", f'name="rest" qpos="{_fmt(*([0.0] * len(names)))}"')
    for key, values in design.get("keyframe", {}).items():
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise AvatarError(
                f"keyframe {key!r} in avatar.toml names unknown joints {unknown}; joints: {names}"
            )
        qpos = []
        for name in names:
            v = float(values.get(name, 0.0))
            qpos.append(math.radians(v) if by_name[name]["kind"] == "hinge" else v)
        xml.leaf("key", f'name={quoteattr(key)} qpos="{_fmt(*qpos)}"')
    xml.close("keyframe")


def main(argv: list[str] | None = None) -> int:
    """Regenerate ``avatar_model/avatar.xml`` and ``avatar_physics.xml`` (or another height elsewhere)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--height", type=float, default=None, help="body height [m]")
    parser.add_argument("--out", type=Path, default=avatar_model_dir() / "avatar.xml")
    parser.add_argument(
        "--physics-out",
        type=Path,
        default=avatar_model_dir() / "avatar_physics.xml",
        help="where the simulated body goes",
    )
    args = parser.parse_args(argv)
    args.out.write_text(build_avatar_xml(args.height))
    args.physics_out.write_text(build_avatar_xml(args.height, physics=True))
    print(f"wrote {args.out} and {args.physics_out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
