"""``retarget demo``: the whole pipeline on the built-in synthetic operator, scored against truth.

1. Render the synthetic operator clip and its ground truth (:mod:`retarget.synthetic`): the
   operator is always the shipped avatar, filmed by the paper's webcam.
2. Run ``retarget run`` on it with the camera set-up of that clip, driving the chosen avatar (the
   shipped one, or any mapped MJCF humanoid: ``--avatar MODEL.xml``).
3. Compare the avatar with the ground truth: hand positions [cm] and head angles [deg]. For another
   avatar the operator's true hand positions are scaled to it first, as the pipeline maps a person
   onto it: ``truth' = face' + size_ratio * (truth - face)``, ``face`` and ``face'`` the operator's
   and the avatar's face centres as their operator cameras see them,
   :attr:`~retarget.avatar.Avatar.size_ratio` the avatar's arm length over the operator's.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.config import RunConfig
from retarget.mapping import avatar_face_centre
from retarget.run import RunResult, run
from retarget.synthetic import SyntheticClip, render_synthetic_operator, synthetic_camera_config

if TYPE_CHECKING:
    from retarget.export.bvh_target import TargetSkeleton

SIDES = ("right", "left")


@dataclass(frozen=True)
class DemoReport:
    """The demo's outputs and scores.

    Attributes:
        clip: the synthetic input clip and its ground truth.
        result: the run's outputs.
        hand_error_cm: per side, (median, p90) distance of the avatar's hand centre from the truth
            (scaled to the avatar) over the frames where the person is present and the hand is
            driven [cm].
        turn_error_deg: (median, p90) absolute head-turn error [deg].
        nick_error_deg: (median, p90) absolute head-nick error [deg].
        segment_hand_error_cm: per segment of the clip's script and side, the median hand error
            [cm] (what an avatar's arms can and cannot follow).
        avatar: the avatar driven.
    """

    clip: SyntheticClip
    result: RunResult
    hand_error_cm: dict[str, tuple[float, float]]
    turn_error_deg: tuple[float, float]
    nick_error_deg: tuple[float, float]
    segment_hand_error_cm: dict[str, dict[str, float]] = field(default_factory=dict)
    avatar: Avatar | None = None


def _stats(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 90))


def scaled_truth(operator: Avatar, avatar: Avatar, truth: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """A true hand position [m] of the operator, scaled onto ``avatar`` (the module docstring's rule)."""
    if avatar is operator:
        return truth
    face, face_avatar = avatar_face_centre(operator), avatar_face_centre(avatar)
    return face_avatar + avatar.size_ratio * (truth - face)


def run_demo(
    out_dir: str | Path,
    *,
    progress: Callable[[str], None] | None = None,
    render: bool = True,
    avatar: Avatar | None = None,
    bvh_skeleton: TargetSkeleton | None = None,
    clip: SyntheticClip | None = None,
) -> DemoReport:
    """Make the synthetic clip in ``out_dir/input``, run the pipeline into ``out_dir``, score it.

    Args:
        out_dir: the run folder.
        progress: called with a line per step.
        render: write the videos.
        avatar: the avatar driven (default: the shipped one, which is also the operator).
        bvh_skeleton: write ``animation.bvh`` on this skeleton (``--bvh-skeleton``).
        clip: a synthetic operator clip already rendered (its defaults) to use instead.
    """
    out = Path(out_dir)
    operator = load_avatar()
    target = avatar or operator
    say = progress or (lambda _line: None)
    if clip is None:
        say("rendering the synthetic operator clip ...")
        clip = render_synthetic_operator(out / "input", avatar=operator)
    say(f"running the pipeline on {clip.video} ({clip.frames} frames) on {target.name} ...")
    config = RunConfig(camera=synthetic_camera_config(operator))
    result = run(
        clip.video,
        out,
        config=config,
        avatar=target,
        render=render,
        keep_frames=True,
        bvh_skeleton=bvh_skeleton,
    )
    with open(clip.ground_truth, newline="") as f:
        truth = list(csv.DictReader(f))
    hand_errors: dict[str, list[float]] = {side: [] for side in SIDES}
    by_segment: dict[str, dict[str, list[float]]] = {}
    turn_errors, nick_errors = [], []
    turn_joints, nick_joints = target.head_joints("turn"), target.head_joints("nick")
    poses = result.poses if result.poses is not None else np.empty((0, target.model.nq))  # keep_frames
    for pose, qpos, row in zip(result.pose_frames, poses, truth, strict=False):
        if row["present"] != "1":
            continue
        data = target.new_data(qpos)
        for side in SIDES:
            if pose.targets[side] is None:
                continue
            true = np.array([float(row[f"{side}_hand_w{c}"]) for c in "xyz"])
            got = target.hand_position(data, side)
            error = float(np.linalg.norm(got - scaled_truth(operator, target, true))) * 100
            hand_errors[side].append(error)
            by_segment.setdefault(row["segment"], {s: [] for s in SIDES})[side].append(error)
        turn = np.degrees(sum(qpos[j.qpos_index] for j in turn_joints))
        nick = np.degrees(sum(qpos[j.qpos_index] for j in nick_joints))
        turn_errors.append(abs(turn - float(row["turn_deg"])))
        nick_errors.append(abs(nick - float(row["nick_deg"])))
    return DemoReport(
        clip=clip,
        result=result,
        hand_error_cm={side: _stats(v) for side, v in hand_errors.items()},
        turn_error_deg=_stats(turn_errors),
        nick_error_deg=_stats(nick_errors),
        segment_hand_error_cm={
            segment: {side: _stats(v)[0] for side, v in sides.items() if v}
            for segment, sides in by_segment.items()
        },
        avatar=target,
    )
