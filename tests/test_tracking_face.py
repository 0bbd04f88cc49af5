"""The adaptive skin mode: the face detector, the skin learned from the face, the running background,
the detector's schedule (probation, confirmation) and the face status a user sees.

The faces are the synthetic operator's (the avatar rendered by MuJoCo with the paper's webcam), so
these tests need no shared data; the tracker itself never imports MuJoCo.
"""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np
import pytest

from retarget.avatar import FACE_SKIN_GEOMS, load_avatar
from retarget.render import AvatarRenderer, RenderSettings
from retarget.synthetic import script_poses
from tracking import (
    FaceDetector,
    FaceStatus,
    LearnedSkin,
    SkinModelConfig,
    TargetState,
    Tracker,
    TrackerConfig,
)
from tracking.blobs import BlobMap
from tracking.box import Box
from tracking.face_watch import FaceWatch
from tracking.scene_motion import MotionModelConfig, SceneMotion
from tracking.skin_model import background_histogram, face_skin_samples, skin_stats

DARK = 0.2  # the frame's brightness in the too-dark case: the face's skin at about 40 of 255
FACE_CENTRE_TOLERANCE = 0.25  # the face's centre within this many face-box widths of the truth [-]


@pytest.fixture(scope="module")
def operator_frames() -> dict[str, np.ndarray]:
    """Two BGR frames of the synthetic operator (rest, wave) and its face's truth."""
    avatar = load_avatar()
    poses, segments = script_poses(avatar, fps=25.0)
    picks = {"rest": 5, "wave": segments.index("wave") + 25}
    data = mujoco.MjData(avatar.model)
    face_ids = np.array([avatar.model.geom(g).id for g in FACE_SKIN_GEOMS])
    out: dict[str, np.ndarray] = {}
    with AvatarRenderer(avatar.model, RenderSettings(640, 480)) as renderer:
        for name, k in picks.items():
            data.qpos[:] = poses[k]
            mujoco.mj_kinematics(avatar.model, data)
            out[name] = cv2.cvtColor(renderer.render(data, "operator"), cv2.COLOR_RGB2BGR)
            ys, xs = np.nonzero(np.isin(renderer.render_geom_ids(data, "operator"), face_ids))
            out[f"{name}_face"] = np.array([xs.mean(), ys.mean()])
    return out


# ------------------------------------------------------------------------------ detector
def test_detector_finds_the_operator_face_and_nothing_in_a_blank_frame(operator_frames: dict) -> None:
    detector = FaceDetector()
    faces = detector.detect(operator_frames["rest"])
    assert faces, "no face found on the synthetic operator at rest"
    truth = operator_frames["rest_face"]
    box = faces[0].box
    assert math.dist(box.center, truth) <= FACE_CENTRE_TOLERANCE * box.width
    assert detector.detect(np.full((480, 640, 3), 128, np.uint8)) == []
    noise = np.random.default_rng(4).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    assert detector.detect(noise) == []


def test_detector_searches_only_its_region_and_size_range(operator_frames: dict) -> None:
    detector = FaceDetector()
    face = detector.detect(operator_frames["rest"])[0].box
    assert detector.detect(operator_frames["rest"], roi=face.expanded(face.width)) != []
    elsewhere = Box(0, 0, 200, 200)
    assert not face.overlaps(elsewhere)
    assert detector.detect(operator_frames["rest"], roi=elsewhere) == []
    assert detector.detect(operator_frames["rest"], min_face_px=3 * face.width) == []


# ------------------------------------------------------------------------------ skin model
def _patch(bgr: tuple[int, int, int], size: int = 40) -> np.ndarray:
    return np.full((size, size, 3), bgr, np.uint8)


def test_learned_skin_is_shading_invariant_and_keeps_other_shades_out() -> None:
    rng = np.random.default_rng(1)
    face_bgr = np.array([120.0, 150.0, 205.0])  # a light face under white light
    samples = np.clip(face_bgr * rng.uniform(0.8, 1.1, (500, 1)) + rng.normal(0, 2, (500, 3)), 0, 255)
    model = LearnedSkin(skin_stats(samples), SkinModelConfig())
    shaded = tuple(int(v) for v in face_bgr * 0.6)  # the same skin in shade: chromaticity unchanged
    assert model.mask(_patch(shaded)).all()
    assert model.mask(_patch((150, 175, 200))).sum() == 0  # a beige wall: less red, more green
    assert model.mask(_patch((12, 15, 20))).sum() == 0  # too dark: its chromaticity is noise


def test_a_background_of_the_skin_colour_is_not_skin() -> None:
    """Bayes: a colour near the face's but typical of the background (a peach wall) stays out."""
    rng = np.random.default_rng(2)
    face_bgr = np.array([110.0, 140.0, 210.0])
    samples = np.clip(face_bgr + rng.normal(0, 6, (800, 3)), 0, 255)
    wall_bgr = (125, 150, 215)  # close to the face, inside its colour spread
    alone = LearnedSkin(skin_stats(samples), SkinModelConfig())
    assert alone.mask(_patch(wall_bgr)).mean() > 200  # without a background: skin
    wall = np.tile(np.array(wall_bgr, np.float64), (5000, 1)) + rng.normal(0, 1, (5000, 3))
    learned = LearnedSkin(skin_stats(samples), SkinModelConfig(), background=background_histogram(wall))
    assert learned.mask(_patch(wall_bgr)).sum() == 0
    assert learned.mask(_patch(tuple(int(v) for v in face_bgr))).all()  # the face's own colour stays


def test_face_samples_leave_out_eyes_lips_and_hair(operator_frames: dict) -> None:
    frame = operator_frames["rest"]
    box = FaceDetector().detect(frame)[0].box
    samples = face_skin_samples(frame, box, SkinModelConfig())
    assert len(samples) >= SkinModelConfig().min_samples
    b, g, r = samples.T
    luma = 0.114 * b + 0.587 * g + 0.299 * r
    assert luma.min() > 60  # no pupil, brow, hair or mouth pixel (all below 60 on this face)
    spread = np.std(r / (b + g + r))
    assert spread < 0.02  # one colour: the skin


# ------------------------------------------------------------------------------ background
def _blob_map(labels: np.ndarray, factor: int = 1) -> BlobMap:
    from tracking.blobs import Blob

    ys, xs = np.nonzero(labels == 1)
    blob = Blob(1, Box(xs.min(), ys.min(), xs.max() + 1, ys.max() + 1), float(len(xs)), (0.0, 0.0), 1.0)
    h, w = labels.shape
    return BlobMap(
        factor, w, h, (labels > 0).astype(np.uint8) * 255, labels, (blob,), np.bincount(labels.ravel())
    )


def test_a_static_patch_never_moves_and_a_moving_one_does() -> None:
    scene = SceneMotion(MotionModelConfig())
    wall = np.full((60, 80, 3), (120, 150, 200), np.uint8)
    labels = np.zeros((60, 80), np.int32)
    labels[20:30, 20:30] = 1
    for _ in range(5):
        scene.update(wall, 1, [])
    assert scene.moving_fraction(_blob_map(labels), _blob_map(labels).blobs[0]) == 0.0
    moved = wall.copy()
    moved[20:30, 20:30] = (40, 60, 90)  # something darker came into that place
    scene.update(moved, 1, [])
    assert scene.moves(_blob_map(labels), _blob_map(labels).blobs[0])


def test_tracked_targets_are_not_learned_into_the_background() -> None:
    scene = SceneMotion(MotionModelConfig(learn_rate=0.5))
    empty = np.full((60, 80, 3), 200, np.uint8)
    hand = empty.copy()
    hand[10:20, 10:20] = 60
    scene.update(empty, 1, [])
    for _ in range(20):  # a still hand, tracked: it stays foreground
        scene.update(hand, 1, [Box(5, 5, 25, 25)])
    assert scene.foreground is not None and scene.foreground[15, 15] == 255
    for _ in range(20):  # not tracked: it fades into the background
        scene.update(hand, 1, [])
    assert scene.foreground[15, 15] == 0


# ------------------------------------------------------------------------------ schedule
def test_a_face_seen_once_never_starts_tracking(operator_frames: dict) -> None:
    """Probation: a detection must be found again in the next frames (a false face comes and goes)."""
    face, blank = operator_frames["rest"], np.full_like(operator_frames["rest"], 200)
    config = TrackerConfig()
    tracker = Tracker(config)
    observations = [tracker.process(frame, t / 25.0) for t, frame in enumerate([face] + [blank] * 4)]
    assert not any(o.found for o in observations)
    tracker = Tracker(config)
    observations = [tracker.process(face, t / 25.0) for t in range(3)]
    assert [o.found for o in observations] == [False, True, True]
    assert observations[-1].face_status is FaceStatus.OK


def test_watch_confirms_and_drops_an_unconfirmed_head(operator_frames: dict) -> None:
    watch = FaceWatch(TrackerConfig().face, SkinModelConfig())
    frame = operator_frames["rest"]
    face = watch.detector.detect(frame)[0]
    watch.found(face, frame)
    results = [watch.confirm(frame, face.box.center, face.box) for _ in range(watch.config.confirm_every)]
    assert results[:-1] == [None] * (watch.config.confirm_every - 1)
    assert results[-1] is not None and results[-1].face is not None
    blank = np.full_like(frame, 200)
    drops = []
    for _ in range(2 * watch.config.confirm_misses * watch.config.confirm_every):
        result = watch.confirm(blank, face.box.center, face.box)
        if result is not None:
            drops.append(result.drop)
    assert drops[-1] and not any(drops[:-1])


def test_the_head_point_is_on_the_face(operator_frames: dict) -> None:
    """(A turned head is not started on: the frontal cascade starts tracking, the operator clip's
    tests follow the head through its turns.)"""
    for name in ("rest", "wave"):
        tracker = Tracker()
        for t in range(4):
            obs = tracker.process(operator_frames[name], t / 25.0)
        assert obs.found, name
        height = tracker.debug.blob_map.frame_height  # the criterion: 5 % of the frame height
        assert math.dist(obs.head.face_center_px, operator_frames[f"{name}_face"]) < 0.05 * height, name


# ------------------------------------------------------------------------------ bad input
def test_a_dark_small_or_cut_face_gets_a_clear_status(operator_frames: dict) -> None:
    frame = operator_frames["rest"]
    face = FaceDetector().detect(frame)[0].box

    def status(image: np.ndarray, config: TrackerConfig | None = None) -> FaceStatus:
        tracker = Tracker(config)
        for t in range(4):
            obs = tracker.process(image, t / 25.0)
        assert obs.found
        return obs.face_status

    assert status(frame) is FaceStatus.OK
    assert status((frame * DARK).astype(np.uint8)) is FaceStatus.TOO_DARK
    larger = dataclasses_replace_face(min_face_px=face.width + 10)
    assert status(frame, larger) is FaceStatus.TOO_SMALL
    cut = np.roll(frame, -(face.x0 + face.width // 2), axis=1)  # half the face past the left edge
    cut[:, -(face.x0 + face.width // 2) :] = 200
    tracker = Tracker()
    statuses = {tracker.process(cut, t / 25.0).face_status for t in range(4)}
    assert statuses <= {FaceStatus.NO_FACE, FaceStatus.AT_BORDER}


def dataclasses_replace_face(**changes: object) -> TrackerConfig:
    import dataclasses

    config = TrackerConfig()
    return dataclasses.replace(config, face=dataclasses.replace(config.face, **changes))


def test_face_only_framing_reports_no_hands() -> None:
    """A face filling the frame, no hand in view: the head is tracked, both hands stay LOST."""
    avatar = load_avatar()
    poses, _ = script_poses(avatar, fps=25.0)
    data = mujoco.MjData(avatar.model)
    data.qpos[:] = poses[0]
    mujoco.mj_kinematics(avatar.model, data)
    with AvatarRenderer(avatar.model, RenderSettings(640, 480)) as renderer:
        frame = cv2.cvtColor(renderer.render(data, "operator"), cv2.COLOR_RGB2BGR)
    face = FaceDetector().detect(frame)[0].box
    crop = frame[
        max(face.y0 - face.height, 0) : face.y1 + face.height // 2,
        face.x0 - face.width : face.x1 + face.width,
    ]
    close_up = cv2.resize(crop, (640, 480))
    tracker = Tracker()
    observations = [tracker.process(close_up, t / 25.0) for t in range(10)]
    assert observations[-1].found
    assert all(
        o.right_hand.state is TargetState.LOST and o.left_hand.state is TargetState.LOST for o in observations
    )
