"""``retarget demo``: the whole pipeline on the built-in synthetic operator, scored against truth.

1. Render the synthetic operator clip and its ground truth (:mod:`retarget.synthetic`).
2. Run ``retarget run`` on it with the camera set-up of that clip.
3. Compare the avatar with the ground truth: hand positions [cm] and head angles [deg].
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retarget.avatar import HAND_POINT_SITES, load_avatar
from retarget.config import RunConfig
from retarget.run import RunResult, run
from retarget.synthetic import SyntheticClip, render_synthetic_operator, synthetic_camera_config


@dataclass(frozen=True)
class DemoReport:
    """The demo's outputs and scores.

    Attributes:
        clip: the synthetic input clip and its ground truth.
        result: the run's outputs.
        hand_error_cm: per side, (median, p90) distance of the avatar's hand centre from the truth
            over the frames where the person is present and the hand is driven [cm].
        turn_error_deg: (median, p90) absolute head-turn error [deg].
        nick_error_deg: (median, p90) absolute head-nick error [deg].
    """

    clip: SyntheticClip
    result: RunResult
    hand_error_cm: dict[str, tuple[float, float]]
    turn_error_deg: tuple[float, float]
    nick_error_deg: tuple[float, float]


def _stats(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 90))


def run_demo(
    out_dir: str | Path,
    *,
    progress: Callable[[str], None] | None = None,
    render: bool = True,
    clip: SyntheticClip | None = None,
) -> DemoReport:
    """Make the synthetic clip in ``out_dir/input``, run the pipeline into ``out_dir``, score it.

    ``clip``: a synthetic operator clip already rendered (its defaults) to use instead.
    """
    out = Path(out_dir)
    avatar = load_avatar()
    say = progress or (lambda _line: None)
    if clip is None:
        say("rendering the synthetic operator clip ...")
        clip = render_synthetic_operator(out / "input", avatar=avatar)
    say(f"running the pipeline on {clip.video} ({clip.frames} frames) ...")
    config = RunConfig(camera=synthetic_camera_config(avatar))
    result = run(clip.video, out, config=config, avatar=avatar, render=render, keep_frames=True)
    with open(clip.ground_truth, newline="") as f:
        truth = list(csv.DictReader(f))
    hand_errors: dict[str, list[float]] = {"right": [], "left": []}
    turn_errors, nick_errors = [], []
    poses = result.poses if result.poses is not None else np.empty((0, avatar.model.nq))  # keep_frames
    for pose, qpos, row in zip(result.pose_frames, poses, truth, strict=False):
        if row["present"] != "1":
            continue
        data = avatar.new_data(qpos)
        for side in ("right", "left"):
            if pose.targets[side] is None:
                continue
            true = np.array([float(row[f"{side}_hand_w{c}"]) for c in "xyz"])
            got = avatar.site_position(data, HAND_POINT_SITES[side])
            hand_errors[side].append(float(np.linalg.norm(got - true)) * 100)
        turn, nick = (
            np.degrees(qpos[avatar.joint(f"skullbase_{axis}").qpos_index]) for axis in ("torsion", "tilt")
        )
        turn_errors.append(abs(turn - float(row["turn_deg"])))
        nick_errors.append(abs(nick - float(row["nick_deg"])))
    return DemoReport(
        clip=clip,
        result=result,
        hand_error_cm={side: _stats(v) for side, v in hand_errors.items()},
        turn_error_deg=_stats(turn_errors),
        nick_error_deg=_stats(nick_errors),
    )
