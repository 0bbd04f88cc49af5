"""Benchmark: per-stage ms per frame and overall fps of ``retarget run`` on the shared clips.

One core (the process is pinned to CPU 0, OpenCV to one thread). Each clip runs twice in the same
process: without rendering (animation files only) and with the avatar rendered at 640x480 (both
videos written), the simulated avatar on (the default; ``--no-physics`` for the kinematic one). The
``physics`` column is the physics stage (simulation and its measurements), ``files`` the outputs
written frame by frame (BAP/FAP, tracks.csv, the BVH's spool, the plot's series; the same frame
loop as ``retarget run``, :mod:`retarget.frame_loop`), ``render`` both videos. When MediaPipe is
importable (the optional ``bench`` extra, in a separate venv), MediaPipe Holistic runs on the same
frames in the same process: our speed is printed as a ratio to it and the physics stage as a share
of its per-frame time; without it the share is taken against the per-frame time recorded in
``../shared/data/reference/mediapipe/<clip>.mp.json`` and marked "(recorded)".

    .venv/bin/python scripts/bench_pipeline.py [--data ../shared/data/video] [--clips NAME ...]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {0})

import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402

from retarget.config import RunConfig  # noqa: E402
from retarget.run import run  # noqa: E402

cv2.setNumThreads(1)
CLIPS = ("comprendpas.mpg", "head_nodding.mp4", "WolfgangLanger_Pexels.mp4", "SOUP.mp4")
STAGES = ("decode", "track", "map_filter", "ik", "head", "behaviours", "physics", "files", "render")


def recorded_mediapipe_ms(data: Path, clip: str) -> float | None:
    """MediaPipe Holistic's median ms per frame recorded in ../shared/data/reference/mediapipe."""
    path = data.parent / "reference" / "mediapipe" / f"{Path(clip).stem}.mp.json"
    if not path.is_file():
        return None
    return float(json.loads(path.read_text())["ms_per_frame_median"])


def mediapipe_fps(path: Path, max_frames: int) -> float | None:
    """Frames per second of MediaPipe Holistic on the clip (None when MediaPipe is absent)."""
    try:
        import mediapipe as mp
    except ImportError:
        return None
    cap = cv2.VideoCapture(str(path))
    frames = []
    while len(frames) < max_frames:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    with mp.solutions.holistic.Holistic(static_image_mode=False, model_complexity=1) as holistic:
        holistic.process(frames[0])
        t0 = time.perf_counter()
        for frame in frames:
            holistic.process(frame)
        return len(frames) / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared/data/video"
    )
    parser.add_argument("--max-frames", type=int, default=200)
    parser.add_argument("--clips", nargs="+", default=list(CLIPS), help="clip file names in --data")
    parser.add_argument("--no-physics", action="store_true", help="the kinematic avatar (no physics stage)")
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"no clips: {args.data} does not exist (it is ../shared/data/video)", file=sys.stderr)
        return 2
    config = RunConfig()
    if args.no_physics:
        config = dataclasses.replace(config, physics=dataclasses.replace(config.physics, enabled=False))
    physics = "physics off" if args.no_physics else "physics on"
    print(f"# retarget run, one core, {time.strftime('%Y-%m-%d %H:%M')}, {physics}; ms per frame (median)")
    header = f"{'clip':28s} {'mode':10s} {'frames':>6s} " + " ".join(f"{s:>10s}" for s in STAGES)
    print(header + f" {'fps':>7s} {'vs MediaPipe':>13s} {'physics p90':>11s} {'physics/MediaPipe':>24s}")
    for name in args.clips:
        path = args.data / name
        if not path.is_file():
            continue
        mp_fps = mediapipe_fps(path, args.max_frames)
        mp_ms, source = (
            (1e3 / mp_fps, "same run") if mp_fps else (recorded_mediapipe_ms(args.data, name), "recorded")
        )
        for mode, render in (("no render", False), ("640x480", True)):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                result = run(
                    path,
                    out,
                    config=config,
                    render=render,
                    avatar_size=(640, 480),
                    max_frames=args.max_frames,
                )
                wall = time.perf_counter() - t0
            stages = result.summary["stages"]
            cells = " ".join(f"{stages.get(s, {}).get('median_ms', 0.0):10.2f}" for s in STAGES)
            per_frame = sum(stages.get(s, {}).get("median_ms", 0.0) for s in STAGES)
            fps = 1e3 / per_frame
            ratio = f"{fps / mp_fps:12.1f}x" if mp_fps else f"{'n/a':>13s}"
            physics_ms = stages.get("physics", {})
            p90 = f"{physics_ms['p90_ms']:11.2f}" if physics_ms else f"{'-':>11s}"
            share = "-"
            if physics_ms and mp_ms:
                share = f"{100 * physics_ms['median_ms'] / mp_ms:.1f} % of {mp_ms:.1f} ms ({source})"
            print(f"{name:28s} {mode:10s} {result.frames:6d} {cells} {fps:7.1f} {ratio} {p90} {share:>24s}")
            print(f"{'':28s} {'(wall)':10s} {'':6s} whole run incl. files: {result.frames / wall:.1f} fps")
        if mp_fps:
            print(f"{'':28s} {'MediaPipe':10s} Holistic (model_complexity=1): {mp_fps:.1f} fps")
    print("targets: physics <= 3 ms, >= 150 fps without rendering, >= 30 fps with 640x480 rendering")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
