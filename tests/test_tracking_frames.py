"""Bad frames: a clear FrameError or a clean "not found" observation, never a crash."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import FrameError, TargetState, Tracker, TrackerConfig, TrackerStatus
from tracking.scene2d import HeadSpec, LimbSpec, render_scene

# Scenes of skin-coloured ellipses: no face a detector would find. The paper's mode (fixed cloud,
# colour-only initialisation) is the machinery under test.
PAPER = TrackerConfig.paper()


@pytest.fixture()
def tracker() -> Tracker:
    return Tracker(PAPER)


def test_empty_frame_raises(tracker: Tracker) -> None:
    with pytest.raises(FrameError, match=r"empty frame: shape \(0, 0, 3\)"):
        tracker.process(np.zeros((0, 0, 3), np.uint8), 0.0)


def test_greyscale_frame_raises_with_the_fix(tracker: Tracker) -> None:
    with pytest.raises(FrameError, match=r"greyscale frame of shape \(480, 640\).*\(H, W, 3\)"):
        tracker.process(np.zeros((480, 640), np.uint8), 0.0)


def test_four_channel_frame_raises_with_the_fix(tracker: Tracker) -> None:
    with pytest.raises(FrameError, match=r"\(480, 640, 4\).*COLOR_BGRA2BGR"):
        tracker.process(np.zeros((480, 640, 4), np.uint8), 0.0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint16, np.int32])
def test_wrong_dtype_raises(tracker: Tracker, dtype: type) -> None:
    with pytest.raises(FrameError, match=f"expected dtype uint8.*got {np.dtype(dtype).name}"):
        tracker.process(np.zeros((48, 64, 3), dtype), 0.0)


def test_not_an_array_raises(tracker: Tracker) -> None:
    with pytest.raises(FrameError, match="numpy.ndarray.*got list"):
        tracker.process([[0, 0, 0]], 0.0)  # type: ignore[arg-type]


def test_too_many_pixels_raises(tracker: Tracker) -> None:
    frame = np.broadcast_to(np.zeros((1, 1, 3), np.uint8), (9000, 9000, 3))
    with pytest.raises(FrameError, match="larger than"):
        tracker.process(frame, 0.0)


@pytest.mark.parametrize("shape", [(8, 8, 3), (1, 640, 3), (31, 31, 3)])
def test_tiny_frame_is_not_found(tracker: Tracker, shape: tuple[int, int, int]) -> None:
    obs = tracker.process(np.full(shape, 128, np.uint8), 0.5)
    assert obs.status is TrackerStatus.SEARCHING
    assert obs.timestamp_s == 0.5
    assert obs.frame_size == (shape[1], shape[0])
    assert obs.right_hand.state is TargetState.LOST


def test_huge_frame_is_tracked() -> None:
    frame = render_scene(
        (4000, 3000),
        head=HeadSpec((2000, 750), axes=(250, 325)),
        right=LimbSpec((1100, 2050), axes=(110, 140)),
        left=LimbSpec((2900, 2050), axes=(110, 140)),
        noise=0.0,
    )
    obs = Tracker(PAPER).process(frame, 0.0)
    assert obs.status is TrackerStatus.TRACKING
    assert abs(obs.right_hand.point_px[0] - 1100) < 10
    assert abs(obs.left_hand.point_px[1] - 2050) < 10


def test_blank_huge_frame_is_not_found(tracker: Tracker) -> None:
    obs = tracker.process(np.zeros((3000, 4000, 3), np.uint8), 0.0)
    assert obs.status is TrackerStatus.SEARCHING


def test_frame_size_change_restarts_cleanly(tracker: Tracker) -> None:
    scene = render_scene(
        (640, 480), head=HeadSpec((320, 120)), right=LimbSpec((200, 330)), left=LimbSpec((450, 330))
    )
    assert tracker.process(scene, 0.0).found
    obs = tracker.process(np.zeros((240, 320, 3), np.uint8), 0.04)
    assert obs.status is TrackerStatus.SEARCHING
    assert tracker.process(scene, 0.08).found


def test_input_frame_is_not_modified(tracker: Tracker) -> None:
    scene = render_scene(
        (640, 480), head=HeadSpec((320, 120)), right=LimbSpec((200, 330)), left=LimbSpec((450, 330))
    )
    before = scene.copy()
    tracker.process(scene, 0.0)
    tracker.process(scene, 0.04)
    np.testing.assert_array_equal(scene, before)


def test_non_contiguous_frame_view_is_accepted(tracker: Tracker) -> None:
    scene = render_scene(
        (1280, 480), head=HeadSpec((320, 120)), right=LimbSpec((200, 330)), left=LimbSpec((450, 330))
    )
    obs = tracker.process(scene[:, :640], 0.0)
    assert obs.found
