"""The tracker on the MuJoCo synthetic operator against its ground truth (issue 3's synthetic tests).

The clip (``retarget.synthetic.render_synthetic_operator``: 640x480, 25 fps, the paper's camera 0.4 m
above the head looking 30 degrees down) is rendered once per module; its script is rest, wave,
point_left, hand_to_face, head_turns, head_nods, hands_cross, away (nobody in view), rest. The
figure has bare forearms, so each hand blob is forearm + hand; the ground truth hand point is the
centroid of the visible hand (palm, fingers, thumb), the head angles are the neck's torsion and tilt.

Only the test uses MuJoCo (to make the clip); the tracker never imports it. On a failure, annotated
frames of the frames concerned are written to the test's tmp_path.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from tracking import Observation, TargetState, Tracker, TrackerStatus, VideoFileSource, draw_overlay

HAND_MEDIAN_PX = 3.0  # hand point vs. the visible hand's centroid, TRACKED frames
HAND_P95_PX = 8.0
MIN_VISIBLE_HAND_PX = 150  # frames whose hand shows fewer pixels are not scored
MIN_TRACKED_FRACTION = 0.90  # of the scored frames, the hand is TRACKED on at least this share
MIN_ANGLE_CORR = 0.9  # turn (nick) vs. the neck's torsion (tilt) over head_turns (head_nods)
MAX_CROSS_TALK_DEG = 5.0  # turn during head_nods, nick during head_turns (the nods are 15 deg)
MAX_REST_DEG = 1.0  # turn and nick during rest
HAND_ON_FACE_MAX_PX = 30.0  # hand_to_face: the right hand point stays this close to the right hand
RESTART_FRAMES = 5  # after away: tracking again within this many frames of the person's return
RESTART_HAND_PX = 8.0  # ... with each hand point this close to its own hand
AWAY_GRACE_FRAMES = 5  # during away: the head may be PREDICTED this many frames, then nobody


@dataclass(frozen=True)
class OperatorRun:
    """The tracked clip and its ground truth, one entry per frame."""

    video: Path
    observations: list[Observation]
    segment: npt.NDArray[np.str_]
    present: npt.NDArray[np.bool_]
    hand_px: dict[str, npt.NDArray[np.float64]]  # (n, 2) visible hand centroid [px], NaN if hidden
    hand_area_px: dict[str, npt.NDArray[np.float64]]  # visible hand pixels
    turn_deg: npt.NDArray[np.float64]
    nick_deg: npt.NDArray[np.float64]

    def frames(self, name: str) -> npt.NDArray[np.intp]:
        """Indices of the frames of a script segment."""
        return np.flatnonzero(self.segment == name)

    def track(self, name: str) -> npt.NDArray[np.float64]:
        """(n,) the tracker's ``turn_deg`` or ``nick_deg``."""
        return np.array([getattr(o, name) for o in self.observations])

    def point(self, side: str) -> npt.NDArray[np.float64]:
        """(n, 2) the tracker's hand point [px] (NaN when LOST)."""
        return np.array([o.hand(side).point_px for o in self.observations])

    def state(self, side: str) -> list[TargetState]:
        return [o.hand(side).state for o in self.observations]


def _cell(value: str) -> float:
    return float(value) if value != "" else math.nan


@pytest.fixture(scope="module")
def operator(synthetic_clip) -> OperatorRun:  # noqa: ANN001 - the session's SyntheticClip
    clip = synthetic_clip
    with clip.ground_truth.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    tracker = Tracker()
    with VideoFileSource(clip.video) as source:
        observations = [tracker.process(frame.image, frame.timestamp_s) for frame in source]
    assert len(observations) == len(rows) == clip.frames
    return OperatorRun(
        video=clip.video,
        observations=observations,
        segment=np.array([r["segment"] for r in rows]),
        present=np.array([r["present"] == "1" for r in rows]),
        hand_px={
            side: np.array([[_cell(r[f"{side}_hand_x"]), _cell(r[f"{side}_hand_y"])] for r in rows])
            for side in ("right", "left")
        },
        hand_area_px={
            side: np.array([_cell(r[f"{side}_hand_area_px"]) for r in rows]) for side in ("right", "left")
        },
        turn_deg=np.array([_cell(r["turn_deg"]) for r in rows]),
        nick_deg=np.array([_cell(r["nick_deg"]) for r in rows]),
    )


def save_evidence(run: OperatorRun, frames: npt.ArrayLike, folder: Path) -> Path:
    """Annotated frames (tracker overlay, ground-truth hands as white dots) for a failure message."""
    wanted = {int(i) for i in np.atleast_1d(frames)[:40]}
    tracker = Tracker()
    with VideoFileSource(run.video) as source:
        for frame in source:
            obs = tracker.process(frame.image, frame.timestamp_s)
            if frame.index in wanted:
                image = draw_overlay(frame.image, obs, tracker.debug)
                for side in ("right", "left"):
                    x, y = run.hand_px[side][frame.index]
                    if math.isfinite(x):
                        cv2.circle(image, (round(x), round(y)), 3, (255, 255, 255), -1)
                cv2.imwrite(str(folder / f"{frame.index:04d}.png"), image)
    return folder


# ------------------------------------------------------------------------------ hands
@pytest.mark.parametrize("side", ["right", "left"])
def test_hand_points_are_the_visible_hand_centroid(operator: OperatorRun, side: str, tmp_path: Path) -> None:
    scored = operator.present & (operator.hand_area_px[side] >= MIN_VISIBLE_HAND_PX)
    tracked = scored & np.array([s is TargetState.TRACKED for s in operator.state(side)])
    fraction = tracked.sum() / scored.sum()
    error = np.linalg.norm(operator.point(side) - operator.hand_px[side], axis=1)[tracked]
    median, p95 = float(np.median(error)), float(np.percentile(error, 95))
    summary = (
        f"{side}: TRACKED on {fraction:.1%} of {scored.sum()} frames, "
        f"median {median:.2f} px, p95 {p95:.2f} px"
    )
    if fraction < MIN_TRACKED_FRACTION or median > HAND_MEDIAN_PX or p95 > HAND_P95_PX:
        worst = sorted(np.flatnonzero(tracked)[np.argsort(-error)[:20]].tolist())
        pytest.fail(f"{summary}; worst frames {worst} in {save_evidence(operator, worst, tmp_path)}")


def test_hand_on_the_face_keeps_both_identities(operator: OperatorRun, tmp_path: Path) -> None:
    """hand_to_face: the right hand is never lost nor put on the left hand; the head is kept."""
    frames = operator.frames("hand_to_face")
    right, left = operator.point("right"), operator.point("left")
    states = operator.state("right")
    bad = []
    for i in frames:
        obs = operator.observations[i]
        own = math.dist(right[i], operator.hand_px["right"][i])
        other = math.dist(right[i], operator.hand_px["left"][i])
        if states[i] is TargetState.LOST or not own < other or own > HAND_ON_FACE_MAX_PX:
            bad.append((int(i), states[i].value, round(own, 1)))
        elif obs.head.state is TargetState.LOST or obs.left_hand.state is not TargetState.TRACKED:
            bad.append((int(i), "head or left hand lost", round(own, 1)))
        elif math.dist(left[i], operator.hand_px["left"][i]) > HAND_P95_PX:
            bad.append((int(i), "left hand moved", round(math.dist(left[i], operator.hand_px["left"][i]), 1)))
    assert TargetState.OCCLUDED in {states[i] for i in frames}, "the hand on the face was never flagged"
    if bad:
        pytest.fail(f"{bad[:10]}; see {save_evidence(operator, [b[0] for b in bad], tmp_path)}")


# ------------------------------------------------------------------------------ head
def corr(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> float:
    return float(np.corrcoef(a, b)[0, 1])


def test_turn_and_nick_follow_the_neck(operator: OperatorRun) -> None:
    turns, nods = operator.frames("head_turns"), operator.frames("head_nods")
    turn, nick = operator.track("turn_deg"), operator.track("nick_deg")
    turn_corr = corr(turn[turns], operator.turn_deg[turns])
    nick_corr = corr(nick[nods], operator.nick_deg[nods])
    assert turn_corr >= MIN_ANGLE_CORR, f"turn vs. neck torsion over head_turns: r = {turn_corr:.3f}"
    assert nick_corr >= MIN_ANGLE_CORR, f"nick vs. neck tilt over head_nods: r = {nick_corr:.3f}"


def test_turn_and_nick_do_not_leak_into_each_other(operator: OperatorRun) -> None:
    """A nod gives little turn, a turn little nick (the camera above couples them a little)."""
    turn, nick = operator.track("turn_deg"), operator.track("nick_deg")
    turn_in_nods = np.abs(turn[operator.frames("head_nods")]).max()
    nick_in_turns = np.abs(nick[operator.frames("head_turns")]).max()
    assert turn_in_nods <= MAX_CROSS_TALK_DEG, f"|turn| during head_nods up to {turn_in_nods:.1f} deg"
    assert nick_in_turns <= MAX_CROSS_TALK_DEG, f"|nick| during head_turns up to {nick_in_turns:.1f} deg"
    rest = operator.frames("rest")
    rest_max = max(np.abs(turn[rest]).max(), np.abs(nick[rest]).max())
    assert rest_max <= MAX_REST_DEG, f"|turn| or |nick| during rest up to {rest_max:.2f} deg"


# ------------------------------------------------------------------------------ leaving and returning
def test_nobody_is_invented_while_the_person_is_away(operator: OperatorRun) -> None:
    away = operator.frames("away")
    assert not operator.present[away].any()
    for i in away[AWAY_GRACE_FRAMES:]:
        obs = operator.observations[i]
        assert obs.status is TrackerStatus.SEARCHING, f"frame {i}: {obs.status.value}"
        assert obs.head.state is TargetState.LOST
        assert obs.right_hand.state is TargetState.LOST and obs.left_hand.state is TargetState.LOST


def test_tracking_restarts_by_itself_with_right_and_left(operator: OperatorRun, tmp_path: Path) -> None:
    back = int(operator.frames("away")[-1]) + 1
    after = range(back, len(operator.observations))
    first = next((i for i in after if operator.observations[i].found), None)
    assert first is not None and first - back < RESTART_FRAMES, f"restarted at frame {first}, back at {back}"
    for i in range(back + RESTART_FRAMES, len(operator.observations)):
        for side in ("right", "left"):
            hand = operator.observations[i].hand(side)
            error = math.dist(hand.point_px, operator.hand_px[side][i])
            if hand.state is not TargetState.TRACKED or not error <= RESTART_HAND_PX:
                folder = save_evidence(operator, [i], tmp_path)
                pytest.fail(f"frame {i}: {side} hand {hand.state.value}, {error:.1f} px off; see {folder}")
