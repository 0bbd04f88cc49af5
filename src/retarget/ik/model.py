"""The IK model: the avatar's arms alone, every other joint welded at its reference pose.

IK drives only the arm joints the avatar's map lists (for the shipped avatar: shoulder, elbow, wrist
per side). Solving on a model with the spine, neck, face and leg joints removed keeps the QP small
(14 variables instead of 47 for the shipped avatar): mink's cost grows with ``nv``. The head and
torso stay at their reference pose in this model, so collision avoidance sees them there.

Collision classes are set here from the map, whatever the MJCF had: the arms' collision geoms
collide with the body's collision geoms and with nothing else (``contype``/``conaffinity`` 2/1
against 1/2), and each upper-arm pair IK keeps apart is an explicit contact pair (its clavicle is
welded to the torso here, so MuJoCo's filter would drop it as parent-child), so MuJoCo's collision
pass finds exactly the pairs IK keeps apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import ARM_DOFS, ARM_GEOMS, BODY_GEOMS, SIDES, Avatar
from retarget.avatar.kinematics import ancestors, body_geoms, subtree_bodies
from retarget.exceptions import IKError

__all__ = ["ARM_DOFS", "ARM_GEOMS", "BODY_GEOMS", "ArmModel", "build_arm_model", "collision_geoms"]


@dataclass(frozen=True)
class ArmModel:
    """The reduced model and its index maps to and from the full avatar.

    Attributes:
        model: compiled MuJoCo model with only the arm joints.
        joint_names: its joints, in its qpos order.
        full_qpos_index: (nq_ik,) index into the full avatar's qpos for each IK joint.
        side_dofs: per side, the IK dof indices of that arm, in the map's order.
        side_joints: per side, the arm's joint names, in the map's order.
        shoulder_body: per side, the body whose origin is the shoulder joint centre.
        elbow_body: per side, the body at the elbow (``None`` when the map names none).
        hand_site: per side, the site IK drives.
        arm_geoms: per side, the geoms kept out of the body.
        body_geoms: the geoms the arms must stay out of.
        upper_arm_pairs: per side, (upper-arm geom, body geom) name pairs also kept apart: the
            geoms between shoulder and elbow against the body geoms they clear at the rest pose
            and leave in some arm pose (an upper arm starts at the shoulder: the pairs that touch
            or stay close there are the joint itself, and are left out).
    """

    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    full_qpos_index: npt.NDArray[np.intp]
    side_dofs: dict[str, npt.NDArray[np.intp]]
    side_joints: dict[str, tuple[str, ...]]
    shoulder_body: dict[str, str]
    elbow_body: dict[str, str | None]
    hand_site: dict[str, str]
    arm_geoms: dict[str, tuple[str, ...]]
    body_geoms: tuple[str, ...]
    upper_arm_pairs: dict[str, tuple[tuple[str, str], ...]]

    def to_full(self, q_ik: npt.ArrayLike, q_full: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """A copy of ``q_full`` with the arm joints set from ``q_ik``."""
        out = np.array(q_full, dtype=np.float64)
        out[self.full_qpos_index] = q_ik
        return out

    def from_full(self, q_full: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The arm joints of a full-avatar qpos."""
        return np.asarray(q_full, dtype=np.float64)[self.full_qpos_index].copy()


def collision_geoms(avatar: Avatar) -> tuple[dict[str, tuple[str, ...]], tuple[str, ...]]:
    """Per side the arm geoms kept out of the body, and the body geoms (the map's, or its defaults).

    Defaults: an arm's geoms from its elbow body down (the hand body's when the map names no
    elbow); the body's are every other geom that is not on an arm and not on the world body.
    """
    model = avatar.model
    arms: dict[str, tuple[str, ...]] = {}
    arm_bodies: set[int] = set()
    for side in SIDES:
        arm = avatar.map.arm(side)
        top_name = arm.elbow
        if top_name is None:
            top = int(model.site_bodyid[model.site(avatar.hand_site(side)).id])
        else:
            top = avatar.body_id(top_name)
        shoulder_down = subtree_bodies(model, avatar.body_id(arm.shoulder))
        arm_bodies.update(shoulder_down)
        if arm.collision_geoms:
            arms[side] = arm.collision_geoms
        else:
            arms[side] = tuple(model.geom(g).name for g in body_geoms(model, subtree_bodies(model, top)))
    if avatar.map.body_geoms:
        body = avatar.map.body_geoms
    else:
        others = [b for b in range(1, model.nbody) if b not in arm_bodies]
        body = tuple(model.geom(g).name for g in body_geoms(model, others) if model.geom(g).name)
    for side, names in arms.items():
        unnamed = [n for n in names if not n]
        if unnamed:
            raise IKError(
                f"the {side} arm of {avatar.model_file} has unnamed geoms below the elbow; name them or "
                "list the arm's collision_geoms in the avatar map"
            )
    return arms, body


def build_arm_model(avatar: Avatar) -> ArmModel:
    """Compile the arms-only IK model from the avatar's MJCF.

    Args:
        avatar: the loaded avatar (its map gives the arm joints, hands and collision geoms).

    Raises:
        IKError: the map's arm joints, hand sites or geoms are missing, or the model cannot compile.
    """
    spec = avatar.new_spec()
    keep = {name for side in SIDES for name in avatar.map.arm(side).joints}
    missing = sorted(keep - {j.name for j in avatar.joints})
    if missing:
        raise IKError(f"the avatar lacks arm joints IK needs: {missing} ({avatar.model_file})")
    arm_geoms, body = collision_geoms(avatar)
    upper_pairs = _upper_arm_pairs(avatar, _upper_arm_geoms(avatar, arm_geoms), body)
    for joint in list(spec.joints):
        if joint.name not in keep:
            spec.delete(joint)
    # What the model drives or measures refers to the joints removed: kinematics needs none of it.
    for element in (*spec.keys, *spec.actuators, *spec.sensors, *spec.equalities, *spec.tendons):
        spec.delete(element)
    # The welded joints that carry an arm must be at rest in qpos0, where the IK model welds them.
    _check_welds_at_rest(avatar)
    colliding = {name: (2, 1) for names in arm_geoms.values() for name in names}
    colliding.update({name: (1, 2) for name in body})
    for geom in spec.geoms:
        contype, conaffinity = colliding.get(geom.name, (0, 0))
        geom.contype, geom.conaffinity = contype, conaffinity
    for a, b in (pair for pairs in upper_pairs.values() for pair in pairs):
        spec.add_pair(geomname1=a, geomname2=b)
    try:
        model = spec.compile()
    except ValueError as err:
        raise IKError(f"cannot compile the IK arm model of {avatar.model_file}: {err}") from err
    names = tuple(model.joint(i).name for i in range(model.njnt))
    full_index = np.array([avatar.joint(n).qpos_index for n in names], dtype=np.intp)
    side_joints = {side: avatar.map.arm(side).joints for side in SIDES}
    side_dofs = {
        side: np.array([model.joint(n).dofadr[0] for n in side_joints[side]], dtype=np.intp) for side in SIDES
    }
    sites = {side: avatar.hand_site(side) for side in SIDES}
    for site in sites.values():
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            raise IKError(f"the avatar has no hand site {site!r} ({avatar.model_file})")
    for name in [g for names in arm_geoms.values() for g in names] + list(body):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) < 0:
            raise IKError(f"the avatar has no geom {name!r} that collision avoidance needs")
    return ArmModel(
        upper_arm_pairs=upper_pairs,
        model=model,
        joint_names=names,
        full_qpos_index=full_index,
        side_dofs=side_dofs,
        side_joints=side_joints,
        shoulder_body={side: avatar.map.arm(side).shoulder for side in SIDES},
        elbow_body={side: avatar.map.arm(side).elbow for side in SIDES},
        hand_site=sites,
        arm_geoms=arm_geoms,
        body_geoms=body,
    )


def _upper_arm_geoms(avatar: Avatar, arm_geoms: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """Per side the named geoms from the shoulder body down to the elbow body (none without an elbow)."""
    model = avatar.model
    out: dict[str, tuple[str, ...]] = {}
    for side in SIDES:
        arm = avatar.map.arm(side)
        if arm.elbow is None:
            out[side] = ()
            continue
        bodies = set(subtree_bodies(model, avatar.body_id(arm.shoulder))) - set(
            subtree_bodies(model, avatar.body_id(arm.elbow))
        )
        names = (model.geom(g).name for g in body_geoms(model, sorted(bodies)))
        out[side] = tuple(n for n in names if n and n not in arm_geoms[side])
    return out


UPPER_ARM_REST_CLEARANCE_M = 0.005
"""An upper-arm geom is kept out of a body geom it clears by more than this at the rest pose [m]..."""

UPPER_ARM_FREE_M = 0.03
"""... and that it gets farther from than this in some arm pose: a pair that stays close in every
pose is the shoulder joint itself (the dm_control humanoid's upper arm is within 6.6 mm of its
torso wherever the arm points) [m]."""

_UPPER_ARM_POSES = 64
"""Random in-limit arm poses (seeded) that test how far an upper arm gets from a body geom."""


def _upper_arm_pairs(
    avatar: Avatar, upper_arms: dict[str, tuple[str, ...]], body: tuple[str, ...]
) -> dict[str, tuple[tuple[str, str], ...]]:
    """The (upper-arm geom, body geom) pairs IK keeps apart, per side.

    Those apart by more than :data:`UPPER_ARM_REST_CLEARANCE_M` at the rest pose that the arm can
    take farther apart than :data:`UPPER_ARM_FREE_M`.
    """
    model = avatar.model
    fromto = np.zeros(6)
    ids = {
        side: [(model.geom(a).id, model.geom(b).id) for a in upper_arms[side] for b in body] for side in SIDES
    }

    def distances(data: mujoco.MjData, side: str) -> npt.NDArray[np.float64]:
        return np.array([mujoco.mj_geomDistance(model, data, a, b, 1.0, fromto) for a, b in ids[side]])

    rest = avatar.rest_qpos
    out: dict[str, tuple[tuple[str, str], ...]] = {}
    rng = np.random.default_rng(0)
    for side in SIDES:
        if not ids[side]:
            out[side] = ()
            continue
        at_rest = distances(avatar.new_data(rest), side)
        joints = [avatar.joint(n) for n in avatar.map.arm(side).joints]
        lo, hi = np.array([j.range[0] for j in joints]), np.array([j.range[1] for j in joints])
        farthest = np.zeros(len(ids[side]))
        for _ in range(_UPPER_ARM_POSES):
            q = rest.copy()
            q[[j.qpos_index for j in joints]] = rng.uniform(lo, hi)
            np.maximum(farthest, distances(avatar.new_data(q), side), out=farthest)
        keep = (at_rest > UPPER_ARM_REST_CLEARANCE_M) & (farthest > UPPER_ARM_FREE_M)
        kept = (pair for pair, k in zip(ids[side], keep, strict=True) if k)
        out[side] = tuple((model.geom(a).name, model.geom(b).name) for a, b in kept)
    return out


def _check_welds_at_rest(avatar: Avatar) -> None:
    """Check that the welded joints carrying the arms are at their rest pose in the IK model.

    The IK model welds every other joint at ``qpos0``. The shipped avatar's rest is its ``qpos0``;
    another model's rest may differ where ``qpos0`` is outside a joint's limits (the CMU humanoid's
    knees): harmless for joints that do not carry an arm.
    """
    rest = avatar.rest_qpos
    if np.array_equal(rest, avatar.model.qpos0):
        return
    model = avatar.model
    carrying = set()  # bodies whose pose moves an arm: the arms' ancestors
    for side in SIDES:
        carrying.update(ancestors(model, avatar.body_id(avatar.map.arm(side).shoulder)))
    arm_joints = {n for s in SIDES for n in avatar.map.arm(s).joints}
    moved = [j for j in avatar.joints if rest[j.qpos_index] != model.qpos0[j.qpos_index]]
    welded = [
        j.name
        for j in moved
        if j.name not in arm_joints and int(model.jnt_bodyid[model.joint(j.name).id]) in carrying
    ]
    if welded:
        raise IKError(
            f"the rest pose of {avatar.model_file} bends joints the IK welds ({welded}); give the model "
            "a rest keyframe equal to its zero pose for those joints"
        )
