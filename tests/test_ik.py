"""IK on the avatar's arms: limits, reachability, collisions, re-seeding, result statuses."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from ik_helpers import upper_arm_distance

from retarget.avatar import HAND_POINT_SITES, load_avatar
from retarget.exceptions import IKError
from retarget.ik import HandIK, HandStatus, IKSettings
from retarget.ik.model import ARM_GEOMS, BODY_GEOMS
from retarget.ik.seeds import arm_seeds

N_RANDOM_TARGETS_DEFAULT = 1_000  # a seeded share for the quick loop (make test-fast)
N_RANDOM_TARGETS_SLOW = 10_000
SLOW_CHUNKS = 4  # the slow sweep as four tests, so that `pytest -n` spreads it over the cores
N_FK_TARGETS = 300
FK_TOLERANCE_M = 2e-3
LIMIT_SLACK = 1e-6  # [rad]: the QP solver's feasibility tolerance (observed 7e-8)
FRAMES_PER_TARGET = 40
RESEED_SUCCESS = 0.9  # fraction of warm-start local minima escaped within a few frames
SIDES = ("right", "left")


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


@pytest.fixture()
def ik(avatar):
    return HandIK(avatar)


def _arm_body_distance(ik: HandIK, data: mujoco.MjData) -> float:
    """Smallest distance [m] between any forearm/hand geom and the body (negative = penetration)."""
    model = ik.arms.model
    arm = [model.geom(f"{p}_{g}").id for p in ("r", "l") for g in ARM_GEOMS]
    body = [model.geom(g).id for g in BODY_GEOMS]
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(model, data, a, b, 0.5, fromto) for a in arm for b in body)


def _random_fk_targets(ik: HandIK, rng: np.random.Generator, n: int):
    """Hand positions of random in-limit arm poses that keep 2 cm off the body (the upper arms 1 cm)
    and lie inside the reach the solver pursues (it clamps the last 0.5 % of straight-arm reach)."""
    model = ik.arms.model
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    out = []
    while len(out) < n:
        data.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        if _arm_body_distance(ik, data) < 0.02 or upper_arm_distance(ik, data) < 0.01:
            continue
        targets = {s: data.site_xpos[model.site(HAND_POINT_SITES[s]).id].copy() for s in SIDES}
        if all(
            np.linalg.norm(targets[s] - ik.shoulder_position(s)) < ik.settings.reach_margin * ik.reach_m[s]
            for s in SIDES
        ):
            out.append(targets)
    return out


def test_joint_limits_hold_and_no_penetration_over_random_targets(ik):
    """Reachable, unreachable and inside-the-body targets: limits and the body are respected."""
    _check_random_targets(ik, N_RANDOM_TARGETS_DEFAULT, seed=7)


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(SLOW_CHUNKS))
def test_joint_limits_hold_and_no_penetration_over_ten_thousand_random_targets(ik, chunk):
    """The 10,000 targets in :data:`SLOW_CHUNKS` seeded runs (parallel test workers share them)."""
    _check_random_targets(ik, N_RANDOM_TARGETS_SLOW // SLOW_CHUNKS, seed=[2024, chunk])


def _check_random_targets(ik: HandIK, n: int, seed: int | list[int]) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = ik.arms.model.jnt_range[:, 0], ik.arms.model.jnt_range[:, 1]
    worst_violation = 0.0
    worst_distance = worst_upper = np.inf
    statuses = set()
    for k in range(n):
        if k % 3 == 0:  # anywhere around the body, often out of reach or inside the torso
            targets = {s: ik.shoulder_position(s) + rng.uniform(-1.0, 1.0, 3) for s in SIDES}
        else:  # near the previous hand position, as in tracking
            targets = {s: ik.hand_position(s) + rng.normal(0, 0.08, 3) for s in SIDES}
        result = ik.solve(targets)
        statuses.update(h.status for h in result.hands.values())
        q = ik.q
        worst_violation = max(worst_violation, float(np.max(lo - q)), float(np.max(q - hi)))
        worst_distance = min(worst_distance, _arm_body_distance(ik, ik.configuration.data))
        worst_upper = min(worst_upper, upper_arm_distance(ik, ik.configuration.data))
        full = result.qpos
        assert np.array_equal(full[ik.arms.full_qpos_index], q)
    assert worst_violation <= LIMIT_SLACK, f"joint limit exceeded by {worst_violation:.3e} rad"
    assert worst_distance >= 0.0, f"a hand or forearm entered the body by {-worst_distance * 1e3:.1f} mm"
    assert worst_upper >= 0.0, f"an upper arm entered the body by {-worst_upper * 1e3:.1f} mm"
    assert HandStatus.CLAMPED in statuses and HandStatus.CONVERGED in statuses


def test_targets_from_forward_kinematics_are_reached(ik):
    rng = np.random.default_rng(11)
    worst = 0.0
    for targets in _random_fk_targets(ik, rng, N_FK_TARGETS):
        for _ in range(FRAMES_PER_TARGET):
            result = ik.solve(targets)
            error = max(np.linalg.norm(result.hands[s].position - targets[s]) for s in SIDES)
            if error < FK_TOLERANCE_M:
                break
        worst = max(worst, error)
    assert worst < FK_TOLERANCE_M, f"worst remaining error {worst * 1e3:.2f} mm"


def test_an_arm_reaching_across_the_body_stops_its_upper_arm_at_the_chest(avatar):
    """SOUP's case: the left hand's target beside the right shoulder, in front of the chest. Without
    the upper-arm limit the upper arm goes into the chest (the physics then stops it there, far from
    the reference); with it, it stays out and the hand still gets close."""
    results = {}
    for margin in (None, IKSettings().upper_arm_margin_m):
        ik = HandIK(avatar, settings=dataclasses.replace(IKSettings(), upper_arm_margin_m=margin))
        target = ik.shoulder_position("right") + np.array([0.0, -0.16, -0.05])
        for _ in range(40):
            result = ik.solve({"left": target})
        results[margin] = (upper_arm_distance(ik, ik.configuration.data), result.hands["left"].error_m)
    (free_depth, _), (kept, error) = results[None], results[IKSettings().upper_arm_margin_m]
    assert free_depth < -0.01, f"the target should pull a free upper arm into the chest ({free_depth:.4f} m)"
    assert kept >= 0.0, f"the upper arm entered the chest by {-kept * 1e3:.1f} mm"
    assert error < 0.10


def test_unreachable_target_ends_at_the_closest_reachable_point_with_the_arm_extended(ik, avatar):
    shoulder = ik.shoulder_position("right")
    direction = np.array([-0.5, -0.8, 0.3])
    direction /= np.linalg.norm(direction)
    target = shoulder + 3.0 * direction  # 3 m away: far out of reach
    for _ in range(30):
        result = ik.solve({"right": target})
    hand = result.hands["right"]
    assert hand.status is HandStatus.CLAMPED
    reach = ik.settings.reach_margin * ik.reach_m["right"]
    np.testing.assert_allclose(hand.target, shoulder + reach * direction, atol=1e-9)
    assert np.linalg.norm(hand.position - hand.target) < 5e-3
    elbow = avatar.joint("r_elbow_flexion")
    assert result.qpos[elbow.qpos_index] < np.radians(15.0), "the arm should be nearly straight"
    np.testing.assert_array_equal(hand.requested, target)


def test_reseed_escapes_warm_start_local_minima(avatar):
    """Jump each hand between random poses: without re-seeding some targets stay > 1 cm off for
    many frames (local minima of the warm start); with it, none stays off past a few frames."""
    no_reseed = dataclasses.replace(IKSettings(), reseed_after_frames=10**6, refine_after_frames=10**6)
    plain = HandIK(avatar, settings=no_reseed)
    rng = np.random.default_rng(3)
    stuck_cases = []
    pairs = _random_fk_targets(plain, rng, 160)
    for start, goal in zip(pairs[::2], pairs[1::2], strict=True):
        plain.reset()
        for _ in range(40):
            plain.solve(start)
        start_q = plain.q
        for _ in range(30):
            result = plain.solve(goal)
        if max(result.hands[s].error_m for s in SIDES) > 0.01:
            stuck_cases.append((start_q, goal))
    assert stuck_cases, "no local minimum found: the demonstration needs harder cases"
    ik = HandIK(avatar)
    frames_allowed = ik.settings.reseed_after_frames + 2
    escaped = 0
    for start_q, goal in stuck_cases:
        ik.configuration.update(start_q)
        reseeded = False
        for _ in range(frames_allowed):
            result = ik.solve(goal)
            reseeded |= any(h.status is HandStatus.RESEEDED for h in result.hands.values())
        if max(result.hands[s].error_m for s in SIDES) < 0.01:
            assert reseeded, "escaped without re-seeding: not a local minimum after all"
            escaped += 1
    # Measured: 21 of 22; the one left needs a bent wrist close to the body that no seed finds.
    assert escaped >= RESEED_SUCCESS * len(stuck_cases), f"{escaped} of {len(stuck_cases)} escaped"


def test_target_inside_the_head_gives_a_still_arm(ik):
    """A hand over the mouth puts the target inside the head: the hand stops at the face, and the
    arm holds still (re-seeding used to swap that contact for a farther pose outside the collision
    margin every 4 frames, the arm jumping 0.48 rad back and forth)."""
    target = {"right": np.array([-0.01, -0.09, 1.59])}  # the face centre, inside the head
    poses = []
    for _ in range(60):
        result = ik.solve(target)
        poses.append(ik.q.copy())
    steps = np.abs(np.diff(np.array(poses[20:]), axis=0)).max(axis=1)
    assert steps.max() < 0.02, f"the arm still moves {steps.max():.3f} rad a frame"
    assert result.hands["right"].error_m < 0.03


def test_free_hand_follows_posture_and_reports_free(ik):
    result = ik.solve({"right": ik.shoulder_position("right") + np.array([0.05, -0.35, -0.25])})
    assert result.hands["left"].status is HandStatus.FREE
    assert result.hands["left"].target is None


def test_each_iteration_reduces_the_error(ik):
    target = ik.shoulder_position("left") + np.array([-0.1, -0.3, -0.2])
    errors = []
    for _ in range(6):
        errors.append(ik.solve({"left": target}, max_iterations=1).hands["left"].error_m)
    converged = [e for e in errors if e < 1e-3]
    moving = errors[: len(errors) - len(converged)]
    assert all(b < a for a, b in zip(moving, moving[1:], strict=False)), errors
    assert converged, errors


def test_analytic_seeds_put_the_hand_on_the_target(ik):
    rng = np.random.default_rng(5)
    model = ik.arms.model
    L1, L2 = ik._lengths["right"]
    for _ in range(50):
        offset = rng.uniform(-0.5, 0.5, 3)
        if not abs(L1 - L2) < np.linalg.norm(offset) < L1 + L2:
            continue
        for seed in arm_seeds(offset, upper_arm_m=L1, forearm_m=L2):
            q = np.zeros(model.nq)
            q[ik.arms.side_dofs["right"][:4]] = seed
            ik.configuration.update(q)
            np.testing.assert_allclose(
                ik.hand_position("right") - ik.shoulder_position("right"), offset, atol=1e-9
            )


def test_bad_targets_and_settings_raise_clear_errors(ik):
    with pytest.raises(IKError, match="unknown hand side"):
        ik.solve({"middle": np.zeros(3)})
    with pytest.raises(IKError, match=r"finite \(3,\) position"):
        ik.solve({"right": [np.nan, 0.0, 1.0]})
    with pytest.raises(IKError, match="invalid IK settings"):
        IKSettings(max_iterations=0)
