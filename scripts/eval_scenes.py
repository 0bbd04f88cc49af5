"""The synthetic scenes' scorecard: the tracker in other skins, rooms, light and framing.

Renders each condition of :data:`retarget.synthetic_scenes.CONDITIONS` (cached in ``--out``), tracks
it and prints one row per condition: hand error (median px, TRACKED frames in view), coverage while in
view, ghost frames (TRACKED while out of view), head turn and nick correlation, head found. The
criteria (issue 12): hands <= 8 px median, coverage >= 90 % while in view, no ghost hands, turn and
nick r >= 0.8.

    python scripts/eval_scenes.py [--conditions baseline wall_wood ...] [--seed 0] [--out out/scenes]
                                  [--config tracker.toml] [--json scorecard.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from dataclasses import asdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from retarget.synthetic_scenes import CONDITIONS, SceneScore, render_scene, score_scene  # noqa: E402
from tracking import Tracker, TrackerConfig, VideoFileSource  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
HAND_PX, COVERAGE, CORR = 8.0, 0.90, 0.8


def _f(value: float, fmt: str) -> str:
    return "-" if not math.isfinite(value) else format(value, fmt)


def passes(score: SceneScore) -> bool:
    """True when a row meets every criterion (a hand never in view has nothing to meet)."""
    ok = all(g == 0 for g in score.ghost_frames.values())
    for side in ("right", "left"):
        if math.isfinite(score.coverage[side]):
            ok &= score.coverage[side] >= COVERAGE
            ok &= math.isfinite(score.hand_median_px[side]) and score.hand_median_px[side] <= HAND_PX
    return bool(ok and score.turn_r >= CORR and score.nick_r >= CORR)


def table(scores: list[SceneScore]) -> str:
    lines = [
        "| condition | R px | L px | R cover | L cover | ghosts R/L | turn r | nick r | head | pass |",
        "| --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | --- |",
    ]
    for s in scores:
        lines.append(
            f"| {s.name} | {_f(s.hand_median_px['right'], '.1f')} | {_f(s.hand_median_px['left'], '.1f')} "
            f"| {_f(100 * s.coverage['right'], '.0f')}% | {_f(100 * s.coverage['left'], '.0f')}% "
            f"| {s.ghost_frames['right']}/{s.ghost_frames['left']} | {_f(s.turn_r, '.2f')} "
            f"| {_f(s.nick_r, '.2f')} | {_f(100 * s.head_found, '.0f')}% | {'yes' if passes(s) else 'NO'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--conditions", nargs="*", help="condition names (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="draws each condition's exact colours")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "scenes", help="clip cache folder")
    parser.add_argument("--config", type=Path, help="tracker settings (TOML)")
    parser.add_argument("--json", type=Path, help="also write the scorecard as JSON")
    args = parser.parse_args(argv)
    known = {c.name: c for c in CONDITIONS}
    names = args.conditions or list(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown conditions {unknown}; known: {list(known)}", file=sys.stderr)
        return 2
    base = TrackerConfig.from_toml(args.config) if args.config else TrackerConfig()
    scores = []
    for name in names:
        folder = args.out / f"{name}-seed{args.seed}"
        video, truth = folder / "operator.mp4", folder / "ground_truth.csv"
        if not (video.exists() and truth.exists()):
            render_scene(folder, known[name], seed=args.seed)
        # the nick cue for the camera's tilt, as `retarget run` picks it (both cameras look 30 deg down)
        config = dataclasses.replace(base, head_motion=base.head_motion.for_camera(30.0))
        tracker = Tracker(config)
        with VideoFileSource(video) as source:
            observations = [tracker.process(f.image, f.timestamp_s) for f in source]
        scores.append(score_scene(name, observations, truth))
        print(f"{name}: done", file=sys.stderr)
    print(table(scores))
    print(f"\n{sum(passes(s) for s in scores)} of {len(scores)} conditions pass")
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(s) for s in scores], indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
