"""The simulated avatar: Winter's masses, a free arm swings as a pendulum, contacts keep the arms out
of the body and on a desk, a lost arm relaxes, runs are deterministic, and --no-physics is the
kinematic avatar of before."""

from __future__ import annotations

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

from retarget import cli
from retarget.avatar import load_avatar
from retarget.avatar_builder import GRAVITY_M_S2, build_avatar_xml
from retarget.config import Feedforward, PhysicsConfig, RunConfig, SceneConfig
from retarget.exceptions import ConfigError, RetargetError
from retarget.ik import HandIK
from retarget.ik.model import ARM_DOFS
from retarget.physics import DESK_SIZE_M, PENETRATION_TOLERANCE_M, PhysicsStage, load_physics_model
from retarget.resources import avatar_model_dir, load_toml
from retarget.run import run

SIDES = ("right", "left")
PERIOD_TOLERANCE = 0.05  # the 5 % of the analytic pendulum period
MASS_TOLERANCE_KG = 1e-4  # the MJCF stores 6 significant digits
DESK_TOLERANCE_M = 0.005  # a hand resting on the desk: within 5 mm of its top
HOLD_SAG_M = 0.01  # an arm held out sags less than this with the feed-forward [m]
RULE_SAMPLING = 0.05  # the force-limit rule samples 4096 poses: new poses may need this much more
RANDOM_TARGETS_DEFAULT = 200  # the seeded share of the 10,000 in the default run
RANDOM_TARGETS_SLOW = 10_000
SLOW_CHUNKS = 4  # the slow sweep as four tests, so that `pytest -n` spreads it over the cores
FRAMES_PER_TARGET = 8  # 0.32 s at 25 fps: time for the arm to get there (8 rad/s: 2.6 rad)
#: Deepest a hand may go into the body on its way to a random pose (a hand hitting the body at up to
#: 8 rad/s, pushed out by the contact within a few 2 ms steps): measured 7.1 mm on the default 200,
#: 8.7-12.2 mm on the four slow chunks [m].
ON_THE_WAY_BOUND_M = 0.015
HAND_GEOMS = ("palm", "fingers", "thumb")
BODY_GEOMS = ("chest", "abdomen", "pelvis", "neck", "head", "lower_face")


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


@pytest.fixture(scope="module")
def design():
    return load_toml(avatar_model_dir() / "avatar.toml")


# ------------------------------------------------------------------------------ the model


def test_avatar_physics_xml_is_generated_from_avatar_toml():
    shipped = (avatar_model_dir() / "avatar_physics.xml").read_text()
    assert shipped == build_avatar_xml(physics=True), "run `python -m retarget.avatar_builder` to regenerate"


def test_the_simulated_body_has_the_kinematic_avatars_joints_and_gravity(avatar):
    model = load_physics_model(avatar)
    assert [model.joint(i).name for i in range(model.njnt)] == [j.name for j in avatar.joints]
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -GRAVITY_M_S2])
    actuated = {model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)}
    expected = {j.name for j in avatar.joints if j.bap is not None}
    assert actuated == expected, "one actuator per spine, neck, head and arm joint; none on the face"
    assert np.all(model.actuator_forcelimited) and np.all(model.actuator_forcerange[:, 1] > 0)
    assert np.all(model.dof_damping[model.jnt_dofadr[model.actuator_trnid[:, 0]]] > 0)
    assert np.all(model.dof_armature[model.jnt_dofadr[model.actuator_trnid[:, 0]]] > 0)


def test_segment_masses_are_winters_fractions_of_the_body_mass(avatar, design):
    model = load_physics_model(avatar)
    body_kg = design["body"]["mass_kg"]
    f = design["dynamics"]["mass_fraction"]
    expected = {
        "r_upperarm": f["upper_arm"],
        "l_forearm": f["forearm"],
        "r_hand": f["hand"],
        "l3": f["abdomen"],
        "sacrum": f["pelvis"],
        "t6": f["thorax"] - 2 * f["clavicle"],
        "skull": f["head_and_neck"] * (1 - f["neck_share"]),
        "c4": f["head_and_neck"] * f["neck_share"],
    }
    for body, fraction in expected.items():
        assert model.body_mass[model.body(body).id] == pytest.approx(
            fraction * body_kg, abs=MASS_TOLERANCE_KG
        )
    # head, arms and trunk: Winter's HAT, 67.8 % of body mass (the face rig carries token grams)
    assert model.body_mass.sum() == pytest.approx(0.678 * body_kg, abs=0.05)


def test_force_limits_hold_any_pose_while_its_part_accelerates_at_the_peak(avatar, design):
    """The rule in avatar.toml, checked on poses the builder did not sample (another seed): the
    rule's maximum is sampled, so a new pose may need a little more (measured: 2.2 % more)."""
    model = load_physics_model(avatar)
    data = mujoco.MjData(model)
    model.dof_armature[:] = 0.0
    alpha = design["dynamics"]["actuation"]["peak_acceleration_rad_s2"]
    joints = model.actuator_trnid[:, 0]
    dofs, qadr = model.jnt_dofadr[joints], model.jnt_qposadr[joints]
    prefix = [model.joint(j).name.split("_")[0] for j in joints]
    part = [
        "r" if p == "r" else "l" if p == "l" else "neck" if p in ("vc4", "skullbase") else "spine"
        for p in prefix
    ]
    full = np.zeros((model.nv, model.nv))
    rng = np.random.default_rng(99)
    worst = 0.0
    for _ in range(300):
        data.qpos[:] = 0.0
        data.qpos[qadr] = rng.uniform(model.jnt_range[joints, 0], model.jnt_range[joints, 1])
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        for k, dof in enumerate(dofs):
            same = dofs[[i for i in range(len(dofs)) if part[i] == part[k]]]
            need = abs(data.qfrc_bias[dof]) + alpha * np.abs(full[dof, same]).sum()
            worst = max(worst, need / model.actuator_forcerange[k, 1])
    assert 0.5 < worst <= 1.0 + RULE_SAMPLING, f"the largest need is {worst:.3f} of its limit"


# ------------------------------------------------------------------------------ a free pendulum


def _analytic_period(design, height_m: float, *, pivot: str, damping: float) -> float:
    """Period [s] of the straight arm about the shoulder, or forearm and hand about the elbow, as a
    damped physical pendulum from Winter's segment tables (small swings)."""
    H = height_m
    body = design["body"]
    mass = body["mass_kg"] * (H / body["height_m"]) ** 2
    p, dyn = design["proportions"], design["dynamics"]
    palm = 0.47 * p["hand"] * H  # Winter's hand segment: wrist to knuckle II, the avatar's palm
    segments = {  # length [m], distance of the proximal end below the pivot [m]
        "upper_arm": (p["upper_arm"] * H, 0.0),
        "forearm": (p["forearm"] * H, p["upper_arm"] * H),
        "hand": (palm, (p["upper_arm"] + p["forearm"]) * H),
    }
    if pivot == "elbow":
        segments = {
            k: (length, top - p["upper_arm"] * H) for k, (length, top) in segments.items() if k != "upper_arm"
        }
    inertia = moment = 0.0
    for name, (length, top) in segments.items():
        m = mass * dyn["mass_fraction"][name]
        d = top + dyn["com_fraction"][name] * length
        inertia += m * ((dyn["gyration_fraction"][name] * length) ** 2 + d * d)
        moment += m * d
    omega0 = math.sqrt(moment * GRAVITY_M_S2 / inertia)
    zeta = damping / (2.0 * math.sqrt(inertia * moment * GRAVITY_M_S2))
    return 2.0 * math.pi / (omega0 * math.sqrt(1.0 - zeta * zeta))


def _swing_period(model: mujoco.MjModel, joint: str, start_rad: float, rest_rad: float) -> tuple[float, int]:
    """Release ``joint`` at ``start_rad`` and time its swings about ``rest_rad`` (upward crossings)."""
    data = mujoco.MjData(model)
    adr = model.joint(joint).qposadr[0]
    data.qpos[adr] = start_rad
    crossings = []
    previous = start_rad - rest_rad
    for _ in range(int(6.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        now = data.qpos[adr] - rest_rad
        if previous < 0.0 <= now:
            crossings.append(data.time - model.opt.timestep * now / (now - previous))
        previous = now
    return float(np.mean(np.diff(crossings))), len(crossings)


@pytest.mark.parametrize("pivot", ["shoulder", "elbow"])
def test_a_released_arm_swings_as_a_physical_pendulum(avatar, design, pivot):
    """No actuators, every joint but one welded: the shoulder (the straight arm hanging) or the elbow
    (the upper arm fixed level behind, the forearm hanging) swings with the period of a damped physical
    pendulum of Winter's segments (measured: shoulder 1.320 s against 1.318 s analytic, elbow
    0.827 s against 0.824 s)."""
    joint = f"r_{pivot}_flexion" if pivot == "shoulder" else "r_elbow_flexion"
    spec = mujoco.MjSpec.from_string(build_avatar_xml(physics=True))
    for item in list(spec.actuators) + list(spec.keys):
        spec.delete(item)
    for other in list(spec.joints):
        if other.name != joint:
            spec.delete(other)
    rest = 0.0
    if pivot == "elbow":  # the upper arm fixed level, pointing back: the forearm hangs at 90 deg flexion
        spec.body("r_upperarm").quat = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
        rest = math.pi / 2
    model = spec.compile()
    damping = float(model.dof_damping[model.joint(joint).dofadr[0]])
    measured, swings = _swing_period(model, joint, rest + math.radians(5.0), rest)
    analytic = _analytic_period(design, avatar.height_m, pivot=pivot, damping=damping)
    print(f"{pivot}: measured {measured:.4f} s, analytic {analytic:.4f} s, {swings} swings")
    assert swings >= 3
    assert measured == pytest.approx(analytic, rel=PERIOD_TOLERANCE), (measured, analytic)


# ------------------------------------------------------------------------------ contacts


def _hand_body_pairs(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """The (hand geom, body geom) id pairs: each hand geom with the torso, neck and head."""
    return [
        (model.geom(f"{s}_{h}").id, model.geom(b).id)
        for s in ("r", "l")
        for h in HAND_GEOMS
        for b in BODY_GEOMS
    ]


def _hand_body_distance(model: mujoco.MjModel, data: mujoco.MjData, pairs: list[tuple[int, int]]) -> float:
    """Smallest signed distance [m] of a hand geom from the torso, neck or head (< 0: inside)."""
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(model, data, hand, body, 0.05, fromto) for hand, body in pairs)


def _random_targets(avatar, n: int, seed: int | list[int]) -> dict[str, float]:
    """Send both arms to ``n`` random in-limit poses, every other one chosen to put a hand inside
    the body, each held for :data:`FRAMES_PER_TARGET` frames.

    Returns the worst hand distance from the body [m] where the simulated hand ends up for each
    pose (the last frame it is held) and of the poses themselves, the deepest contact on the way
    (``any_frame``: the stage's own per-substep measure, >= 0 [m]), and how many poses put a hand
    inside the body.
    """
    stage = PhysicsStage(avatar, fps=25.0)
    model = stage.model
    joints = [avatar.joint(f"{p}_{dof}") for p in ("r", "l") for dof in ARM_DOFS]
    index = np.array([j.qpos_index for j in joints])
    lo, hi = np.array([j.range[0] for j in joints]), np.array([j.range[1] for j in joints])
    ready = avatar.keyframe("ready")
    stage.step(ready)
    reference = mujoco.MjData(model)
    shown = mujoco.MjData(model)
    pairs = _hand_body_pairs(model)
    rng = np.random.default_rng(seed)
    worst = {"end": np.inf, "any_frame": 0.0, "reference": np.inf, "inside": 0}
    for k in range(n):
        while True:
            q = ready.copy()
            q[index] = rng.uniform(lo, hi)
            reference.qpos[:] = q
            mujoco.mj_kinematics(model, reference)
            ref_distance = _hand_body_distance(model, reference, pairs)
            if k % 2 == 0 or ref_distance < 0.0:
                break
        worst["inside"] += ref_distance < 0.0
        worst["reference"] = min(worst["reference"], ref_distance)
        for _ in range(FRAMES_PER_TARGET):
            frame = stage.step(q)
            worst["any_frame"] = max(worst["any_frame"], frame.penetration_m)
        shown.qpos[:] = frame.qpos
        mujoco.mj_kinematics(model, shown)
        worst["end"] = min(worst["end"], _hand_body_distance(model, shown, pairs))
    return worst


def _check_random_targets(avatar, n: int, seed: int | list[int]) -> None:
    worst = _random_targets(avatar, n, seed)
    assert worst["inside"] > 0.4 * n, f"only {worst['inside']} of {n} poses put a hand inside the body"
    assert worst["reference"] < -0.05, "the poses should reach deep into the body"
    assert worst["end"] >= -PENETRATION_TOLERANCE_M, (
        f"a hand ended {-worst['end'] * 1e3:.1f} mm inside the body"
    )
    assert worst["any_frame"] <= ON_THE_WAY_BOUND_M, (
        f"a hand went {worst['any_frame'] * 1e3:.1f} mm in on its way"
    )


def test_random_targets_leave_no_hand_inside_the_body(avatar):
    """A seeded share of the 10,000 below. Measured on those 10,000 (half of them through the body;
    2026-12-22, the four seeded chunks): every hand ended at most 4.1 mm inside the body (the 200
    here: 1.0 mm outside); on their way, hands that hit the body went up to 12.2 mm in (7.1 mm here)
    before the contact pushed them out (at a 4 ms timestep one of 2,000 ended 7.8 mm inside)."""
    _check_random_targets(avatar, RANDOM_TARGETS_DEFAULT, seed=7)


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(SLOW_CHUNKS))
def test_ten_thousand_random_targets_leave_no_hand_inside_the_body(avatar, chunk):
    """The 10,000 poses in :data:`SLOW_CHUNKS` seeded runs (parallel test workers share them)."""
    _check_random_targets(avatar, RANDOM_TARGETS_SLOW // SLOW_CHUNKS, seed=[0, chunk])


def _desk_distance(model: mujoco.MjModel, data: mujoco.MjData, side: str) -> float:
    fromto = np.zeros(6)
    desk = model.geom("desk").id
    return min(
        mujoco.mj_geomDistance(model, data, model.geom(f"{side[0]}_{h}").id, desk, 0.5, fromto)
        for h in HAND_GEOMS
    )


def _desk_run(avatar, scene: SceneConfig) -> dict[str, list[float]]:
    """The left hand's target goes down through the desk, stays 8 cm under its top for 1.5 s, and
    comes back up; IK (which does not know the desk) gives the reference."""
    stage = PhysicsStage(avatar, fps=25.0, scene=scene)
    ik = HandIK(avatar)
    model = stage.model
    desk_model = load_physics_model(avatar, SceneConfig(desk=True))  # to measure against the desk
    shown = mujoco.MjData(desk_model)
    above = np.array([0.2, -(scene.desk_distance_m + 0.15), scene.desk_height_m + 0.12])
    below = above - [0.0, 0.0, 0.20]
    path = [above] * 25 + [above + (below - above) * k / 25 for k in range(25)] + [below] * 38
    path += [below + (above - below) * k / 25 for k in range(25)] + [above] * 25
    out: dict[str, list[float]] = {"desk": [], "target": [], "reference_desk": []}
    reference = mujoco.MjData(desk_model)
    for target in path:
        q = ik.solve({"left": target}).qpos
        shown.qpos[:] = stage.step(q, drive={"right": True, "left": True}).qpos
        mujoco.mj_kinematics(desk_model, shown)
        reference.qpos[:] = q
        mujoco.mj_kinematics(desk_model, reference)
        out["desk"].append(_desk_distance(desk_model, shown, "left"))
        out["reference_desk"].append(_desk_distance(desk_model, reference, "left"))
        out["target"].append(float(np.linalg.norm(shown.site_xpos[model.site("l_hand_centre").id] - target)))
    return out


def test_a_target_under_the_desk_leaves_the_hand_on_it_and_the_hand_moves_on(avatar):
    scene = SceneConfig(desk=True)
    run_ = _desk_run(avatar, scene)
    held = slice(60, 88)  # the target 8 cm under the desk's top, the hand settled
    assert max(run_["reference_desk"][held]) < -0.03, "the IK reference goes through the desk"
    resting = np.array(run_["desk"][held])
    assert np.all(np.abs(resting) <= DESK_TOLERANCE_M), resting
    assert min(run_["desk"]) >= -DESK_TOLERANCE_M, "the hand never goes through the desk"
    assert np.median(run_["target"][-10:]) < 0.02, "back above the desk the hand reaches the target again"
    without = _desk_run(avatar, SceneConfig(desk=False))  # the same motion with no desk: through
    assert max(without["desk"][held]) < -0.03


# ------------------------------------------------------------------------------ the controller


def _arms_out(avatar) -> np.ndarray:
    q = avatar.keyframe("ready")
    for side, sign in (("r", -1.0), ("l", 1.0)):
        q[avatar.joint(f"{side}_shoulder_abduct").qpos_index] = sign * math.radians(90.0)
        q[avatar.joint(f"{side}_elbow_flexion").qpos_index] = 0.0
    return q


def _hand_sag(avatar, config: PhysicsConfig, pose: np.ndarray, frames: int = 50) -> float:
    stage = PhysicsStage(avatar, fps=25.0, config=config)
    for _ in range(frames):
        frame = stage.step(pose)
    shown, held = avatar.new_data(frame.qpos), avatar.new_data(pose)
    return float(
        held.site_xpos[avatar.model.site("r_hand_centre").id][2]
        - shown.site_xpos[avatar.model.site("r_hand_centre").id][2]
    )


def test_the_feedforward_holds_the_arms_out_against_gravity(avatar):
    pose = _arms_out(avatar)
    assert abs(_hand_sag(avatar, PhysicsConfig(), pose)) < HOLD_SAG_M
    sag = _hand_sag(avatar, PhysicsConfig(feedforward=Feedforward.NONE), pose)
    assert sag > 3 * HOLD_SAG_M, f"PD alone should sag (tau_g / kp); sagged {sag * 100:.1f} cm"


def test_a_lost_arm_relaxes_under_gravity_and_comes_back(avatar):
    pose = _arms_out(avatar)
    stage = PhysicsStage(avatar, fps=25.0)
    for _ in range(10):
        stage.step(pose)
    frames = [stage.step(pose, drive={"right": False, "left": True}) for _ in range(75)]
    flexion, abduct = (avatar.joint(f"r_shoulder_{d}").qpos_index for d in ("flexion", "abduct"))
    hanging = frames[-1].qpos
    assert frames[-1].drive["right"] == 0.0 and frames[-1].drive["left"] == 1.0
    assert abs(math.degrees(hanging[abduct])) < 5.0 and abs(math.degrees(hanging[flexion])) < 5.0
    # it fell as a damped arm: no overshoot past hanging by more than a few degrees
    assert min(math.degrees(-f.qpos[abduct]) for f in frames) > -5.0
    assert np.abs(frames[-1].qpos - pose)[avatar.joint("l_shoulder_abduct").qpos_index] < math.radians(1.0)
    for _ in range(50):
        back = stage.step(pose, drive={"right": True, "left": True})
    assert abs(back.qpos[abduct] - pose[abduct]) < math.radians(1.0)


def test_the_simulation_is_deterministic(avatar):
    rng = np.random.default_rng(3)
    ready = avatar.keyframe("ready")
    index = [avatar.joint(f"{p}_{d}").qpos_index for p in ("r", "l") for d in ARM_DOFS]
    poses = [ready.copy() for _ in range(40)]
    for k, q in enumerate(poses):
        q[index] += 0.5 * np.sin(0.2 * k + rng.uniform(0, 1, len(index)))
    runs = []
    for _ in range(2):
        stage = PhysicsStage(avatar, fps=25.0)
        runs.append(np.array([stage.step(q).qpos for q in poses]))
    assert np.array_equal(runs[0], runs[1])


def test_bad_references_and_settings_raise_clear_errors(avatar):
    stage = PhysicsStage(avatar, fps=25.0)
    with pytest.raises(RetargetError, match=r"finite \(47,\) qpos"):
        stage.step(np.zeros(3))
    with pytest.raises(RetargetError, match="positive frame rate"):
        PhysicsStage(avatar, fps=0.0)
    with pytest.raises(ConfigError, match="bandwidth_hz"):
        PhysicsConfig(bandwidth_hz=0.0)
    with pytest.raises(ConfigError, match="desk_height_m"):
        SceneConfig(desk_height_m=3.0)


def test_physics_and_scene_load_from_toml_with_clear_errors(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(
        '[physics]\nenabled = false\nfeedforward = "gravity"\nbandwidth_hz = 3\n'
        "[scene]\ndesk = true\ndesk_height_m = 0.95\n"
    )
    config = RunConfig.from_toml(path)
    assert config.physics == PhysicsConfig(enabled=False, feedforward=Feedforward.GRAVITY, bandwidth_hz=3.0)
    assert config.scene == SceneConfig(desk=True, desk_height_m=0.95)
    path.write_text('[physics]\nfeedforward = "magic"\n')
    with pytest.raises(ConfigError, match=r"feedforward must be one of \['bias', 'inverse_dynamics'"):
        RunConfig.from_toml(path)
    path.write_text("[scene]\ndesk = 1\n")
    with pytest.raises(ConfigError, match=r"\[scene\] desk must be true or false; got 1"):
        RunConfig.from_toml(path)
    path.write_text("[physics]\nenabled = 1.0\n")
    with pytest.raises(ConfigError, match="enabled must be true or false"):
        RunConfig.from_toml(path)


def test_the_desk_sits_where_the_scene_says(avatar):
    scene = SceneConfig(desk=True, desk_height_m=0.9, desk_distance_m=0.3)
    model = load_physics_model(avatar, scene)
    desk = model.geom("desk")
    top = desk.pos[2] + desk.size[2]
    near = desk.pos[1] + desk.size[1]
    assert top == pytest.approx(0.9) and near == pytest.approx(-0.3)
    assert desk.size[0] * 2 == pytest.approx(DESK_SIZE_M[0])
    assert mujoco.mj_name2id(load_physics_model(avatar), mujoco.mjtObj.mjOBJ_GEOM, "desk") < 0


# ------------------------------------------------------------------------------ retarget run


@pytest.fixture(scope="module")
def soup_runs(tmp_path_factory, shared_data):
    """SOUP.mp4 (41 frames): twice with the physics, once without."""
    folder = tmp_path_factory.mktemp("soup")
    clip = shared_data / "video/SOUP.mp4"
    off = RunConfig(physics=dataclasses.replace(PhysicsConfig(), enabled=False))
    return {
        "first": run(clip, folder / "first", render=False, keep_frames=True),
        "again": run(clip, folder / "again", render=False, keep_frames=True),
        "kinematic": run(clip, folder / "kinematic", config=off, render=False, keep_frames=True),
    }


def test_the_same_clip_gives_the_same_bap_twice(soup_runs):
    first, again = (soup_runs[k].out_dir / "animation.bap" for k in ("first", "again"))
    assert first.read_bytes() == again.read_bytes()


def test_without_physics_the_kinematic_reference_is_written_as_it_is(soup_runs, avatar, tmp_path):
    """--no-physics writes exactly the poses the simulation follows: the physics stage changes
    nothing upstream (IK, behaviours), and off it is not in the path at all."""
    from retarget.fba import write_bap
    from retarget.fba.conversion import poses_to_animations

    simulated, kinematic = soup_runs["first"], soup_runs["kinematic"]
    assert kinematic.reference_poses is None
    assert np.array_equal(simulated.reference_poses, kinematic.poses)
    assert not np.array_equal(simulated.poses, kinematic.poses)
    bap, _ = poses_to_animations(avatar, simulated.reference_poses, fps=simulated.fps, name="animation")
    write_bap(bap, tmp_path / "reference.bap", version="3.2")
    assert (tmp_path / "reference.bap").read_bytes() == (kinematic.out_dir / "animation.bap").read_bytes()


def test_summary_has_the_physics_block(soup_runs):
    block = json.loads((soup_runs["first"].out_dir / "summary.json").read_text())["physics"]
    assert block["enabled"] and block["frames"] == soup_runs["first"].frames
    assert block["substeps_per_frame"] * block["timestep_ms"] == pytest.approx(1e3 / 29.97)
    for key in ("ms_per_frame", "hand_error_cm", "penetration_mm", "force_saturation", "hand_jerk_m_s3"):
        assert key in block
    assert block["penetration_mm"]["max"] <= PENETRATION_TOLERANCE_M * 1e3
    assert block["force_saturation"]["max_force_over_limit"] <= 1.0 + 1e-9
    # the IK keeps the upper arms out of the chest too (before, SOUP's crossed it on 15 frames, 37 mm deep)
    assert block["penetration_mm"]["reference_frames_interpenetrating"] == 0
    off = json.loads((soup_runs["kinematic"].out_dir / "summary.json").read_text())
    assert off["physics"] == {"enabled": False} and "physics" not in off["stages"]


def test_cli_no_physics_and_play_physics(tmp_path, shared_data, capsys):
    assert (
        cli.main(
            [
                "run",
                str(shared_data / "video/SOUP.mp4"),
                "--out",
                str(tmp_path / "run"),
                "--no-render",
                "--no-physics",
                "--max-frames",
                "5",
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "run/summary.json").read_text())["physics"] == {"enabled": False}
    from retarget.behaviours.gestures import builtin_gestures
    from retarget.playback import play

    bap = builtin_gestures()["nod_yes"][0]
    kinematic = play([bap], out=tmp_path / "k.mp4")
    simulated = play([bap], out=tmp_path / "s.mp4", physics=True)
    assert kinematic.physics is None and simulated.physics["frames"] == simulated.frames
    assert cli.main(["play", str(bap), "--out", str(tmp_path / "p.mp4"), "--physics"]) == 0
    assert (tmp_path / "p.mp4").stat().st_size > 0


def test_the_videos_show_the_desk(tmp_path, shared_data):
    """With a desk the run renders the simulated scene: the desk is in the avatar video's frames."""
    import cv2

    config = RunConfig(scene=SceneConfig(desk=True, desk_distance_m=0.15))
    run(
        shared_data / "video/SOUP.mp4",
        tmp_path / "desk",
        config=config,
        max_frames=12,
        avatar_size=(320, 240),
    )
    plain = run(shared_data / "video/SOUP.mp4", tmp_path / "plain", max_frames=12, avatar_size=(320, 240))
    frames = []
    for folder in ("desk", "plain"):
        capture = cv2.VideoCapture(str(tmp_path / folder / "avatar.mp4"))
        ok, frame = capture.read()
        capture.release()
        assert ok
        frames.append(frame.astype(float))
    desk = np.array(load_toml(avatar_model_dir() / "avatar.toml")["looks"]["desk"][:3])[::-1] * 255  # BGR
    near_desk = [int(np.sum(np.linalg.norm(f - desk, axis=2) < 25)) for f in frames]
    assert near_desk[0] > 20 * max(near_desk[1], 1), near_desk  # desk-coloured pixels only with the desk
    assert plain.summary["physics"]["desk"] is False


def test_a_gesture_drives_an_untracked_arm(avatar):
    """A gesture on an arm the tracker does not see keeps that arm driven (not released)."""
    from retarget.behaviours import load_gesture
    from retarget.pipeline import PoseFrame
    from retarget.run import BehaviourLayers

    layers = BehaviourLayers(avatar, gestures=[(load_gesture("greeting", avatar=avatar), 1.0)])

    def frame(t: float) -> PoseFrame:
        return PoseFrame(0, t, avatar.keyframe("ready"), {"right": None, "left": None}, {}, 0.0, 0.0)

    assert layers.arm_drive(frame(0.5)) == {"right": False, "left": False}
    during = layers.arm_drive(frame(1.5))
    assert during["right"], during  # the greeting raises the right arm
