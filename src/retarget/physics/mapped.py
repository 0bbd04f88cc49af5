"""The simulated body of a mapped avatar (``--avatar MODEL.xml``): the same rules as the shipped one.

The shipped avatar's simulated body is generated with its MJCF (``avatar_physics.xml``). Another
model is given one here, from its own masses and inertias (MuJoCo's, from its geoms), with the
rules of ``avatar.toml [dynamics]``:

- its own actuators are removed; every joint that carries no FAP gets a force-limited servo
  actuator (the face rig and the carrier joints of a FAP-only head stay kinematic), with the force
  limit of :func:`force_limits` (the shipped avatar's rule: hold any pose while the joint's part
  accelerates at the peak acceleration), joint damping ``I_rest / damping_time`` and armature
  ``armature_fraction * I_rest``;
- the model's joint springs are removed from the actuated joints (the servos hold the pose; the
  feed-forward knows no springs);
- contacts as in the shipped body: the arms' collision geoms of the map against its body geoms,
  with the contact time constant, damping ratio, margin and friction of ``[dynamics.contact]``,
  nothing else colliding; the joint limits as stiff as the contacts;
- gravity down (-z), the implicit-fast integrator.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retarget.avatar import SIDES, Avatar
from retarget.avatar.avatar_map import HEAD_CARRIER_JOINTS
from retarget.avatar_builder import sampled_joint_demand

#: Random poses over which a mapped model's force limits take their maxima (seeded).
FORCE_RULE_POSES = 512


def actuated_joints(avatar: Avatar) -> list[str]:
    """The joints a servo drives: every joint without a FAP, but the carriers of a FAP-only head."""
    carriers = set(HEAD_CARRIER_JOINTS.values())
    return [j.name for j in avatar.joints if j.fap is None and j.name not in carriers]


def mapped_physics_spec(avatar: Avatar, design: dict) -> mujoco.MjSpec:
    """The simulated body of a mapped avatar as an MjSpec (see the module docstring)."""
    from retarget.ik.model import collision_geoms

    spec = avatar.new_spec()
    for element in (*spec.actuators, *spec.sensors, *spec.keys):
        spec.delete(element)
    contact = design["dynamics"]["contact"]
    solref = [float(contact["timeconst_s"]), float(contact["dampratio"])]
    arms, body = collision_geoms(avatar)
    classes = {name: (2, 1) for side in SIDES for name in arms[side]}
    classes.update({name: (1, 2) for name in body})
    for geom in spec.geoms:
        contype, conaffinity = classes.get(geom.name, (0, 0))
        geom.contype, geom.conaffinity = contype, conaffinity
        if geom.name in classes:
            geom.solref = solref
            geom.margin = float(contact["margin_m"])
            geom.friction = [float(contact["friction"]), 0.005, 0.0001]
            geom.condim = 3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    names = actuated_joints(avatar)
    wanted = set(names)
    for joint in spec.joints:
        joint.solref_limit = solref
        if joint.name in wanted:
            joint.stiffness = np.zeros(len(joint.stiffness))
    model = spec.compile()
    rules = design["dynamics"]["actuation"]
    limits, inertia = force_limits(model, avatar, names, float(rules["peak_acceleration_rad_s2"]))
    for name in names:
        joint = spec.joint(name)
        damping = np.zeros(len(joint.damping))
        damping[0] = inertia[name] / float(rules["damping_time_s"])
        joint.damping = damping
        joint.armature = float(rules["armature_fraction"]) * inertia[name]
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[1.0] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0.0] * 10,
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-limits[name], limits[name]],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,  # the control is a torque target, unbounded
            actlimited=mujoco.mjtLimited.mjLIMITED_FALSE,
            gear=[1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    return spec


def force_limits(
    model: mujoco.MjModel, avatar: Avatar, names: list[str], peak_acceleration: float
) -> tuple[dict[str, float], dict[str, float]]:
    """Per actuated joint: its force limit [N m] and its effective inertia at rest [kg m^2].

    The rule of :func:`retarget.avatar_builder.joint_dynamics_of`: the largest, over random poses
    within the limits (and rest), of ``|g_j(q)| + a * sum_i |M_ji(q)|``, ``i`` over the joint's
    part (an arm, the head, the torso; the other joints, legs, together), computed with the model's
    own inertias and without its armature and damping. Mirror joints take the larger of the two.
    """
    armature = model.dof_armature.copy()
    model.dof_armature[:] = 0.0  # M would count it
    specs = [avatar.joint(n) for n in names]
    qadr = np.array([s.qpos_index for s in specs], dtype=np.intp)
    index = {n: k for k, n in enumerate(names)}
    pairs = [(index[r], index[lft]) for r, lft in avatar.mirror_signs if r in index and lft in index]
    lo, hi = avatar.lower_upper()
    ranges = (
        np.where(np.isfinite(lo[qadr]), lo[qadr], -np.pi),
        np.where(np.isfinite(hi[qadr]), hi[qadr], np.pi),
    )
    inertia, _, _, limit = sampled_joint_demand(
        model,
        np.array([s.dof_index for s in specs], dtype=np.intp),
        qadr,
        [s.part or "other" for s in specs],
        ranges,
        base_qpos=avatar.rest_qpos,
        peak_acceleration=peak_acceleration,
        poses=FORCE_RULE_POSES,
        sample_base=True,
        mirrors=pairs,
    )
    model.dof_armature[:] = armature
    return (
        {n: float(limit[k]) for n, k in index.items()},
        {n: float(max(inertia[k], 1e-9)) for n, k in index.items()},
    )
