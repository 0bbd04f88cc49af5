"""Package surface: the overlay, track_video, no MuJoCo, the benchmark script runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tracking
from tracking import Observation, TargetState, Tracker, TrackerConfig, TrackingError, draw_overlay
from tracking.scene2d import HeadSpec, LimbSpec, render_scene

# Scenes of skin-coloured ellipses: no face a detector would find. The paper's mode (fixed cloud,
# colour-only initialisation) is the machinery under test.
PAPER = TrackerConfig.paper()

REPO = Path(__file__).resolve().parents[1]


def scene(t: int = 0) -> np.ndarray:
    return render_scene(
        (640, 480),
        head=HeadSpec((320, 120)),
        right=LimbSpec((200 + t, 330)),
        left=LimbSpec((450, 330)),
        seed=t,
    )


def test_overlay_draws_on_a_copy() -> None:
    tracker = Tracker(PAPER)
    for t in range(3):
        image = scene(t)
        obs = tracker.process(image, t / 30)
    before = image.copy()
    out = draw_overlay(image, obs, tracker.debug)
    np.testing.assert_array_equal(image, before)
    assert out.shape == image.shape and out.dtype == np.uint8
    changed = np.any(out != image, axis=2)
    assert changed[obs.head.box.y0, obs.head.box.x0 : obs.head.box.x1].mean() > 0.9  # head box
    x, y = (int(v) for v in obs.right_hand.point_px)
    assert changed[y, x]  # the hand marker
    assert changed[120, 320]  # tinted skin / median cross


def test_overlay_of_a_not_found_frame() -> None:
    image = np.zeros((100, 120, 3), np.uint8)
    out = draw_overlay(image, Observation(0, 0.0))
    assert out.shape == image.shape


def test_observation_is_frozen_plain_data() -> None:
    obs = Tracker(PAPER).process(scene(), 0.0)
    with pytest.raises(AttributeError):
        obs.turn_deg = 1.0  # type: ignore[misc]
    assert obs.right_hand.state is TargetState.TRACKED
    assert isinstance(obs.right_hand.point_px[0], float)
    with pytest.raises(TrackingError, match="unknown hand side .middle."):
        obs.hand("middle")


def test_reset_starts_over() -> None:
    tracker = Tracker(PAPER)
    tracker.process(scene(), 0.0)
    tracker.reset()
    obs = tracker.process(np.zeros((480, 640, 3), np.uint8), 0.0)
    assert obs.frame_index == 0 and not obs.found


def test_public_api_is_exported() -> None:
    for name in tracking.__all__:
        assert hasattr(tracking, name), name


def test_tracking_never_imports_mujoco() -> None:
    code = "import sys, tracking, tracking.track_video; print('mujoco' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"


@pytest.mark.shared
def test_benchmark_script_runs(shared_data: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "bench_tracking.py"),
            "--data",
            str(shared_data / "video"),
            "--clips",
            "SOUP.mp4",
            "--sizes",
            "native",
            "--max-frames",
            "5",
            "--repeats",
            "1",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    assert "SOUP.mp4" in result.stdout and "320x240" in result.stdout


def test_the_retargeting_core_and_the_states_load_without_opencv() -> None:
    """The states cross the package boundary as enums; importing them (and the retargeting core
    that compares them) does not load OpenCV, whose use is kept to the edges."""
    code = (
        "import sys; from tracking.observation import TargetState, FaceStatus;"
        "import retarget.pipeline, retarget.mapping, retarget.config, retarget.run_summary;"
        "print('cv2' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
