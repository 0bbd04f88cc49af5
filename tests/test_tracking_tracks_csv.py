"""tracks.csv: header, empty cells, round trip, atomic writes, clear parse errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from tracking import (
    TRACKS_HEADER,
    Box,
    FaceStatus,
    HandObservation,
    HeadObservation,
    Observation,
    TargetState,
    TrackerStatus,
    TracksFormatError,
    read_tracks_csv,
    write_tracks_csv,
)

POSITION_TOL_PX = 0.01  # two decimals are written
ANGLE_TOL_DEG = 0.001


def observations() -> list[Observation]:
    tracked = Observation(
        frame_index=0,
        timestamp_s=0.0,
        status=TrackerStatus.TRACKING,
        head=HeadObservation(Box(10, 20, 60, 90), (35.25, 55.5), TargetState.TRACKED),
        right_hand=HandObservation((100.123, 200.456), Box(90, 190, 110, 210), 1.0, TargetState.TRACKED),
        left_hand=HandObservation(state=TargetState.LOST),
        turn_deg=3.25,
        nick_deg=-1.5,
    )
    occluded = Observation(
        frame_index=1,
        timestamp_s=0.04,
        status=TrackerStatus.TRACKING,
        head=HeadObservation(Box(10, 20, 60, 90), (36.0, 55.0), TargetState.OCCLUDED),
        right_hand=HandObservation((40.0, 50.0), Box(30, 40, 50, 60), 0.4, TargetState.OCCLUDED),
        left_hand=HandObservation((300.0, 210.0), Box(290, 200, 310, 220), 0.3, TargetState.PREDICTED),
        turn_deg=2.0,
        nick_deg=0.0,
    )
    searching = Observation(frame_index=2, timestamp_s=0.08)
    return [tracked, occluded, searching]


def test_header_and_empty_cells(tmp_path: Path) -> None:
    path = write_tracks_csv(tmp_path / "tracks.csv", observations())
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(TRACKS_HEADER)
    assert lines[0].startswith(
        "frame,time_s,head_x,head_y,right_hand_x,right_hand_y,left_hand_x,left_hand_y,turn_deg,nick_deg"
    )
    assert lines[1].split(",")[6:8] == ["", ""]  # the lost left hand
    assert lines[1].endswith("tracked,lost,tracked,no_face")
    assert lines[3] == "2,0.080000,,,,,,,,,lost,lost,lost,no_face"  # nothing known while searching


def test_face_status_round_trips_and_old_files_still_read(tmp_path: Path) -> None:
    obs = [dataclasses.replace(o, face_status=FaceStatus.TOO_DARK) for o in observations()]
    rows = read_tracks_csv(write_tracks_csv(tmp_path / "tracks.csv", obs))
    assert [r.face_status for r in rows] == [FaceStatus.TOO_DARK] * 3
    old = tmp_path / "old.csv"  # 12 columns, as written before the face detector
    lines = (tmp_path / "tracks.csv").read_text().splitlines()
    old.write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")
    rows = read_tracks_csv(old)
    assert [r.face_status for r in rows] == [FaceStatus.UNCHECKED, FaceStatus.UNCHECKED, FaceStatus.NO_FACE]
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], lines[1].rsplit(",", 1)[0] + ",cross_eyed"]) + "\n")
    with pytest.raises(
        TracksFormatError, match=r"bad.csv:2: column 'face_status': unknown status 'cross_eyed'"
    ):
        read_tracks_csv(bad)


def test_round_trip(tmp_path: Path) -> None:
    obs = observations()
    rows = read_tracks_csv(write_tracks_csv(tmp_path / "tracks.csv", obs))
    assert [r.frame for r in rows] == [0, 1, 2]
    first = rows[0]
    assert first.right_hand_x == pytest.approx(100.12, abs=POSITION_TOL_PX)
    assert first.head_y == pytest.approx(55.5, abs=POSITION_TOL_PX)
    assert first.turn_deg == pytest.approx(3.25, abs=ANGLE_TOL_DEG)
    assert math.isnan(first.left_hand_x)
    assert rows[1].left_hand_state is TargetState.PREDICTED
    assert rows[1].head_state is TargetState.OCCLUDED
    assert math.isnan(rows[2].turn_deg)
    again = read_tracks_csv(write_tracks_csv(tmp_path / "again.csv", rows))
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "tracks.csv").read_text()
    assert len(again) == 3


def test_write_is_atomic_and_replaces(tmp_path: Path) -> None:
    path = tmp_path / "tracks.csv"
    path.write_text("old content\n")
    write_tracks_csv(path, observations())
    assert path.read_text().startswith("frame,")
    assert [p.name for p in tmp_path.iterdir()] == ["tracks.csv"]  # no temporary left behind


def test_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "tracks.csv"
    path.write_text("old content\n")

    def broken():
        yield observations()[0]
        raise RuntimeError("camera unplugged")

    with pytest.raises(RuntimeError, match="unplugged"):
        write_tracks_csv(path, broken())
    assert path.read_text() == "old content\n"
    assert [p.name for p in tmp_path.iterdir()] == ["tracks.csv"]


def test_bad_header_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "tracks.csv"
    path.write_text("frame,time\n0,0\n")
    with pytest.raises(TracksFormatError, match=r"tracks.csv:1: expected the header frame,time_s"):
        read_tracks_csv(path)


def test_bad_cells_are_reported_with_the_line(tmp_path: Path) -> None:
    path = write_tracks_csv(tmp_path / "tracks.csv", observations())
    lines = path.read_text().splitlines()
    lines[2] = lines[2].replace("occluded", "hidden", 1)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TracksFormatError, match=r":3: column 'right_hand_state': unknown state 'hidden'"):
        read_tracks_csv(path)
    lines[2] = "x" + lines[2][1:]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TracksFormatError, match=r":3: column 'frame': expected an integer"):
        read_tracks_csv(path)


def test_missing_file_is_reported(tmp_path: Path) -> None:
    with pytest.raises(TracksFormatError, match="cannot be read"):
        read_tracks_csv(tmp_path / "nope.csv")
