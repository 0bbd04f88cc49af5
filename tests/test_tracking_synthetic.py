"""The tracker on flat synthetic scenes with exact ground truth (no MuJoCo).

Skin-coloured ellipses (head, hands, optionally bare forearms) move along known paths on a cloth
background at 640x480; the tests compare the tracker's hand points with the drawn centres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from tracking import (
    MotionConfig,
    Observation,
    TargetState,
    Tracker,
    TrackerConfig,
    TrackerStatus,
    draw_overlay,
)
from tracking.scene2d import HeadSpec, LimbSpec, render_scene

# Scenes of skin-coloured ellipses: no face a detector would find. The paper's mode (fixed cloud,
# colour-only initialisation) is the machinery under test.
PAPER = TrackerConfig.paper()

SIZE = (640, 480)
FPS = 30.0
MEDIAN_ERROR_PX = 3.0
P95_ERROR_PX = 8.0
ARM_MEDIAN_ERROR_PX = 9.0  # hand at the end of a bare arm: its slice of one hand length (or to the wrist)
REACQUIRE_FRAMES = 8
MIN_TRACKED_FRACTION = 0.95

Truth = dict[str, tuple[float, float]]
Scene = Callable[[int], tuple[np.ndarray, Truth]]


def run(scene: Scene, frames: int, tmp_path: Path | None = None) -> list[tuple[Observation, Truth]]:
    """Track ``frames`` frames of a scene; keep the last annotated frame in tmp_path for failures."""
    tracker = Tracker(PAPER)
    out = []
    for t in range(frames):
        image, truth = scene(t)
        obs = tracker.process(image, t / FPS)
        out.append((obs, truth))
        if tmp_path is not None and t % 10 == 0:
            cv2.imwrite(str(tmp_path / f"frame_{t:04d}.png"), draw_overlay(image, obs, tracker.debug))
    return out


def errors(results: list[tuple[Observation, Truth]], side: str) -> np.ndarray:
    """Per frame distance [px] of a hand from its truth (inf when not TRACKED)."""
    out = []
    for obs, truth in results:
        if side not in truth:
            continue
        hand = obs.hand(side)
        ok = hand.state is TargetState.TRACKED
        out.append(math.dist(hand.point_px, truth[side]) if ok else math.inf)
    return np.asarray(out)


def wandering(t: int) -> tuple[np.ndarray, Truth]:
    head = HeadSpec((320 + 12 * math.sin(t / 20), 120 + 5 * math.sin(t / 17)))
    right = (180 + 60 * math.sin(t / 15), 330 + 50 * math.cos(t / 11))
    left = (460 + 60 * math.sin(t / 13 + 1), 330 + 40 * math.cos(t / 9))
    image = render_scene(SIZE, head=head, right=LimbSpec(right), left=LimbSpec(left), seed=t)
    return image, {"right": right, "left": left}


def test_hand_points_follow_ground_truth(tmp_path: Path) -> None:
    results = run(wandering, 120, tmp_path)
    for side in ("right", "left"):
        e = errors(results, side)
        tracked = np.isfinite(e)
        assert tracked.mean() >= MIN_TRACKED_FRACTION, f"{side} tracked {tracked.mean():.2f}; {tmp_path}"
        assert np.median(e[tracked]) <= MEDIAN_ERROR_PX, f"{side}: {np.median(e[tracked]):.2f} px"
        assert np.percentile(e[tracked], 95) <= P95_ERROR_PX, f"{side} p95; frames in {tmp_path}"


def test_initialises_on_the_first_frame_with_right_on_image_left() -> None:
    ((obs, truth),) = run(wandering, 1)
    assert obs.status is TrackerStatus.TRACKING
    assert obs.right_hand.point_px[0] < obs.head.face_center_px[0] < obs.left_hand.point_px[0]
    assert math.dist(obs.right_hand.point_px, truth["right"]) <= MEDIAN_ERROR_PX


def crossing(t: int) -> tuple[np.ndarray, Truth]:
    right, left = (200 + 5 * t, 330), (440 - 5 * t, 342)
    image = render_scene(SIZE, head=HeadSpec((320, 120)), right=LimbSpec(right), left=LimbSpec(left), seed=t)
    return image, {"right": right, "left": left}


def test_crossing_hands_keep_their_identity(tmp_path: Path) -> None:
    results = run(crossing, 50, tmp_path)
    for side, other in (("right", "left"), ("left", "right")):
        for obs, truth in results:
            hand = obs.hand(side)
            assert hand.is_known, f"frame {obs.frame_index}: {side} lost; {tmp_path}"
            if hand.state is TargetState.TRACKED:
                own = math.dist(hand.point_px, truth[side])
                swapped = math.dist(hand.point_px, truth[other])
                assert own < swapped, f"frame {obs.frame_index}: {side} on the other hand"
    obs, truth = results[-1]
    assert obs.right_hand.point_px[0] > obs.left_hand.point_px[0]  # they did cross
    assert errors(results[-10:], "right").max() <= P95_ERROR_PX


def hand_over_face(t: int) -> tuple[np.ndarray, Truth]:
    head = (320.0, 120.0)
    rest = (200.0, 330.0)
    if t < 20:
        right = rest
    elif t < 45:
        s = (t - 20) / 25
        right = (rest[0] + (head[0] - rest[0]) * s, rest[1] + (head[1] - rest[1]) * s)
    elif t < 60:
        right = head
    elif t < 85:
        s = (t - 60) / 25
        right = (head[0] + (rest[0] - head[0]) * s, head[1] + (rest[1] - head[1]) * s)
    else:
        right = rest
    left = (450.0, 330.0)
    image = render_scene(SIZE, head=HeadSpec(head), right=LimbSpec(right), left=LimbSpec(left), seed=t)
    return image, {"right": right, "left": left}


def test_hand_over_face_keeps_identities_and_head(tmp_path: Path) -> None:
    results = run(hand_over_face, 100, tmp_path)
    for obs, truth in results:
        assert obs.head.state is not TargetState.LOST
        assert math.dist(obs.head.face_center_px, (320, 120)) < 15, f"frame {obs.frame_index}"
        assert obs.left_hand.state is TargetState.TRACKED
        assert math.dist(obs.left_hand.point_px, truth["left"]) <= MEDIAN_ERROR_PX
        if obs.right_hand.is_known:
            assert obs.right_hand.point_px[0] < truth["left"][0] - 60, "right hand jumped to left"
    states = {obs.right_hand.state for obs, _ in results[45:60]}
    assert TargetState.OCCLUDED in states, f"hand on face not flagged: {states}"
    assert errors(results[-10:], "right").max() <= P95_ERROR_PX, f"not recovered; {tmp_path}"


def leave_and_return(t: int) -> tuple[np.ndarray, Truth]:
    if 30 <= t < 50:
        return render_scene(SIZE, seed=t), {}
    right, left = (200.0, 330.0), (450.0, 330.0)
    image = render_scene(SIZE, head=HeadSpec((320, 120)), right=LimbSpec(right), left=LimbSpec(left), seed=t)
    return image, {"right": right, "left": left}


def test_reinitialises_after_the_person_leaves_and_returns() -> None:
    results = run(leave_and_return, 80)
    status = [obs.status for obs, _ in results]
    assert TrackerStatus.SEARCHING in status[30:50], "never noticed the person left"
    assert all(s is TrackerStatus.SEARCHING for s in status[45:50])
    back = results[50 + REACQUIRE_FRAMES :]
    for obs, truth in back:
        assert obs.status is TrackerStatus.TRACKING
        for side in ("right", "left"):
            assert math.dist(obs.hand(side).point_px, truth[side]) <= MEDIAN_ERROR_PX


def test_blank_frames_give_not_found() -> None:
    results = run(lambda t: (render_scene(SIZE, seed=t), {}), 20)
    for obs, _ in results:
        assert obs.status is TrackerStatus.SEARCHING
        assert not obs.found
        assert obs.right_hand.state is TargetState.LOST
        assert math.isnan(obs.head.face_center_px[0])


def bare_arms(t: int) -> tuple[np.ndarray, Truth]:
    """Bare arms from the shoulders, going from hanging to a shrug (hands out at elbow height).

    Proportions of a person: the hand (an ellipse along the forearm) is about as long as the face is
    high (1.4 face widths), the forearm a little longer.
    """
    s = 0.5 - 0.5 * math.cos(t / 10)
    right = (228 - 110 * s, 420 - 100 * s)
    left = (412 + 110 * s, 420 - 100 * s)
    limbs = []
    for hand, elbow, shoulder in ((right, (228, 325), (255, 230)), (left, (412, 325), (385, 230))):
        angle = math.degrees(math.atan2(hand[1] - elbow[1], hand[0] - elbow[0]))
        limbs.append(LimbSpec(hand, axes=(37.0, 15.0), elbow=elbow, shoulder=shoulder, angle_deg=angle))
    image = render_scene(
        SIZE, head=HeadSpec((320, 150), axes=(26, 34)), right=limbs[0], left=limbs[1], seed=t
    )
    return image, {"right": right, "left": left}


def test_bare_forearm_hand_point_is_the_far_end(tmp_path: Path) -> None:
    results = run(bare_arms, 60, tmp_path)
    for side in ("right", "left"):
        e = errors(results, side)
        assert np.isfinite(e).all(), f"{side} not tracked; {tmp_path}"
        assert np.median(e) <= ARM_MEDIAN_ERROR_PX, f"{side}: {np.median(e):.1f} px; {tmp_path}"


def test_single_face_starts_head_only_tracking_and_hands_join_later() -> None:
    def scene(t: int) -> tuple[np.ndarray, Truth]:
        head = HeadSpec((320, 200), axes=(70, 90))
        right = LimbSpec((150, 400)) if t >= 20 else None
        image = render_scene(SIZE, head=head, right=right, seed=t)
        return image, ({"right": (150.0, 400.0)} if right else {})

    results = run(scene, 40)
    status = [obs.status for obs, _ in results]
    first = status.index(TrackerStatus.TRACKING)
    assert first <= 6, f"head-only tracking started at frame {first}"
    assert all(obs.right_hand.state is TargetState.LOST for obs, _ in results[first:20])
    last, truth = results[-1]
    assert last.right_hand.state is TargetState.TRACKED
    assert math.dist(last.right_hand.point_px, truth["right"]) <= MEDIAN_ERROR_PX
    assert last.left_hand.state is TargetState.LOST


def test_small_blob_does_not_start_head_only_tracking() -> None:
    def scene(t: int) -> tuple[np.ndarray, Truth]:
        return render_scene(SIZE, head=HeadSpec((320, 200), axes=(12, 15)), seed=t), {}

    results = run(scene, 20)
    assert all(obs.status is TrackerStatus.SEARCHING for obs, _ in results)


@pytest.mark.parametrize("size", [(320, 240), (1280, 720)])
def test_other_frame_sizes(size: tuple[int, int]) -> None:
    k = size[0] / SIZE[0]

    def scene(t: int) -> tuple[np.ndarray, Truth]:
        right = ((180 + 40 * math.sin(t / 10)) * k, 330 * k)
        left = (460 * k, (330 + 30 * math.sin(t / 8)) * k)
        image = render_scene(
            size,
            head=HeadSpec((320 * k, 120 * k), axes=(40 * k, 52 * k)),
            right=LimbSpec(right, axes=(18 * k, 22 * k)),
            left=LimbSpec(left, axes=(18 * k, 22 * k)),
            seed=t,
        )
        return image, {"right": right, "left": left}

    results = run(scene, 40)
    for side in ("right", "left"):
        e = errors(results, side)
        assert np.isfinite(e).all()
        assert np.median(e) <= MEDIAN_ERROR_PX * max(k, 1.0)


def test_a_hand_that_leaves_is_predicted_then_lost_then_reacquired() -> None:
    max_predicted = MotionConfig().max_predicted_frames

    def scene(t: int) -> tuple[np.ndarray, Truth]:
        right = (200.0, 330.0) if not 20 <= t < 40 else None
        left = (450.0, 330.0)
        image = render_scene(
            SIZE,
            head=HeadSpec((320, 120)),
            right=LimbSpec(right) if right else None,
            left=LimbSpec(left),
            seed=t,
        )
        return image, ({"right": right, "left": left} if right else {"left": left})

    results = run(scene, 50)
    states = [obs.right_hand.state for obs, _ in results]
    assert all(s is TargetState.PREDICTED for s in states[20 : 20 + max_predicted])
    assert all(s is TargetState.LOST for s in states[20 + max_predicted + 1 : 40])
    assert all(obs.left_hand.state is TargetState.TRACKED for obs, _ in results)
    for obs, truth in results[41:]:
        assert obs.right_hand.state is TargetState.TRACKED
        assert math.dist(obs.right_hand.point_px, truth["right"]) <= MEDIAN_ERROR_PX
