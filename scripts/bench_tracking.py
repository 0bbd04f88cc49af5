"""Benchmark of the vision front end: milliseconds per frame on one CPU core.

For each shared clip and each frame size (native, 640x480, 1280x720 by resizing) it times
decoding (one decoder thread, plus the resize where there is one) and tracking
(``Tracker.process``) frame by frame, and prints median and 90th percentile per frame. Each
configuration runs ``--repeats`` times and the fastest pass is shown, since a shared machine's
timings vary from pass to pass.

    python scripts/bench_tracking.py                 # all clips in ../shared/data/video
    python scripts/bench_tracking.py --max-frames 50 --clips comprendpas.mpg
    python scripts/bench_tracking.py --clips /tmp/operator/operator.mp4   # any clip by its path
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from tracking import Tracker, VideoFileSource, VideoSourceError

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("RETARGET_SHARED_DATA", REPO.parent / "shared" / "data")) / "video"
CLIPS = (
    "comprendpas.mpg",
    "head_nodding.mp4",
    "head_stationary.mp4",
    "WolfgangLanger_Pexels.mp4",
    "SOUP.mp4",
    "single_face.mp4",
    "no_face.mp4",
)
SIZES = {"native": None, "640x480": (640, 480), "1280x720": (1280, 720)}


def bench_clip(path: Path, size: tuple[int, int] | None, max_frames: int | None) -> dict:
    """Decode and track one clip at one size; per-frame times in milliseconds."""
    tracker = Tracker()
    decode_ms, track_ms = [], []
    with VideoFileSource(path, threads=1) as source:
        while max_frames is None or len(decode_ms) < max_frames:
            t0 = time.perf_counter()
            frame = source.read()
            if frame is None:
                break
            image = frame.image
            if size is not None:
                image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
            t1 = time.perf_counter()
            tracker.process(image, frame.timestamp_s)
            t2 = time.perf_counter()
            decode_ms.append((t1 - t0) * 1e3)
            track_ms.append((t2 - t1) * 1e3)
        native = source.size
    decode = np.asarray(decode_ms)
    track = np.asarray(track_ms)
    return {
        "frames": len(decode),
        "size": size or native,
        "decode": decode,
        "track": track,
        "total": decode + track,
    }


def _cell(values: np.ndarray) -> str:
    return f"{np.median(values):6.2f} {np.percentile(values, 90):6.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the clips")
    parser.add_argument(
        "--clips", nargs="*", default=list(CLIPS), help="clip file names in --data, or absolute paths"
    )
    parser.add_argument("--sizes", nargs="*", default=list(SIZES), choices=list(SIZES))
    parser.add_argument("--max-frames", type=int, default=None, help="frames per clip and size")
    parser.add_argument(
        "--repeats", type=int, default=3, help="passes per clip and size; the fastest is shown"
    )
    args = parser.parse_args(argv)

    cv2.setNumThreads(1)
    if not args.data.is_dir():
        print(f"no clips: {args.data} does not exist (it is ../shared/data/video)", file=sys.stderr)
        return 2
    print("# tracking benchmark: one thread (cv2.setNumThreads(1), 1 decoder thread)")
    print(
        f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"OpenCV {cv2.__version__}"
    )
    print(
        f"# ms per frame, median and p90, fastest of {max(args.repeats, 1)} passes (the machine is "
        "shared); decode includes the resize where there is one"
    )
    header = (
        f"{'clip':28s} {'size':>9s} {'frames':>6s} | {'decode':>13s} | {'track':>13s} | {'decode+track':>13s}"
    )
    print(header)
    print("-" * len(header))
    for name in args.clips:
        path = Path(name) if Path(name).is_absolute() else args.data / name
        for label in args.sizes:
            try:
                passes = [
                    bench_clip(path, SIZES[label], args.max_frames) for _ in range(max(args.repeats, 1))
                ]
            except VideoSourceError as err:
                print(f"{name:28s} {label:>9s}  skipped: {err}")
                break
            result = min(passes, key=lambda r: float(np.median(r["total"])))
            w, h = result["size"]
            print(
                f"{name:28s} {f'{w}x{h}':>9s} {result['frames']:6d} | {_cell(result['decode'])} | "
                f"{_cell(result['track'])} | {_cell(result['total'])}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
