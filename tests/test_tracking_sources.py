"""Video sources: files decoded to the end, image folders, clear errors naming the source."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tracking import (
    CameraSource,
    ImageFolderSource,
    TrackerConfig,
    VideoFileSource,
    VideoSourceError,
    open_source,
    track_video,
)
from tracking.scene2d import HeadSpec, LimbSpec, render_scene

# Scenes of skin-coloured ellipses: no face a detector would find; the paper's mode tracks them.
PAPER = TrackerConfig.paper()


def write_images(folder: Path, count: int, size: tuple[int, int] = (320, 240)) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        image = render_scene(
            size,
            head=HeadSpec((160, 60), axes=(20, 26)),
            right=LimbSpec((100 + i, 165), axes=(9, 11)),
            left=LimbSpec((225, 165), axes=(9, 11)),
            seed=i,
        )
        cv2.imwrite(str(folder / f"frame{i}.png"), image)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "missing.mp4"
    with pytest.raises(VideoSourceError, match=r"missing.mp4: no such file"):
        VideoFileSource(path)


def test_text_file_renamed_mp4(tmp_path: Path) -> None:
    path = tmp_path / "notes.mp4"
    path.write_text("this is not a video\n" * 50)
    with pytest.raises(VideoSourceError, match=r"notes.mp4: not a video OpenCV/FFmpeg can decode"):
        VideoFileSource(path)


def test_folder_given_as_file(tmp_path: Path) -> None:
    with pytest.raises(VideoSourceError, match="is a folder"):
        VideoFileSource(tmp_path)


def test_image_folder_in_natural_order(tmp_path: Path) -> None:
    write_images(tmp_path, 12)
    (tmp_path / "readme.txt").write_text("ignored")
    with ImageFolderSource(tmp_path, fps=10.0) as source:
        assert [p.name for p in source.files][:3] == ["frame0.png", "frame1.png", "frame2.png"]
        assert source.files[-1].name == "frame11.png"
        assert source.size == (320, 240)
        frames = list(source)
    assert [f.index for f in frames] == list(range(12))
    assert frames[5].timestamp_s == pytest.approx(0.5)
    assert frames[0].image.shape == (240, 320, 3)


def test_image_folder_tracks(tmp_path: Path) -> None:
    write_images(tmp_path / "seq", 6)
    observations = track_video(tmp_path / "seq", config=PAPER, tracks_csv=tmp_path / "tracks.csv")
    assert len(observations) == 6
    assert all(o.found for o in observations)
    assert observations[-1].right_hand.point_px[0] == pytest.approx(105, abs=2)
    assert (tmp_path / "tracks.csv").read_text().count("\n") == 7


def test_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(VideoSourceError, match="holds no images"):
        ImageFolderSource(tmp_path)


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(VideoSourceError, match="no such folder"):
        ImageFolderSource(tmp_path / "nope")


def test_damaged_image_names_the_file(tmp_path: Path) -> None:
    write_images(tmp_path, 2)
    (tmp_path / "frame2.png").write_bytes(b"not a png")
    with ImageFolderSource(tmp_path) as source, pytest.raises(VideoSourceError, match="frame2.png"):
        list(source)


def test_images_of_different_sizes(tmp_path: Path) -> None:
    write_images(tmp_path, 1)
    cv2.imwrite(str(tmp_path / "frame1.png"), np.zeros((100, 100, 3), np.uint8))
    with ImageFolderSource(tmp_path) as source, pytest.raises(VideoSourceError, match="one size"):
        list(source)


def test_video_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (160, 120))
    assert writer.isOpened()
    for i in range(7):
        writer.write(np.full((120, 160, 3), 10 * i, np.uint8))
    writer.release()
    with VideoFileSource(path) as source:
        assert source.fps == pytest.approx(20.0)
        assert source.size == (160, 120)
        frames = list(source)
    assert len(frames) == 7
    assert frames[-1].timestamp_s == pytest.approx(0.3)


def test_open_source_dispatch(tmp_path: Path) -> None:
    write_images(tmp_path / "seq", 1)
    with open_source(tmp_path / "seq") as source:
        assert isinstance(source, ImageFolderSource)
    with pytest.raises(VideoSourceError, match="no such file"):
        open_source(tmp_path / "clip.mp4")


def test_camera_that_cannot_open() -> None:
    with pytest.raises(VideoSourceError, match=r"camera 97: cannot be opened"):
        CameraSource(97)
    with pytest.raises(VideoSourceError, match="camera -1: camera indices start at 0"):
        CameraSource(-1)


@pytest.mark.shared
def test_mpeg1_decodes_past_the_wrong_frame_count(shared_data: Path) -> None:
    path = shared_data / "video" / "comprendpas.mpg"
    cap = cv2.VideoCapture(str(path))
    claimed = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    with VideoFileSource(path, threads=1) as source:
        assert source.size == (720, 576)
        count = sum(1 for _ in source)
    assert count == 131 and claimed != count
