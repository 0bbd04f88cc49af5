"""Gestures, idle behaviour, expressions and the layering mixer."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.avatar import HAND_POINT_SITES, load_avatar
from retarget.behaviours.expressions import EXPRESSION_FAPS, expression_faps, parse_expression
from retarget.behaviours.gestures import GestureError, builtin_gestures, load_gesture
from retarget.behaviours.idle import FULLY_CLOSED_IRISD, IdleBehaviour, IdleSettings
from retarget.behaviours.mixer import BehaviourMixer
from retarget.exceptions import RetargetError
from retarget.fba.tables import fap_by_name

SHIPPED = ("greeting", "leave_taking", "point_left", "point_right", "nod_yes", "shake_no")
FPS = 25.0
MAX_JOINT_STEP_RAD = 0.3  # per 40 ms frame across any layer switch (7.5 rad/s, a brisk human arm)


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def test_the_library_ships_the_papers_gestures():
    assert set(SHIPPED) <= set(builtin_gestures())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_gestures_keep_limits_and_start_and_end_at_rest(avatar, name):
    gesture = load_gesture(name, avatar=avatar)
    lo, hi = avatar.lower_upper()
    assert np.all(gesture.poses >= lo - 1e-9) and np.all(gesture.poses <= hi + 1e-9)
    np.testing.assert_allclose(gesture.poses[0], avatar.rest_qpos, atol=1e-5)
    np.testing.assert_allclose(gesture.poses[-1], avatar.rest_qpos, atol=1e-5)
    assert np.abs(np.diff(gesture.poses, axis=0)).max() < 0.3  # at most 7.5 rad/s at 25 fps


def _hand(avatar, qpos, side):
    return avatar.site_position(avatar.new_data(qpos), HAND_POINT_SITES[side])


def test_gestures_do_what_their_names_say(avatar):
    rest = {s: _hand(avatar, avatar.rest_qpos, s) for s in ("right", "left")}
    point_left = load_gesture("point_left", avatar=avatar)
    mid = point_left.poses[len(point_left.poses) // 2]
    assert _hand(avatar, mid, "left")[0] > rest["left"][0] + 0.2  # out to its left
    point_right = load_gesture("point_right", avatar=avatar)
    assert _hand(avatar, point_right.poses[len(point_right.poses) // 2], "right")[0] < rest["right"][0] - 0.2
    greeting = load_gesture("greeting", avatar=avatar)
    shoulder_z = avatar.new_data().xpos[avatar.model.body("r_upperarm").id][2]
    assert max(_hand(avatar, q, "right")[2] for q in greeting.poses) > shoulder_z  # hand up
    for name, joint in (("nod_yes", "skullbase_tilt"), ("shake_no", "skullbase_torsion")):
        angle = load_gesture(name, avatar=avatar).poses[:, avatar.joint(joint).qpos_index]
        turns = np.sum(np.diff(np.sign(np.diff(angle))) != 0)
        assert turns >= 4 and np.ptp(angle) > np.radians(15), name


def test_user_gestures_include_the_real_epfl_files(avatar, shared_data):
    clap = load_gesture(shared_data / "fba/vreng/bap_2020/clap.bap", avatar=avatar, source_unit="deg*555.6")
    assert clap.name == "clap" and clap.animated[avatar.joint("r_elbow_flexion").qpos_index]
    with pytest.raises(GestureError, match=r"unknown gesture 'wave'.*greeting"):
        load_gesture("wave", avatar=avatar)


def test_blink_statistics_over_a_long_seeded_run():
    idle = IdleBehaviour(IdleSettings(seed=7))
    duration = 600.0
    starts = idle.blink_starts(duration)
    per_minute = len(starts) / (duration / 60)
    assert 10 <= per_minute <= 20
    gaps = np.diff(starts)
    assert gaps.min() >= 1.2 - 1e-9 and 3.0 < gaps.mean() < 5.0
    t = np.arange(0.0, 60.0, 0.002)
    closure = np.array([idle.eyelid_closure(x) for x in t])
    closed = closure > 0
    edges = np.flatnonzero(np.diff(closed.astype(int)))
    durations = (edges[1::2] - edges[::2]) * 0.002
    assert np.all(np.abs(durations - 0.15) < 0.01)
    for start in idle.blink_starts(60.0):  # fully closed 40 % into each blink
        assert idle.eyelid_closure(start + 0.4 * 0.15) == pytest.approx(FULLY_CLOSED_IRISD)
    again = IdleBehaviour(IdleSettings(seed=7)).blink_starts(duration)
    np.testing.assert_array_equal(again, starts)
    assert not np.array_equal(IdleBehaviour(IdleSettings(seed=8)).blink_starts(duration)[:5], starts[:5])


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("joy", {"raise_l_cornerlip_o": +1, "stretch_r_cornerlip_o": +1}),
        ("sadness", {"raise_l_i_eyebrow": +1, "raise_r_cornerlip_o": -1}),
        ("anger", {"raise_l_i_eyebrow": -1, "raise_r_i_eyebrow": -1}),
        ("fear", {"raise_l_i_eyebrow": +1, "close_t_l_eyelid": -1, "open_jaw": +1}),
        ("disgust", {"lower_t_midlip_o": -1, "raise_l_cornerlip_o": -1}),
        ("surprise", {"raise_l_o_eyebrow": +1, "open_jaw": +1, "close_t_r_eyelid": -1}),
    ],
)
def test_expressions_move_the_faps_the_standard_describes(avatar, name, expected):
    code, intensity = parse_expression(f"{name}:1.0")
    faps = expression_faps(code, intensity)
    for fap, sign in expected.items():
        assert np.sign(faps[fap_by_name(fap).id - 1]) == sign, fap
    mixer = BehaviourMixer(avatar, idle=IdleSettings(seed=1, blink_interval_s=1e6, min_interval_s=1e5))
    neutral = mixer.mix(0.0)
    mixer.set_expression(code, intensity)
    shown = mixer.mix(1.0)
    face = [j for j in avatar.joints if j.fap is not None]
    assert any(abs(shown[j.qpos_index] - neutral[j.qpos_index]) > 1e-4 for j in face)


def test_two_expressions_mix_by_intensity():
    joy, surprise = parse_expression("joy:1.0")[0], parse_expression("surprise")[0]
    mixed = expression_faps(joy, 63, surprise, 31)
    np.testing.assert_allclose(mixed, expression_faps(joy, 63) + expression_faps(surprise, 31))
    assert set(EXPRESSION_FAPS) == {"joy", "sadness", "anger", "fear", "disgust", "surprise"}
    with pytest.raises(RetargetError, match="unknown expression 'smug'"):
        parse_expression("smug:0.5")


def test_switching_layers_never_makes_a_joint_jump(avatar):
    """Live arms that stop and start, a gesture on top, an expression change: bounded speed."""
    mixer = BehaviourMixer(avatar)
    greeting = load_gesture("greeting", avatar=avatar)
    mixer.trigger(greeting, at_s=1.0)
    lo, hi = avatar.lower_upper()
    live = avatar.keyframe("ready")
    shoulder = avatar.joint("r_shoulder_flexion").qpos_index
    previous = None
    worst = 0.0
    for k in range(int(8 * FPS)):
        t = k / FPS
        live[shoulder] = np.radians(60 + 40 * np.sin(t))  # the operator's arm moving
        parts = {"right_arm", "left_arm", "head"} if not (2.0 <= t < 4.0) else set()
        if k == int(5 * FPS):
            mixer.set_expression(*parse_expression("surprise:0.8"))
        q = mixer.mix(t, live_qpos=live, live_parts=parts)
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
        if previous is not None:
            worst = max(worst, float(np.abs(q - previous).max()))
        previous = q
    assert worst < MAX_JOINT_STEP_RAD, f"{worst:.3f} rad in one frame"


def test_live_wins_over_gesture_and_gesture_over_idle(avatar):
    mixer = BehaviourMixer(avatar, blend_s=0.2)
    mixer.trigger(load_gesture("point_left", avatar=avatar), at_s=0.0)
    live = avatar.keyframe("ready")
    index = avatar.joint("l_shoulder_flexion").qpos_index
    for k in range(30):  # 1.2 s: the gesture holds its point, the left arm is not tracked
        q = mixer.mix(k / FPS, live_qpos=live, live_parts={"right_arm"})
    assert q[index] > np.radians(60)
    for k in range(30, 45):  # now the left arm is tracked: live takes over
        q = mixer.mix(k / FPS, live_qpos=live, live_parts={"right_arm", "left_arm"})
    assert q[index] == pytest.approx(live[index])
