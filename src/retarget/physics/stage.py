"""The simulated avatar: the IK pose is the reference, MuJoCo dynamics give the pose the sinks see.

One stage between the IK (with the behaviour layers on top) and the FBA conversion. The model is
``avatar_model/avatar_physics.xml``, generated from ``avatar.toml`` by :mod:`retarget.avatar_builder`:
the kinematic avatar's bodies, joints and geoms with Winter's segment masses and inertias, gravity,
joint damping and armature, contacts between the arms (upper arms, forearms, hands) and the body
(torso, neck, head), and one force-limited actuator per spine, neck, head and arm joint. An
optional desk (``[scene]``) is added here. The face rig has no actuators: it is kinematic and
shows the reference exactly.

Per video frame, with the frame period ``T`` cut into ``n`` substeps of the fixed timestep:

- every actuated joint is a PD servo on the reference, its gains scaled by the joint's effective
  inertia ``I`` in the current pose (the diagonal of MuJoCo's joint-space inertia matrix):
  ``kp = I w^2``, ``kv = 2 zeta I w`` for one natural frequency ``w`` shared by all joints;
- the reference moves linearly from the last frame's pose to this one over the substeps, its
  velocity that of the frame (``(q_k - q_{k-1}) / T``);
- a feed-forward torque from inverse dynamics (``mj_rne``) on the reference: gravity, Coriolis,
  joint damping and ``M`` times the reference acceleration (or gravity alone, see
  :class:`~retarget.config.Feedforward`), so the arms follow without sagging;
- MuJoCo clamps every actuator force to its limit; contacts keep the arms out of the body (and the
  desk), whatever the reference does.

An arm whose hand is lost (no live target, no gesture) is released: its gains and feed-forward ramp
to zero over ``release_s`` while its damping rises, so it falls and settles under gravity; when it
is driven again its gains ramp back over ``regain_s``. The simulation is deterministic: the same
reference gives the same poses.

:class:`PhysicsStage` also measures, per frame, the simulated against the kinematic reference
(hand position, joint angles, penetration, force saturation, hand jerk); :meth:`PhysicsStage.report`
sums them up for ``summary.json``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar
from retarget.config import Feedforward, PhysicsConfig, SceneConfig
from retarget.exceptions import AvatarError, RetargetError
from retarget.physics.mapped import mapped_physics_spec
from retarget.physics.metrics import PhysicsMetrics
from retarget.resources import avatar_model_dir, load_toml

logger = logging.getLogger(__name__)

SIDES = ("right", "left")
#: Desk board size: width (x), depth (y), thickness (z) [m].
DESK_SIZE_M = (1.4, 0.7, 0.04)
_SATURATED = 1.0 - 1e-9  # |force| >= this * limit counts as at the limit


def load_physics_model(avatar: Avatar, scene: SceneConfig | None = None) -> mujoco.MjModel:
    """Compile the simulated avatar (``avatar_physics.xml``), with a desk when ``scene`` asks.

    Args:
        avatar: the kinematic avatar; the simulated one is built for its height and must have the
            same joints in the same order (the same qpos layout). A mapped avatar (another MJCF)
            uses ``MODEL_physics.xml`` beside its model where there is one (the shipped avatar's
            ``avatar.xml`` has ``avatar_physics.xml``), else gets its simulated body from
            :func:`retarget.physics.mapped.mapped_physics_spec`.
        scene: the surroundings (default: none).

    Raises:
        AvatarError: the model cannot be compiled or its joints differ from the avatar's.
    """
    from retarget.avatar_builder import build_avatar_xml

    scene = scene or SceneConfig()
    design = load_toml(avatar_model_dir() / "avatar.toml")
    path = avatar_model_dir() / "avatar_physics.xml"
    own_body = None if avatar.source is None else avatar.source.with_name(f"{avatar.source.stem}_physics.xml")
    try:
        if own_body is not None and own_body.is_file():  # a model shipped with its simulated body
            path = own_body
            spec = mujoco.MjSpec.from_file(str(path))
        elif avatar.source is not None:
            path = avatar.source
            spec = mapped_physics_spec(avatar, design)
        elif avatar.height_m == float(design["body"]["height_m"]) and path.is_file():
            spec = mujoco.MjSpec.from_file(str(path))
        else:
            spec = mujoco.MjSpec.from_string(build_avatar_xml(avatar.height_m, physics=True))
        if scene.desk:
            _add_desk(spec, scene, design)
        model = spec.compile()
    except ValueError as err:  # MuJoCo's compile errors
        raise AvatarError(f"cannot compile the simulated avatar ({path.name}): {err}") from err
    names = [model.joint(i).name for i in range(model.njnt)]
    expected = [j.name for j in avatar.joints]
    if names != expected or model.nq != avatar.model.nq:
        raise AvatarError(
            f"{path.name} has joints {names}, the avatar {expected}; regenerate both with "
            "`python -m retarget.avatar_builder`"
        )
    return model


def _add_desk(spec: mujoco.MjSpec, scene: SceneConfig, design: dict) -> None:
    width, depth, thickness = DESK_SIZE_M
    contact = design["dynamics"]["contact"]
    if spec.material("desk") is None:  # a model without the shipped avatar's desk material
        spec.add_material(name="desk", rgba=list(design["looks"]["desk"]))
    spec.worldbody.add_geom(
        name="desk",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[width / 2, depth / 2, thickness / 2],
        pos=[0.0, -(scene.desk_distance_m + depth / 2), scene.desk_height_m - thickness / 2],
        material="desk",
        contype=1,  # the body's collision class: the arms collide with it, the torso does not
        conaffinity=2,
        solref=[contact["timeconst_s"], contact["dampratio"]],
        margin=contact["margin_m"],
        friction=[contact["friction"], 0.005, 0.0001],
    )


@dataclass(frozen=True)
class PhysicsFrame:
    """One simulated frame.

    Attributes:
        qpos: the simulated pose [rad, m], the face rig from the reference (see
            :meth:`PhysicsStage._shown` on joint limits).
        drive: per side ("right"/"left") the servo weight of that arm (1 driven, 0 released).
        penetration_m: deepest contact between an arm and the body or desk during the frame [m].
        saturated: actuator-substeps of this frame whose force was at its limit.
    """

    qpos: npt.NDArray[np.float64]
    drive: dict[str, float]
    penetration_m: float
    saturated: int


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class PhysicsStage:
    """The simulated avatar following a reference pose, frame by frame.

    Args:
        avatar: the kinematic avatar (its joint map; the reference poses are its qpos).
        fps: the video's frame rate [Hz]: the timestep is ``1 / fps / n`` for the fewest substeps
            ``n`` within ``config.max_timestep_s``.
        config: controller settings.
        scene: the surroundings (a desk).

    Raises:
        RetargetError: ``fps`` is not positive.
        AvatarError: the simulated model is missing or does not match the avatar.
    """

    def __init__(
        self,
        avatar: Avatar,
        *,
        fps: float,
        config: PhysicsConfig | None = None,
        scene: SceneConfig | None = None,
    ) -> None:
        if not fps > 0:
            raise RetargetError(f"the physics needs a positive frame rate; got {fps} fps")
        self.avatar = avatar
        self.config = config or PhysicsConfig()
        self.scene = scene or SceneConfig()
        self.model = load_physics_model(avatar, self.scene)
        m = self.model
        self.frame_dt_s = 1.0 / fps
        self.substeps = max(1, math.ceil(self.frame_dt_s / self.config.max_timestep_s - 1e-9))
        m.opt.timestep = self.frame_dt_s / self.substeps
        self.data = mujoco.MjData(m)
        act_joints = m.actuator_trnid[:, 0]
        self._act_q = m.jnt_qposadr[act_joints].copy()
        self._act_dof = m.jnt_dofadr[act_joints].copy()
        self._limit = m.actuator_forcerange[:, 1].copy()
        face = np.setdiff1d(np.arange(m.njnt), act_joints)
        self._face_q = m.jnt_qposadr[face].copy()
        self._face_dof = m.jnt_dofadr[face].copy()
        self._diagonal = (m.M_rowadr + m.M_rownnz - 1)[self._act_dof]
        self._damping = m.dof_damping[self._act_dof].copy()
        names = [m.joint(j).name for j in act_joints]
        # What a released arm lets go: the joints IK drives (the shoulder girdle keeps its servo).
        self._side_mask = {
            side: np.array([n in set(avatar.map.arm(side).joints) for n in names], dtype=bool)
            for side in SIDES
        }
        lower, upper = avatar.lower_upper()
        self._lower, self._upper = lower[self._act_q], upper[self._act_q]
        self._omega = 2.0 * math.pi * self.config.bandwidth_hz
        design = load_toml(avatar_model_dir() / "avatar.toml")
        self._peak_accel = float(design["dynamics"]["actuation"]["peak_acceleration_rad_s2"])
        self._ref_data = mujoco.MjData(m)  # the reference pose: inverse dynamics and the metrics
        self._out_data = mujoco.MjData(m)  # the simulated pose shown (metrics)
        self._rne = np.zeros(m.nv)
        self._site = {side: m.site(avatar.hand_site(side)).id for side in SIDES}
        self.metrics = PhysicsMetrics(fps=fps, sides=SIDES)
        self._started = False
        self._velocity = np.zeros(len(self._act_q))
        self._target = np.zeros(len(self._act_q))  # the servos' target (the rate-limited reference)
        self._ramp = dict.fromkeys(SIDES, 1.0)
        self._peak_force = np.zeros(len(self._act_q))  # the largest |actuator force| so far [N m]
        self._substep_forces = np.zeros((self.substeps, m.nu))
        self._ever_driven = dict.fromkeys(SIDES, False)

    # -- state ----------------------------------------------------------------------------------

    @property
    def timestep_s(self) -> float:
        """The physics timestep [s]."""
        return float(self.model.opt.timestep)

    def reset(self, qpos: npt.ArrayLike, *, drive: Mapping[str, bool] | None = None) -> None:
        """Start at rest in ``qpos`` (an avatar qpos), each arm driven or released as ``drive`` says."""
        q = np.array(qpos, dtype=np.float64)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        mujoco.mj_forward(self.model, self.data)
        self._started = True
        self._target = q[self._act_q].copy()
        self._velocity[:] = 0.0
        self._ramp = {side: 1.0 if (drive or {}).get(side, True) else 0.0 for side in SIDES}

    # -- simulation -----------------------------------------------------------------------------

    def step(self, reference: npt.ArrayLike, *, drive: Mapping[str, bool] | None = None) -> PhysicsFrame:
        """Simulate one frame towards ``reference``.

        Args:
            reference: (nq,) the kinematic pose of this frame [rad, m] (IK and behaviours).
            drive: per side whether something drives that arm this frame (a tracked hand or a
                gesture). An arm that was driven before and is not now is released (tracking
                loss); until it is first driven it holds the reference. Missing sides count as
                driven.

        Returns:
            The simulated frame. The first call starts the simulation in ``reference``.
        """
        t0 = time.perf_counter()
        ref = np.asarray(reference, dtype=np.float64)
        if ref.shape != (self.model.nq,) or not np.all(np.isfinite(ref)):
            raise RetargetError(
                f"the physics reference must be a finite ({self.model.nq},) qpos; got shape {ref.shape}"
            )
        wanted = {side: bool((drive or {}).get(side, True)) for side in SIDES}
        for side in SIDES:  # an arm is released on tracking loss: never before it was first driven
            self._ever_driven[side] |= wanted[side]
            wanted[side] |= not self._ever_driven[side]
        if not self._started:
            self.reset(ref, drive=wanted)
            frame = PhysicsFrame(self._shown(ref), dict(self._ramp), 0.0, 0)
            self._measure(ref, frame, wanted, time.perf_counter() - t0)
            return frame
        frame = self._simulate(ref, wanted)
        self._measure(ref, frame, wanted, time.perf_counter() - t0)
        return frame

    def _simulate(self, ref: npt.NDArray[np.float64], wanted: Mapping[str, bool]) -> PhysicsFrame:
        m, d, c = self.model, self.data, self.config
        T = self.frame_dt_s
        for side in SIDES:  # ramp each arm's weight towards driven (1) or released (0)
            span = c.regain_s if wanted[side] else c.release_s
            step = 1.0 if span <= 0 else T / span
            goal = 1.0 if wanted[side] else 0.0
            self._ramp[side] += float(np.clip(goal - self._ramp[side], -step, step))
        weight = np.ones(len(self._act_q))
        for side in SIDES:
            weight[self._side_mask[side]] = _smoothstep(self._ramp[side])
        # The servos' target follows the reference at most at max_speed: a jump between two frames
        # (an IK re-seed, a random test pose) is followed as fast as a body moves, not in one frame.
        start = self._target
        target = start + np.clip(ref[self._act_q] - start, -c.max_speed_rad_s * T, c.max_speed_rad_s * T)
        velocity = (target - start) / T
        acceleration = np.clip((velocity - self._velocity) / T, -self._peak_accel, self._peak_accel)
        self._target = target
        self._velocity = velocity
        pose = ref.copy()
        pose[self._act_q] = target  # where the servos are headed this frame
        feedforward = weight * self._feedforward(pose, velocity, acceleration)
        inertia = d.M[self._diagonal]  # effective inertia in the current pose (the last forward pass)
        kp = weight * inertia * self._omega**2
        kv_servo = weight * inertia * 2.0 * c.damping_ratio * self._omega
        kv = kv_servo + (1.0 - weight) * inertia / c.relaxed_damping_time_s
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = -kv
        fractions = np.arange(1, self.substeps + 1)[:, None] / self.substeps
        ctrl = kp * (start + fractions * (target - start)) + (kv_servo * velocity + feedforward)
        d.qpos[self._face_q] = ref[self._face_q]  # the face rig is kinematic
        d.qvel[self._face_dof] = 0.0
        deepest = 0.0
        forces = self._substep_forces  # each substep's actuator forces, measured after the loop
        for i, row in enumerate(ctrl):
            d.ctrl[:] = row
            mujoco.mj_step(m, d)
            if d.ncon:  # contacts within the margin have dist > 0: only dist < 0 is penetration
                deepest = max(deepest, -float(d.contact.dist.min()))
            forces[i] = d.actuator_force
        np.abs(forces, out=forces)
        saturated = int(np.count_nonzero(forces >= self._limit * _SATURATED))
        np.maximum(self._peak_force, forces.max(axis=0), out=self._peak_force)
        return PhysicsFrame(self._shown(d.qpos), dict(self._ramp), max(deepest, 0.0), saturated)

    def _feedforward(
        self,
        pose: npt.NDArray[np.float64],
        velocity: npt.NDArray[np.float64],
        acceleration: npt.NDArray[np.float64],
    ) -> npt.NDArray[np.float64]:
        """Inverse dynamics (``mj_rne``) on the servos' target: the torque that moves it as it moves.

        Args:
            pose: (nq,) the target pose [rad, m].
            velocity: (n_actuators,) the actuated joints' target velocity [rad/s].
            acceleration: (n_actuators,) their target acceleration [rad/s^2] (used by
                ``Feedforward.INVERSE_DYNAMICS`` only).
        """
        m, rd = self.model, self._ref_data
        rd.qpos[:] = pose
        rd.qvel[:] = 0.0
        rd.qacc[:] = 0.0
        mode = self.config.feedforward
        moving = mode in (Feedforward.BIAS, Feedforward.INVERSE_DYNAMICS)
        if moving:
            rd.qvel[self._act_dof] = velocity
        if mode is Feedforward.INVERSE_DYNAMICS:
            rd.qacc[self._act_dof] = acceleration
        mujoco.mj_kinematics(m, rd)
        mujoco.mj_comPos(m, rd)
        if mode is Feedforward.NONE:
            return np.zeros(len(self._act_q))
        mujoco.mj_comVel(m, rd)
        mujoco.mj_rne(m, rd, 1 if mode is Feedforward.INVERSE_DYNAMICS else 0, self._rne)
        torque = self._rne[self._act_dof].copy()
        if moving:
            torque += self._damping * velocity  # the joint damping the reference motion meets
        return torque

    def _shown(self, qpos: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The simulated pose as it is: not clipped to the joint limits, which MuJoCo keeps softly.

        Where a contact presses a joint against its limit (a hand wedged between chin and neck) the
        joint may end a few degrees beyond it; clipping it back would put the hand into the body
        (by 11 mm in the random-target test). The FBA import clips and counts such values.
        """
        return np.array(qpos, dtype=np.float64)

    # -- measuring ------------------------------------------------------------------------------

    def _measure(
        self, ref: npt.NDArray[np.float64], frame: PhysicsFrame, wanted: Mapping[str, bool], seconds: float
    ) -> None:
        t0 = time.perf_counter()
        m, rd, od = self.model, self._ref_data, self._out_data
        rd.qpos[:] = ref
        mujoco.mj_kinematics(m, rd)
        mujoco.mj_collision(m, rd)
        ref_depth = max(0.0, -float(rd.contact.dist.min())) if rd.ncon else 0.0
        od.qpos[:] = frame.qpos
        mujoco.mj_kinematics(m, od)
        hands_ref = np.array([rd.site_xpos[self._site[s]] for s in SIDES])
        hands_sim = np.array([od.site_xpos[self._site[s]] for s in SIDES])
        self.metrics.add(
            hands_sim=hands_sim,
            hands_ref=hands_ref,
            driven=np.array([wanted[s] for s in SIDES]),
            joint_error=(frame.qpos - ref)[self._act_q],
            limit_overshoot=float(
                np.max(
                    np.maximum(self._lower - frame.qpos[self._act_q], frame.qpos[self._act_q] - self._upper)
                )
            ),
            joint_driven=self._driven_joints(wanted),
            penetration_m=frame.penetration_m,
            reference_penetration_m=ref_depth,
            saturated=frame.saturated,
            actuator_substeps=self.substeps * len(self._act_q),
            sim_ms=seconds * 1e3,
        )
        self.metrics.metrics_ms.append((time.perf_counter() - t0) * 1e3)

    def _driven_joints(self, wanted: Mapping[str, bool]) -> npt.NDArray[np.bool_]:
        """Actuated joints that follow the reference this frame: all but those of released arms."""
        mask = np.ones(len(self._act_q), dtype=bool)
        for side in SIDES:
            if not wanted[side]:
                mask &= ~self._side_mask[side]
        return mask

    def report(self) -> dict:
        """The ``physics`` block of ``summary.json`` (see :meth:`PhysicsMetrics.summary`)."""
        out: dict[str, Any] = {
            "enabled": True,
            "timestep_ms": self.timestep_s * 1e3,
            "substeps_per_frame": self.substeps,
            "bandwidth_hz": self.config.bandwidth_hz,
            "damping_ratio": self.config.damping_ratio,
            "feedforward": self.config.feedforward.value,
            "desk": self.scene.desk,
        }
        out.update(self.metrics.summary())
        if self.metrics.hands_sim:
            out["force_saturation"]["max_force_over_limit"] = float(np.max(self._peak_force / self._limit))
        return out
