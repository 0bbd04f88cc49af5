"""Score the tracker against MediaPipe Holistic's tracks of the shared clips, and on the HaGRID stills.

For every clip with a reference in ``<data>/reference/mediapipe/<clip>.mp.json`` the clip is tracked
(or its ``tracks.csv`` is read from ``--tracks DIR/<clip>/tracks.csv``, e.g. the run folders of
``retarget run``) and one table is printed: head recall, false-positive rate and error (% of frame
height), and per hand coverage, error and ghost rate (:mod:`tracking.evaluation`).

``--hagrid`` also feeds each box of ``images/hagrid_samples.jpg`` (cut by
``reference/mediapipe/hagrid_samples.tiles.json``) to a fresh tracker as a still repeated for
``--still-frames`` frames, and reports per box whether the head point lands inside MediaPipe's face box.

    python scripts/eval_tracking.py [--data ../shared/data] [--clips a.mp4 b.mpg] [--hagrid]
                                    [--config tracker.toml] [--out out/eval] [--json scores.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from tracking import Tracker, TrackerConfig, VideoFileSource, read_tracks_csv, write_tracks_csv
from tracking.evaluation import ClipScore, read_reference, score_clip

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data"

FACE_ONLY = ("single_face", "liveportrait_d9", "head_nodding", "head_stationary", "WolfgangLanger_Pexels")
NO_FACE = ("no_face", "asl_hand.25fps")


def clip_videos(data: Path) -> dict[str, Path]:
    """The shared clips that have a reference track, by name."""
    videos = {}
    for ref in sorted((data / "reference" / "mediapipe").glob("*.mp.json")):
        name = ref.name[: -len(".mp.json")]
        for suffix in (".mp4", ".mpg"):
            video = data / "video" / f"{name}{suffix}"
            if video.exists():
                videos[name] = video
    return videos


def track(video: Path, config: TrackerConfig, out: Path) -> tuple[Path, int, float]:
    """Track a clip into ``out/tracks.csv``; returns the file, the frame height and ms per frame."""
    tracker = Tracker(config)
    observations = []
    height = 0
    spent = 0.0
    with VideoFileSource(video) as source:
        for frame in source:
            height = frame.image.shape[0]
            t0 = time.perf_counter()
            observations.append(tracker.process(frame.image, frame.timestamp_s))
            spent += time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    path = write_tracks_csv(out / "tracks.csv", observations)
    return path, height, spent / max(len(observations), 1) * 1e3


def _pct(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:.0f}%"


def _err(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.1f}"


def table(scores: dict[str, ClipScore]) -> str:
    """The Markdown table of the clip scores."""
    lines = [
        "| clip | frames | head recall | head FP | head err % | R cover | R err % | R ghost "
        "| L cover | L err % | L ghost |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, s in scores.items():
        cells = [
            name,
            str(s.frames),
            _pct(s.head.recall),
            _pct(s.head.false_positive_rate),
            _err(s.head.error_pct),
        ]
        for side in ("right", "left"):
            h = s.hands[side]
            cells += [_pct(h.coverage), _err(h.error_pct), _pct(h.ghost_rate)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def hagrid(data: Path, config: TrackerConfig, still_frames: int) -> list[dict]:
    """Per box of the HaGRID montage: the head point and whether it is inside the reference face box."""
    image = cv2.imread(str(data / "images" / "hagrid_samples.jpg"), cv2.IMREAD_COLOR)
    tiles = json.loads((data / "reference" / "mediapipe" / "hagrid_samples.tiles.json").read_text())["tiles"]
    results = []
    for k, tile in enumerate(tiles):
        x0, y0, x1, y1 = (int(round(v)) for v in tile["box_xyxy"])
        still = np.ascontiguousarray(image[y0:y1, x0:x1])
        tracker = Tracker(config)
        obs = None
        for i in range(still_frames):
            obs = tracker.process(still, i / 25.0)
        assert obs is not None
        head = obs.head.face_center_px if obs.found else (math.nan, math.nan)
        face = tile.get("face_box_xywh")
        inside = None
        if face is not None:
            fx, fy, fw, fh = face
            fx, fy = fx - x0, fy - y0
            inside = bool(fx <= head[0] <= fx + fw and fy <= head[1] <= fy + fh)
        results.append(
            {
                "box": k,
                "size": [x1 - x0, y1 - y0],
                "face_px": None if face is None else round(float(face[2])),
                "head": None if not math.isfinite(head[0]) else [round(head[0], 1), round(head[1], 1)],
                "inside": inside,
            }
        )
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    parser.add_argument("--clips", nargs="*", help="clip names (default: every clip with a reference)")
    parser.add_argument("--tracks", type=Path, help="read DIR/<clip>/tracks.csv instead of tracking")
    parser.add_argument("--config", type=Path, help="tracker settings (TOML)")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "eval", help="where tracks.csv go")
    parser.add_argument("--hagrid", action="store_true", help="also score the HaGRID stills")
    parser.add_argument("--still-frames", type=int, default=10, help="frames each still is shown")
    parser.add_argument("--json", type=Path, help="also write the scores as JSON")
    args = parser.parse_args(argv)
    if not (args.data / "reference" / "mediapipe").is_dir():
        print(f"no reference tracks under {args.data}/reference/mediapipe", file=sys.stderr)
        return 2
    config = TrackerConfig.from_toml(args.config) if args.config else TrackerConfig()
    videos = clip_videos(args.data)
    names = [Path(c).stem if c.endswith((".mp4", ".mpg")) else c for c in args.clips or videos]
    unknown = [n for n in names if n not in videos]
    if unknown:
        print(f"no clip with a reference: {unknown}; known: {sorted(videos)}", file=sys.stderr)
        return 2
    scores: dict[str, ClipScore] = {}
    speed: dict[str, float] = {}
    for name in names:
        ref = read_reference(args.data / "reference" / "mediapipe" / f"{name}.mp.json")
        if args.tracks is not None:
            path = args.tracks / name / "tracks.csv"
            with VideoFileSource(videos[name]) as source:
                height = source.size[1]
        else:
            path, height, speed[name] = track(videos[name], config, args.out / name)
        scores[name] = score_clip(read_tracks_csv(path), ref, height)
        print(f"{name}: done", file=sys.stderr)
    print(table(scores))
    if speed:
        print(
            "\ntracking ms per frame (mean, this run): " + ", ".join(f"{k} {v:.2f}" for k, v in speed.items())
        )
    payload: dict = {"clips": {k: asdict(v) for k, v in scores.items()}}
    if args.hagrid:
        boxes = hagrid(args.data, config, args.still_frames)
        judged = [b for b in boxes if b["inside"] is not None]
        hits = sum(bool(b["inside"]) for b in judged)
        print(f"\nHaGRID stills: head inside the reference face box in {hits} of {len(judged)} boxes")
        print("| box | size | face px | head | inside |\n| ---: | --- | ---: | --- | --- |")
        for b in boxes:
            inside = "-" if b["inside"] is None else ("yes" if b["inside"] else "NO")
            print(f"| {b['box']} | {b['size'][0]}x{b['size'][1]} | {b['face_px']} | {b['head']} | {inside} |")
        payload["hagrid"] = boxes
    if args.json is not None:
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
