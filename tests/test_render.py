"""Offscreen rendering: a real EGL frame, the size check, H.264 MP4 and PNG output."""

from __future__ import annotations

import subprocess
import sys
import threading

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


def _chatty_ffmpeg(tmp_path) -> str:
    """The real ffmpeg, told to log at debug level (about 200 bytes a frame on stderr)."""
    script = tmp_path / "chatty-ffmpeg"
    script.write_text(
        f"#!{sys.executable}\n"
        "import os, sys\n"
        "pairs = zip([''] + sys.argv, sys.argv)\n"
        "args = ['debug' if a == 'error' and p == '-loglevel' else a for p, a in pairs]\n"
        f"os.execv({imageio_ffmpeg.get_ffmpeg_exe()!r}, args)\n"
    )
    script.chmod(0o755)
    return str(script)


def test_a_chatty_ffmpeg_does_not_block_the_writer(tmp_path, monkeypatch):
    """1,000 frames with ffmpeg at -loglevel debug: over 100 kB on its stderr, more than a pipe
    holds; the writer never reads it while writing, so a pipe would block ffmpeg, then us."""
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", _chatty_ffmpeg(tmp_path))
    writer = Mp4Writer(tmp_path / "chatty.mp4", fps=25, size=(32, 32))
    done = threading.Event()

    def write_all() -> None:
        for k in range(1000):
            writer.write(np.full((32, 32, 3), k % 256, np.uint8))
        writer.close()
        done.set()

    thread = threading.Thread(target=write_all, daemon=True)
    thread.start()
    if not done.wait(60):
        writer._proc.kill()
        pytest.fail("the writer blocked: ffmpeg's stderr filled up")
    capture = cv2.VideoCapture(str(tmp_path / "chatty.mp4"))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 1000


def test_a_video_path_that_cannot_give_an_mp4_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(RenderError, match=r"give a path ending in \.mp4, not '.*x\.txt'"):
        Mp4Writer(tmp_path / "x.txt", fps=25, size=(32, 32))
    (tmp_path / "folder.mp4").mkdir()
    with pytest.raises(RenderError, match=r"folder\.mp4 is a folder; expected the path of the \.mp4 file"):
        Mp4Writer(tmp_path / "folder.mp4", fps=25, size=(32, 32))
    (tmp_path / "file").write_text("")
    with pytest.raises(RenderError, match=r"cannot write the video .*file/sub/a\.mp4"):
        Mp4Writer(tmp_path / "file" / "sub" / "a.mp4", fps=25, size=(32, 32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.mp4"]
    assert list((tmp_path / "folder.mp4").iterdir()) == []


def test_the_video_file_gets_the_mode_open_gives(tmp_path):
    with Mp4Writer(tmp_path / "a.mp4", fps=25, size=(32, 32)) as writer:
        writer.write(np.zeros((32, 32, 3), np.uint8))
    (tmp_path / "b").write_text("")
    assert (tmp_path / "a.mp4").stat().st_mode == (tmp_path / "b").stat().st_mode
