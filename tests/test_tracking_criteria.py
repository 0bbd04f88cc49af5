"""Issue 12's criteria on the shared clips, against MediaPipe Holistic's tracks (``tracking.evaluation``).

MediaPipe's tracks are a model's output, not ground truth: they say whether a face or a hand is in view
and roughly where. Each clip is tracked once per module with the default tracker (the face detector
and the skin learned from the face).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tracking import Tracker, VideoFileSource, write_tracks_csv
from tracking.evaluation import ClipScore, read_reference, score_clip
from tracking.tracks_csv import read_tracks_csv

pytestmark = pytest.mark.shared

FACE_ONLY = ("single_face.mp4", "liveportrait_d9.mp4", "head_nodding.mp4", "head_stationary.mp4")
MIN_HEAD_RECALL = 0.95
MAX_HEAD_ERROR_PCT = 5.0  # of the frame height
MAX_GHOST_RATE = 0.02
MAX_INVENTED_HEAD_RATE = 0.02
ARMS_MAX_ERROR_PCT = 6.0  # SOUP, comprendpas: median hand error
ARMS_MIN_COVERAGE = 0.90
S20_MIN_COVERAGE = 0.80
S20_MAX_ERROR_PCT = 6.0
HAGRID_MIN_INSIDE = 0.90

_CACHE: dict[str, ClipScore] = {}


def score(shared_data: Path, name: str, tmp_path_factory: pytest.TempPathFactory) -> ClipScore:
    if name not in _CACHE:
        video = shared_data / "video" / name
        tracker = Tracker()
        with VideoFileSource(video) as source:
            observations = [tracker.process(f.image, f.timestamp_s) for f in source]
            height = source.size[1]
        # through tracks.csv, as scripts/eval_tracking.py scores a run folder
        path = write_tracks_csv(tmp_path_factory.mktemp(name.split(".")[0]) / "tracks.csv", observations)
        reference = read_reference(shared_data / "reference" / "mediapipe" / f"{Path(name).stem}.mp.json")
        _CACHE[name] = score_clip(read_tracks_csv(path), reference, height)
    return _CACHE[name]


@pytest.mark.parametrize("name", [*FACE_ONLY, "WolfgangLanger_Pexels.mp4"])
def test_face_only_clips_find_the_head_on_the_face_and_invent_no_hand(
    shared_data: Path, tmp_path_factory: pytest.TempPathFactory, name: str
) -> None:
    s = score(shared_data, name, tmp_path_factory)
    assert s.head.recall >= MIN_HEAD_RECALL, f"head found on {s.head.recall:.0%} of the face frames"
    assert s.head.error_pct <= MAX_HEAD_ERROR_PCT, f"head point {s.head.error_pct:.1f} % of the height off"
    for side, hand in s.hands.items():
        if math.isfinite(hand.ghost_rate):
            assert hand.ghost_rate <= MAX_GHOST_RATE, (
                f"{side} hand reported on {hand.ghost_rate:.0%} without one"
            )


@pytest.mark.parametrize("name", ["no_face.mp4", "asl_hand.25fps.mp4"])
def test_no_head_is_invented(shared_data: Path, tmp_path_factory: pytest.TempPathFactory, name: str) -> None:
    s = score(shared_data, name, tmp_path_factory)
    assert s.head.frames_with_face == 0
    assert s.head.false_positive_rate <= MAX_INVENTED_HEAD_RATE


def _assert_hands(s, min_coverage: float, max_error_pct: float) -> None:  # noqa: ANN001 - a clip score
    """Each hand covers at least ``min_coverage`` of the reference's frames, within ``max_error_pct``."""
    for side, hand in s.hands.items():
        assert hand.coverage >= min_coverage, f"{side}: {hand.coverage:.0%}"
        assert hand.error_pct <= max_error_pct, f"{side}: {hand.error_pct:.1f} %"


def test_comprendpas_hands(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    s = score(shared_data, "comprendpas.mpg", tmp_path_factory)
    _assert_hands(s, ARMS_MIN_COVERAGE, ARMS_MAX_ERROR_PCT)


@pytest.mark.xfail(
    strict=True,
    reason="SOUP's right hand is overexposed to white (luma 251, r = g = 0.33 against the face's r 0.36, "
    "g 0.32): no skin colour to learn or find; the tracker covers it on 0 % of the reference's frames "
    "(the paper's fixed cloud, tuned to pass this clip, took it on 69 % with 20 % error). The left hand: "
    "90 % coverage, 6.2 % error.",
)
def test_soup_hands(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    s = score(shared_data, "SOUP.mp4", tmp_path_factory)
    _assert_hands(s, ARMS_MIN_COVERAGE, ARMS_MAX_ERROR_PCT)


@pytest.mark.xfail(
    strict=True,
    reason="liveportrait_s20: the hands rest on bent bare arms in front of the top; the arm blob's hand end "
    "is ambiguous (the hand is nearer the shoulder than the elbow, in a straight line and along the "
    "region), and both hands often make one blob: median errors 8.8-20 % of the height over the day's "
    "variants (README, Tracking)",
)
def test_liveportrait_s20_hands(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    s = score(shared_data, "liveportrait_s20.mp4", tmp_path_factory)
    _assert_hands(s, S20_MIN_COVERAGE, S20_MAX_ERROR_PCT)


def test_hagrid_heads_land_in_the_face_box(shared_data: Path) -> None:
    """32 people in ordinary rooms, many skin tones: each box fed as a still for ten frames."""
    import cv2

    image = cv2.imread(str(shared_data / "images" / "hagrid_samples.jpg"), cv2.IMREAD_COLOR)
    tiles = json.loads((shared_data / "reference" / "mediapipe" / "hagrid_samples.tiles.json").read_text())
    inside, judged, missed = 0, 0, []
    for k, tile in enumerate(tiles["tiles"]):
        if "face_box_xywh" not in tile:
            continue
        x0, y0, x1, y1 = (int(round(v)) for v in tile["box_xyxy"])
        still = np.ascontiguousarray(image[y0:y1, x0:x1])
        tracker = Tracker()
        for t in range(10):
            obs = tracker.process(still, t / 25.0)
        fx, fy, fw, fh = tile["face_box_xywh"]
        hx, hy = obs.head.face_center_px if obs.found else (math.nan, math.nan)
        judged += 1
        if fx - x0 <= hx <= fx - x0 + fw and fy - y0 <= hy <= fy - y0 + fh:
            inside += 1
        else:
            missed.append(k)
    assert inside >= HAGRID_MIN_INSIDE * judged, f"{inside} of {judged} inside; missed boxes {missed}"
