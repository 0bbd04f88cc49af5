"""Offscreen rendering: a real EGL frame, the size check, H.264 MP4 and PNG output."""

from __future__ import annotations

import subprocess

import cv2
import imageio_ffmpeg
import numpy as np
import pytest

from retarget.avatar import load_avatar
from retarget.exceptions import RenderError
from retarget.render import AvatarRenderer, Mp4Writer, RenderSettings, write_png


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def _skin_fraction(frame: np.ndarray) -> float:
    skin = np.array([0.87, 0.68, 0.56]) * 255
    return float(np.mean(np.linalg.norm(frame.astype(float) - skin, axis=2) < 60))


def test_front_and_operator_frames_show_the_avatar(avatar):
    data = avatar.new_data(avatar.keyframe("ready"))
    with AvatarRenderer(avatar.model, RenderSettings(width=320, height=240)) as renderer:
        for camera in ("front", "operator"):
            frame = renderer.render(data, camera).copy()
            assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
            assert frame.std() > 10, f"{camera} frame is flat"
            assert _skin_fraction(frame) > 0.005, f"no skin-coloured pixels seen by {camera}"


def test_render_size_is_checked_against_the_offscreen_buffer(avatar):
    with pytest.raises(RenderError, match=r"exceeds the model's offscreen buffer 1280x720"):
        AvatarRenderer(avatar.model, RenderSettings(width=1920, height=1080))


def test_unknown_camera_is_refused(avatar):
    with AvatarRenderer(avatar.model, RenderSettings(width=64, height=48)) as renderer:
        with pytest.raises(RenderError, match=r"unknown camera 'side'.*front"):
            renderer.render(avatar.new_data(), "side")


def test_mp4_is_h264_yuv420p_and_png_reads_back(avatar, tmp_path):
    data = avatar.new_data()
    with AvatarRenderer(avatar.model, RenderSettings(width=160, height=120)) as renderer:
        frame = renderer.render(data, "front").copy()
        with Mp4Writer(tmp_path / "a.mp4", fps=25, size=(160, 120)) as writer:
            for _ in range(10):
                writer.write(frame)
    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(tmp_path / "a.mp4")],
        capture_output=True,
        text=True,
        check=False,
    ).stderr
    assert "Video: h264" in probe and "yuv420p" in probe
    assert not list(tmp_path.glob(".*partial*"))
    png = write_png(tmp_path / "f.png", frame)
    np.testing.assert_array_equal(cv2.imread(str(png))[..., ::-1], frame)


def test_a_failed_video_leaves_no_file_that_looks_complete(tmp_path):
    with pytest.raises(RuntimeError):
        with Mp4Writer(tmp_path / "b.mp4", fps=25, size=(32, 32)) as writer:
            writer.write(np.zeros((32, 32, 3), np.uint8))
            raise RuntimeError("interrupted")
    assert not (tmp_path / "b.mp4").exists()
    assert not list(tmp_path.iterdir())


def test_odd_video_size_is_refused(tmp_path):
    with pytest.raises(RenderError, match="even frame size"):
        Mp4Writer(tmp_path / "c.mp4", fps=25, size=(31, 32))
