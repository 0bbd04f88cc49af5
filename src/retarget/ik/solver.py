"""Hand-position IK on the avatar's arms with mink: warm-started, a few iterations per frame.

Per frame and hand: the target is clamped to the arm's reach, mink solves a QP with a
position-only :class:`mink.FrameTask` per hand, a :class:`mink.PostureTask` regulariser, joint
limits, collision avoidance between the forearms/hands and the body and between the upper arms and
the body, and a velocity limit; a step that would still put an arm inside the body is shortened
for that arm. A reachable target that stays more than ``reseed_error_m`` off for more than
``reseed_after_frames`` frames (a warm-start local minimum, e.g. a hand caught on the wrong side of
the chest), or more than twice the tolerance off for ``refine_after_frames``, re-seeds that arm
(closed-form poses on the target, the map's seed poses, seeded random ones, and for an arm without
the closed form swivel poses) and keeps the best.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np
import numpy.typing as npt
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian

from retarget.avatar import Avatar
from retarget.avatar.kinematics import arm_reach
from retarget.exceptions import IKError
from retarget.ik.model import ArmModel, build_arm_model
from retarget.ik.seeds import arm_seeds, swivel_elbows

logger = logging.getLogger(__name__)

SIDES = ("right", "left")


class HandStatus(enum.Enum):
    """How a hand's solve ended this frame."""

    CONVERGED = "converged"  # within tolerance of its target
    CLAMPED = "clamped"  # target out of reach: the hand ends at the closest reachable point
    RESEEDED = "reseeded"  # a local minimum was escaped by re-seeding the arm
    MOVING = "moving"  # still on its way (more frames at this target will close the gap)
    FREE = "free"  # no target: the arm follows the posture task


@dataclass(frozen=True)
class HandResult:
    """One hand's outcome.

    Attributes:
        status: see :class:`HandStatus`.
        error_m: remaining distance between the hand site and its (clamped) target [m].
        target: the target actually pursued, after clamping, (3,) world [m]; ``None`` if free.
        requested: the target as given, (3,) world [m]; ``None`` if free.
        position: where the hand site ended, (3,) world [m].
    """

    status: HandStatus
    error_m: float
    target: npt.NDArray[np.float64] | None
    requested: npt.NDArray[np.float64] | None
    position: npt.NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """A frame's IK outcome.

    Attributes:
        qpos: the full avatar's qpos with the arm joints solved [rad, m] (a copy).
        hands: per side ("right", "left").
        iterations: QP iterations this frame took (re-seeding included).
    """

    qpos: npt.NDArray[np.float64]
    hands: dict[str, HandResult]
    iterations: int


@dataclass(frozen=True)
class IKSettings:
    """Solver options (defaults tuned for 25-30 fps tracking).

    Attributes:
        max_iterations: QP iterations per frame.
        tolerance_m: a hand within this of its target has converged [m].
        frame_dt_s: time step per iteration for the velocity limit [s].
        max_joint_speed_rad_s: velocity limit of every arm joint [rad/s].
        posture_cost: weight of the posture regulariser (relative to 1 for hand position).
        damping: Levenberg-Marquardt damping of the QP.
        collision_margin_m: distance kept between forearms/hands and the body [m].
        upper_arm_margin_m: distance kept between an upper arm and the body geoms it clears at
            rest (the chest: an arm across the body stops at it) [m]; ``None``: not kept.
        collision_detection_m: distance at which collision avoidance starts acting [m].
        reach_margin: targets are clamped to this fraction of the straight-arm reach.
        reseed_error_m: a reachable target further off than this counts as stuck [m].
        reseed_after_frames: stuck frames tolerated before re-seeding.
        reseed_iterations: iterations run from each seed.
        refine_after_frames: a reachable target still more than twice the tolerance off after
            this many frames (slow convergence along a limit) also re-seeds.
        solver: QP solver name for qpsolvers (mink's backend).
    """

    max_iterations: int = 3
    tolerance_m: float = 1e-3
    frame_dt_s: float = 1.0 / 25.0
    max_joint_speed_rad_s: float = 12.0
    posture_cost: float = 1e-3
    damping: float = 1e-4
    collision_margin_m: float = 0.01
    upper_arm_margin_m: float | None = 0.003
    collision_detection_m: float = 0.06
    reach_margin: float = 0.995
    reseed_error_m: float = 0.01
    reseed_after_frames: int = 3
    reseed_iterations: int = 25
    refine_after_frames: int = 10
    solver: str = "daqp"

    def __post_init__(self) -> None:
        checks = {
            "max_iterations": self.max_iterations >= 1,
            "tolerance_m": self.tolerance_m > 0,
            "frame_dt_s": self.frame_dt_s > 0,
            "max_joint_speed_rad_s": self.max_joint_speed_rad_s > 0,
            "posture_cost": self.posture_cost >= 0,
            "damping": self.damping >= 0,
            "collision_margin_m": self.collision_margin_m >= 0,
            "collision_detection_m": self.collision_detection_m > self.collision_margin_m,
            "upper_arm_margin_m": self.upper_arm_margin_m is None
            or 0 <= self.upper_arm_margin_m < self.collision_detection_m,
            "reach_margin": 0.5 < self.reach_margin <= 1.0,
            "reseed_error_m": self.reseed_error_m > self.tolerance_m,
            "reseed_after_frames": self.reseed_after_frames >= 0,
            "reseed_iterations": self.reseed_iterations >= 1,
            "refine_after_frames": self.refine_after_frames >= self.reseed_after_frames,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise IKError(f"invalid IK settings {bad}: {self!r}")


#: Pseudo-random arm poses within the limits added to the map's seed poses (seeded per side).
_RANDOM_SEEDS = 12
#: Elbow positions tried by the swivel seeds of an arm without the H-Anim shoulder, and the
#: iterations of the two-point IK that poses the arm on each.
_SWIVEL_SEEDS = 8
_SWIVEL_ITERATIONS = 12
#: Axes at rest [world] of a shoulder the closed-form seeds decompose (flexion, abduct, twisting)
#: and of the elbow: the shipped avatar's (H-Anim) arm.
_HANIM_ARM_AXES = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


@dataclass
class _SideState:
    stuck_frames: int = 0
    lingering_frames: int = 0
    seeds: list[npt.NDArray[np.float64]] = field(default_factory=list)


class _PairClearanceLimit(mink.Limit):
    """Keeps listed geom pairs at least ``margin_m`` apart, as mink's collision limit does.

    mink's :class:`~mink.CollisionAvoidanceLimit` leaves out the pairs of a body and its parent
    weld, and those whose contype/conaffinity do not match: in the IK model the clavicle is welded
    to the torso (and the upper arm's geom collides through an explicit pair only), so it would
    never keep an upper arm out of the chest. The pairs here are explicit (``(geom id, geom id)``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pairs: list[tuple[int, int]],
        *,
        gain: float,
        margin_m: float,
        detection_m: float,
    ) -> None:
        self.pairs, self.gain, self.margin_m, self.detection_m = pairs, gain, margin_m, detection_m
        self._fromto, self._normal = np.zeros(6), np.zeros(3)
        self._jac1, self._jac2 = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        model, data = configuration.model, configuration.data
        jac1, jac2 = self._jac1, self._jac2
        rows, bounds = [], []
        for a, b in self.pairs:
            dist = mujoco.mj_geomDistance(model, data, a, b, self.detection_m, self._fromto)
            if dist >= self.detection_m:
                continue
            row = compute_contact_normal_jacobian(model, data, a, b, self._fromto, self._normal, jac1, jac2)
            rows.append((-1.0 if dist >= 0 else 1.0) * row)
            bounds.append(self.gain * (dist - self.margin_m) / dt if dist > self.margin_m else 0.0)
        if not rows:
            return mink.Constraint()
        return mink.Constraint(G=np.array(rows), h=np.array(bounds))


def _position_task(frame_name: str, frame_type: str) -> mink.FrameTask:
    """A mink task on a frame's position only (its orientation free)."""
    return mink.FrameTask(
        frame_name=frame_name, frame_type=frame_type, position_cost=1.0, orientation_cost=0.0, lm_damping=1e-6
    )


class HandIK:
    """Solves both hands' positions frame by frame, warm-started from the previous frame.

    Args:
        avatar: the loaded avatar.
        settings: solver options.
    """

    def __init__(self, avatar: Avatar, *, settings: IKSettings | None = None) -> None:
        self.avatar = avatar
        self.settings = settings or IKSettings()
        self.arms: ArmModel = build_arm_model(avatar)
        model = self.arms.model
        self.configuration = mink.Configuration(model)
        self._posture_q = self.arms.from_full(avatar.keyframe("ready"))
        self.hand_tasks = {side: _position_task(self.arms.hand_site[side], "site") for side in SIDES}
        self.posture_task = mink.PostureTask(model=model, cost=self.settings.posture_cost)
        self.posture_task.set_target(self._posture_q)
        # the upper-arm pairs IK keeps apart (none when upper_arm_margin_m is None)
        self._upper_pairs: dict[str, list[tuple[int, int]]] = dict.fromkeys(SIDES, [])
        if self.settings.upper_arm_margin_m is not None:
            self._upper_pairs = {
                side: [(model.geom(a).id, model.geom(b).id) for a, b in self.arms.upper_arm_pairs[side]]
                for side in SIDES
            }
        self.limits = self._make_limits(model)
        configuration_limit, _velocity_limit, *collision_limits = self.limits
        self._limit_sets = (
            self.limits,
            [configuration_limit, *collision_limits],
            [configuration_limit],
        )
        self.relaxed_steps = 0  # QP steps that needed a limit dropped (infeasible otherwise)
        self.backtracked_steps = 0  # steps shortened so that no arm geom entered the body
        self._site_ids = {
            side: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, self.arms.hand_site[side])
            for side in SIDES
        }
        self._shoulder_ids = {
            side: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.arms.shoulder_body[side])
            for side in SIDES
        }
        self._fromto = np.zeros(6)
        self._side_pairs = {
            side: [
                (model.geom(a).id, model.geom(b).id)
                for a in self.arms.arm_geoms[side]
                for b in self.arms.body_geoms
            ]
            for side in SIDES
        }
        self._clearance_pairs = [pair for side in SIDES for pair in self._side_pairs[side]]
        self._geom_side = {model.geom(g).id: side for side in SIDES for g in self.arms.arm_geoms[side]}
        self._geom_side.update({a: side for side in SIDES for a, _ in self._upper_pairs[side]})
        self.reach_m = self._arm_reach()
        self._closed_form = {side: self._has_hanim_shoulder(side) for side in SIDES}
        self._lengths = self._segment_lengths()
        joint_ids = {side: [model.joint(n).id for n in self.arms.side_joints[side]] for side in SIDES}
        self._dof_limits = {
            side: (model.jnt_range[ids, 0], model.jnt_range[ids, 1]) for side, ids in joint_ids.items()
        }
        self._sides = {side: _SideState(seeds=self._seed_list(side)) for side in SIDES}
        # the two-point IK of the swivel seeds (arms without the H-Anim shoulder)
        self._seed_configuration = mink.Configuration(model)
        self._seed_limit = mink.ConfigurationLimit(model=model, gain=0.95, min_distance_from_limits=0.0)
        self._seed_tasks = {
            side: [
                _position_task(self.arms.elbow_body[side] or self.arms.shoulder_body[side], "body"),
                _position_task(self.arms.hand_site[side], "site"),
            ]
            for side in SIDES
        }
        self.reset()

    # -- set-up ---------------------------------------------------------------------------------

    def _make_limits(self, model: mujoco.MjModel) -> list[mink.Limit]:
        s = self.settings
        arm_geoms = [g for side in SIDES for g in self.arms.arm_geoms[side]]
        body_geoms = list(self.arms.body_geoms)
        limits: list[mink.Limit] = [
            mink.ConfigurationLimit(model=model, gain=0.95, min_distance_from_limits=0.0),
            mink.VelocityLimit(
                model=model,
                velocities={name: s.max_joint_speed_rad_s for name in self.arms.joint_names},
            ),
            mink.CollisionAvoidanceLimit(
                model=model,
                geom_pairs=[(arm_geoms, body_geoms)],
                gain=0.85,
                minimum_distance_from_collisions=s.collision_margin_m,
                collision_detection_distance=s.collision_detection_m,
            ),
        ]
        upper = [pair for side in SIDES for pair in self._upper_pairs[side]]
        if upper:
            assert s.upper_arm_margin_m is not None  # pairs are kept only then
            limits.append(
                _PairClearanceLimit(
                    model,
                    upper,
                    gain=0.85,
                    margin_m=s.upper_arm_margin_m,
                    detection_m=s.collision_detection_m,
                )
            )
        return limits

    def _arm_reach(self) -> dict[str, float]:
        """The largest shoulder-to-hand distance per arm [m] (the straight arm, for most models)."""
        model = self.arms.model
        return {
            side: arm_reach(
                model,
                model.jnt_qposadr[[model.joint(n).id for n in self.arms.side_joints[side]]],
                self._site_ids[side],
                self._shoulder_ids[side],
                base_qpos=np.zeros(model.nq),
            )
            for side in SIDES
        }

    def _seed_list(self, side: str) -> list[npt.NDArray[np.float64]]:
        """The map's seed poses, then random ones.

        The map gives them for the right arm; the left takes them mirrored; a map without any
        gives its ready pose.
        """
        names = self.arms.side_joints[side]
        lo, hi = self._dof_limits[side]
        right = self.arms.side_joints["right"]
        signs = self.avatar.mirror_signs
        seeds = []
        for pose in self.avatar.map.seeds_deg:
            values = dict.fromkeys(names, 0.0)
            for name, deg in pose.items():
                if side == "right":
                    values[name] = deg
                elif signs:  # the left arm takes the mirrored right pose
                    k = right.index(name)
                    values[names[k]] = signs[(name, names[k])] * deg
            seeds.append(np.clip(np.radians([values[n] for n in names]), lo, hi))
        if not seeds:  # a map without seed poses: its ready pose
            seeds.append(np.clip(self._posture_q[self.arms.side_dofs[side]], lo, hi))
        # A few fixed pseudo-random poses within the limits cover what the canonical ones miss
        # (seeded: the solver stays deterministic).
        rng = np.random.default_rng(1 if side == "right" else 2)
        seeds += [rng.uniform(lo, hi) for _ in range(_RANDOM_SEEDS)]
        return seeds

    def _has_hanim_shoulder(self, side: str) -> bool:
        """True when the arm starts with the H-Anim shoulder and elbow the closed-form seeds solve.

        Flexion about -x, abduct about -y, twisting about -z through the shoulder centre, then the
        elbow about -x at the elbow body, the upper arm hanging along -z at zero (the shipped avatar).
        """
        model, elbow = self.arms.model, self.arms.elbow_body[side]
        names = self.arms.side_joints[side]
        if elbow is None or len(names) < 4:
            return False
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        ids = [model.joint(n).id for n in names[:4]]
        shoulder = data.xpos[self._shoulder_ids[side]]
        elbow_pos = data.xpos[model.body(elbow).id]
        hanging = elbow_pos - shoulder
        return bool(
            np.allclose(data.xaxis[ids], _HANIM_ARM_AXES, atol=1e-9)
            and np.allclose(data.xanchor[ids[:3]], shoulder, atol=1e-9)
            and np.allclose(data.xanchor[ids[3]], elbow_pos, atol=1e-9)
            and np.allclose(hanging / np.linalg.norm(hanging), [0.0, 0.0, -1.0], atol=1e-9)
        )

    def _segment_lengths(self) -> dict[str, tuple[float, float]]:
        """(shoulder-elbow, elbow-hand site) lengths per side [m], at the joints' zero."""
        model = self.arms.model
        self.configuration.update(np.zeros(model.nq))
        data = self.configuration.data
        out = {}
        for side in SIDES:
            elbow_body = self.arms.elbow_body[side]
            if elbow_body is None:
                continue
            elbow = data.xpos[model.body(elbow_body).id]
            out[side] = (
                float(np.linalg.norm(elbow - data.xpos[self._shoulder_ids[side]])),
                float(np.linalg.norm(data.site_xpos[self._site_ids[side]] - elbow)),
            )
        return out

    def _analytic_seeds(self, side: str, target: npt.NDArray[np.float64]) -> list[npt.NDArray[np.float64]]:
        """Closed-form arm poses on the target (wrist straight), those within the joint limits.

        Only for an arm with the H-Anim shoulder (:meth:`_has_hanim_shoulder`); others re-seed from
        the map's seed poses and the random ones.
        """
        if not self._closed_form[side]:
            return []
        L1, L2 = self._lengths[side]
        lo, hi = self._dof_limits[side]
        seeds = []
        for flex, abd, twist, elbow in arm_seeds(
            target - self.shoulder_position(side), upper_arm_m=L1, forearm_m=L2, n_swivel=12
        ):
            seed = np.zeros(len(lo))
            seed[:4] = flex, abd, twist, elbow  # flexion, abduct, twisting, elbow flexion
            if np.all(seed >= lo) and np.all(seed <= hi):
                seeds.append(seed)
        return seeds

    def _swivel_seeds(self, side: str, target: npt.NDArray[np.float64]) -> list[npt.NDArray[np.float64]]:
        """Seeds for any arm with an elbow: per swivel angle, the arm posed on elbow and hand points.

        :func:`~retarget.ik.seeds.swivel_elbows` gives the elbow positions that put the hand on the
        target; a short IK with two position tasks (elbow body, hand site) from the ready pose, joint
        limits only, turns each into arm angles (no closed form: the shoulder axes are the model's).
        """
        if side not in self._lengths:
            return []
        L1, L2 = self._lengths[side]
        shoulder = self.shoulder_position(side)
        config = self._seed_configuration
        tasks = self._seed_tasks[side]
        start = self._posture_q  # the ready pose
        seeds = []
        for elbow in swivel_elbows(target - shoulder, upper_arm_m=L1, forearm_m=L2, n_swivel=_SWIVEL_SEEDS):
            tasks[0].set_target(mink.SE3.from_translation(shoulder + elbow))
            tasks[1].set_target(mink.SE3.from_translation(target))
            config.update(start)
            for _ in range(_SWIVEL_ITERATIONS):
                velocity = mink.solve_ik(
                    configuration=config,
                    tasks=tasks,
                    dt=self.settings.frame_dt_s,
                    solver=self.settings.solver,
                    damping=1e-3,
                    safety_break=False,
                    limits=[self._seed_limit],
                )
                config.integrate_inplace(velocity, self.settings.frame_dt_s)
            seeds.append(config.q[self.arms.side_dofs[side]].copy())
        return seeds

    # -- state ----------------------------------------------------------------------------------

    def reset(self, qpos: npt.ArrayLike | None = None) -> None:
        """Start again from ``qpos`` (a full-avatar qpos; default: the ``ready`` keyframe)."""
        q_full = self.avatar.keyframe("ready") if qpos is None else np.asarray(qpos, float)
        self._q_full = np.array(q_full, dtype=np.float64)
        self.configuration.update(self.arms.from_full(q_full))
        for state in self._sides.values():
            state.stuck_frames = 0
            state.lingering_frames = 0

    @property
    def q(self) -> npt.NDArray[np.float64]:
        """The current arm configuration (IK model qpos), a copy."""
        return self.configuration.q.copy()

    def body_clearance(self, side: str | None = None) -> float:
        """Smallest distance [m] between a forearm/hand geom and the body now (< 0: inside).

        Args:
            side: that arm's geoms only; ``None``: both arms'.
        """
        return self._min_distance(self._clearance_pairs if side is None else self._side_pairs[side])

    def _upper_arm_clearance(self, side: str) -> float:
        """Smallest distance [m] between this arm's upper arm and the body geoms it is kept out of."""
        return self._min_distance(self._upper_pairs[side])

    def _min_distance(self, pairs: list[tuple[int, int]]) -> float:
        """Smallest signed distance [m] of the geom pairs now, up to 1 m (inf without pairs)."""
        model, data, fromto = self.arms.model, self.configuration.data, self._fromto
        return min((mujoco.mj_geomDistance(model, data, a, b, 1.0, fromto) for a, b in pairs), default=np.inf)

    def hand_position(self, side: str) -> npt.NDArray[np.float64]:
        """Current world position [m] of a hand site."""
        return self.configuration.data.site_xpos[self._site_ids[side]].copy()

    def shoulder_position(self, side: str) -> npt.NDArray[np.float64]:
        """World position [m] of a shoulder joint centre (fixed: the torso does not move in IK)."""
        return self.configuration.data.xpos[self._shoulder_ids[side]].copy()

    # -- solving --------------------------------------------------------------------------------

    def clamp_to_reach(self, side: str, target: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], bool]:
        """The closest point to ``target`` within the arm's reach sphere; True if it moved."""
        target = np.asarray(target, dtype=np.float64)
        shoulder = self.shoulder_position(side)
        offset = target - shoulder
        dist = float(np.linalg.norm(offset))
        limit = self.reach_m[side] * self.settings.reach_margin
        if dist <= limit:
            return target.copy(), False
        return shoulder + offset * (limit / dist), True

    def _iterate(self, tasks: list[mink.Task], iterations: int) -> int:
        done = 0
        for _ in range(iterations):
            velocity = self._solve_qp(tasks)
            self._step(velocity)
            done += 1
            if self._all_within(tasks):
                break
        return done

    def _penetrating_sides(self) -> set[str]:
        """The arms with a forearm/hand geom, or an upper arm, overlapping the body now.

        MuJoCo's collision pass finds exactly the arm-body pairs (the contype/conaffinity and the
        explicit upper-arm pairs of :func:`~retarget.ik.model.build_arm_model`), so every contact
        has one arm geom; an upper arm's counts only when IK keeps it out (``upper_arm_margin_m``).
        """
        data = self.configuration.data
        mujoco.mj_collision(self.arms.model, data)
        if not data.ncon:  # the usual case: no contact, no arrays built
            return set()
        geoms = np.concatenate([data.contact.geom1[: data.ncon], data.contact.geom2[: data.ncon]])
        return {self._geom_side[g] for g in geoms.tolist() if g in self._geom_side}

    def _step(self, velocity: npt.NDArray[np.float64]) -> None:
        """Integrate one QP step; halve an arm's part of it until none of its geoms ends inside the body.

        The collision limit is linear and acts only on pairs already within its detection
        distance, so a long step can tunnel into the torso; this backtracking makes that impossible.
        Each arm backs off alone: an arm pressed against the body (a target behind the hip) does
        not hold the other one still.
        """
        dt = self.settings.frame_dt_s
        start = self.configuration.q.copy()
        self.configuration.integrate_inplace(velocity, dt)
        entering = self._penetrating_sides()
        if not entering:
            return
        self.backtracked_steps += 1
        scaled = velocity.copy()
        for fraction in (0.5, 0.25, 0.125, 0.0625, 0.0):
            for side in entering:
                dofs = self.arms.side_dofs[side]
                scaled[dofs] = fraction * velocity[dofs]
            self.configuration.update(start)
            self.configuration.integrate_inplace(scaled, dt)
            now = self._penetrating_sides()
            if not now:
                return
            entering |= now
        self.configuration.update(start)

    def _solve_qp(self, tasks: list[mink.Task]) -> npt.NDArray[np.float64]:
        """One mink QP step; when the limits conflict, drop the velocity limit, then collisions.

        The QP becomes infeasible when a geom already sits closer to the body than the margin
        and escaping needs more than the velocity limit allows in one step.
        """
        s = self.settings
        err: Exception | None = None
        for limits in self._limit_sets:
            try:
                return mink.solve_ik(
                    configuration=self.configuration,
                    tasks=tasks,
                    dt=s.frame_dt_s,
                    solver=s.solver,
                    damping=s.damping,
                    safety_break=False,
                    limits=limits,
                )
            except mink.NoSolutionFound as exc:
                err = exc
                self.relaxed_steps += 1
        raise IKError(f"the IK QP has no solution ({s.solver}) even with joint limits alone: {err}")

    def _all_within(self, tasks: list[mink.Task]) -> bool:
        data = self.configuration.data
        for side, task in self.hand_tasks.items():
            if task in tasks:
                target = task.transform_target_to_world
                assert target is not None
                if np.linalg.norm(data.site_xpos[self._site_ids[side]] - target.translation()) > (
                    self.settings.tolerance_m
                ):
                    return False
        return True

    def _error(self, side: str, target: npt.NDArray[np.float64]) -> float:
        return float(np.linalg.norm(self.hand_position(side) - target))

    def _reseed(self, side: str, target: npt.NDArray[np.float64], tasks: list[mink.Task]) -> int:
        """Try each seed for one arm; keep the configuration that ends closest to ``target``.

        Between ends equally close (within ``tolerance_m``), one that keeps the collision margin
        wins over one inside it. An end farther from the target never wins because it keeps the
        margin: with the target inside the body (a hand over the mouth) that swapped a stable
        contact for a distant pose every few frames, the arm jumping 0.5 rad back and forth.

        Once an end is within ``tolerance_m`` and clear of the margin no later seed can win (none
        is closer by more than the tolerance, none is clearer), so the remaining seeds are skipped:
        the same pose as trying them all.
        """
        dofs = self.arms.side_dofs[side]
        margin = self.settings.collision_margin_m
        tolerance = self.settings.tolerance_m
        start = self.configuration.q.copy()
        # (inside margin, error); only this arm's clearance counts: the other arm may rest against
        # the body (a hand on the chest) without keeping this one from re-seeding
        best = (self.body_clearance(side) < margin, self._error(side, target))
        best_q = start
        iterations = 0
        # The closed-form seeds (H-Anim shoulder) and the fixed ones first; an arm without the
        # closed form tries the swivel seeds (costlier) only when those leave it off the target.
        stages = [lambda: self._analytic_seeds(side, target) + self._sides[side].seeds]
        if not self._closed_form[side]:
            stages.append(lambda: self._swivel_seeds(side, target))
        for stage in stages:
            if best[1] <= self.settings.reseed_error_m and stage is not stages[0]:
                break
            for seed in stage():
                if not best[0] and best[1] <= tolerance:
                    break  # final: see above
                q = start.copy()
                q[dofs] = seed
                self.configuration.update(q)
                if self.body_clearance(side) < margin or self._upper_arm_clearance(side) < 0.0:
                    continue  # collision avoidance cannot pull an arm back out of the body
                iterations += self._iterate(tasks, self.settings.reseed_iterations)
                clearance = self.body_clearance(side)
                if clearance < 0.0 or self._upper_arm_clearance(side) < 0.0:
                    continue
                candidate = (clearance < margin, self._error(side, target))
                closer = candidate[1] < best[1] - tolerance
                as_close_but_clear = candidate[1] < best[1] + tolerance and candidate[0] < best[0]
                if closer or as_close_but_clear:
                    best, best_q = candidate, self.configuration.q.copy()
        self.configuration.update(best_q)
        return iterations

    def solve(
        self,
        targets: Mapping[str, npt.ArrayLike | None],
        *,
        max_iterations: int | None = None,
    ) -> IKResult:
        """Move the hands towards ``targets`` for one frame.

        Args:
            targets: per side ("right"/"left") a (3,) world position [m], or ``None`` to let that
                arm follow the posture task. Missing sides count as ``None``.
            max_iterations: override of ``settings.max_iterations`` for this call.

        Returns:
            The new pose and each hand's status and remaining error.
        """
        unknown = sorted(set(targets) - set(SIDES))
        if unknown:
            raise IKError(f"unknown hand side(s) {unknown}; expected {list(SIDES)}")
        requested: dict[str, npt.NDArray[np.float64] | None] = {}
        pursued: dict[str, npt.NDArray[np.float64]] = {}
        clamped: dict[str, bool] = {}
        tasks: list[mink.Task] = [self.posture_task]
        for side in SIDES:
            value = targets.get(side)
            if value is None:
                requested[side] = None
                continue
            target = np.asarray(value, dtype=np.float64)
            if target.shape != (3,) or not np.all(np.isfinite(target)):
                raise IKError(f"{side} hand target must be a finite (3,) position [m]; got {value!r}")
            requested[side] = target
            pursued[side], clamped[side] = self.clamp_to_reach(side, target)
            self.hand_tasks[side].set_target(mink.SE3.from_translation(pursued[side]))
            tasks.append(self.hand_tasks[side])
        iterations = self._iterate(tasks, max_iterations or self.settings.max_iterations)
        reseeded: set[str] = set()
        for side, target in pursued.items():
            state = self._sides[side]
            error = self._error(side, target)
            stuck = not clamped[side] and error > self.settings.reseed_error_m
            lingering = not clamped[side] and error > 2.0 * self.settings.tolerance_m
            state.stuck_frames = state.stuck_frames + 1 if stuck else 0
            state.lingering_frames = state.lingering_frames + 1 if lingering else 0
            if (
                state.stuck_frames > self.settings.reseed_after_frames
                or state.lingering_frames > self.settings.refine_after_frames
            ):
                state.lingering_frames = 0
                iterations += self._reseed(side, target, tasks)
                state.stuck_frames = 0
                after = self._error(side, target)
                if after < error - 1e-6:
                    reseeded.add(side)
                    logger.debug("re-seeded the %s arm: %.3f -> %.3f m", side, error, after)
        hands = {}
        for side in SIDES:
            position = self.hand_position(side)
            if side not in pursued:
                hands[side] = HandResult(HandStatus.FREE, 0.0, None, None, position)
                continue
            target = pursued[side]
            error = float(np.linalg.norm(position - target))
            if side in reseeded:
                status = HandStatus.RESEEDED
            elif error <= self.settings.tolerance_m:
                status = HandStatus.CLAMPED if clamped[side] else HandStatus.CONVERGED
            else:
                status = HandStatus.CLAMPED if clamped[side] else HandStatus.MOVING
            hands[side] = HandResult(status, error, target.copy(), requested[side], position)
        self._q_full = self.arms.to_full(self.configuration.q, self._q_full)
        return IKResult(qpos=self._q_full.copy(), hands=hands, iterations=iterations)
