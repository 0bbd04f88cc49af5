"""Benchmark of the vision front end: milliseconds per frame on one CPU core.

For each shared clip and each frame size (native; 640x480 and 1280x720 by resizing each decoded
frame; 640x480 from a copy of the clip re-encoded at that size) it times decoding (one decoder
thread, plus the resize where there is one) and tracking (``Tracker.process``) frame by frame, and
prints median and 90th percentile per frame. The re-encoded copy (H.264, libx264 crf 23, made
with imageio-ffmpeg's ffmpeg before any timing) measures what "640x480 including decoding" means
for a 640x480 video: its decoding, not a decode at another size plus a resize. Each
configuration runs ``--repeats`` times and the fastest pass is shown, since a shared machine's
timings vary from pass to pass.

One core: OpenCV runs one thread (``cv2.setNumThreads(1)``), FFmpeg decodes with one thread, and
the last line prints the process's CPU time over its wall time (at most 1.0 when no second core
was used). ``--cpu N`` also pins the process to CPU ``N`` (Linux); on a shared machine that can be
slower, as the scheduler can no longer move it off a busy core. The resize writes into one reused
buffer, as a capture loop would (the frames are identical to a fresh ``cv2.resize``).

    python scripts/bench_tracking.py                 # all clips in ../shared/data/video
    python scripts/bench_tracking.py --max-frames 50 --clips comprendpas.mpg
    python scripts/bench_tracking.py --clips /tmp/operator/operator.mp4   # any clip by its path
    python -m cProfile -s cumtime scripts/bench_tracking.py --sizes 640x480 --repeats 1
    python scripts/bench_tracking.py --baseline c87989c    # A/B against another commit's tracker

``--baseline REF`` extracts ``tracking/`` of a git commit (``git archive``) as a package of another
name and tracks every decoded frame with both trackers in lockstep (the baseline, then the current
one, on the same frame), so both see the same machine load; it prints median, p90 and mean ms per
frame of each and their ratios. The face detector runs now and then, so the mean and the p90 show
its cost where the median does not.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import platform
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from retarget.exceptions import RenderError
from retarget.render import transcode_h264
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
SIZES = {
    "native": ("native", None),
    "640x480": ("resized", (640, 480)),
    "1280x720": ("resized", (1280, 720)),
    "640x480-h264": ("h264", (640, 480)),
}
"""Per --sizes label: the input (the clip as it is; each decoded frame resized; a copy re-encoded at
that size, decoded with no resize) and the size [px]."""


def encode_copy(path: Path, size: tuple[int, int], folder: Path) -> Path:
    """An H.264 copy of ``path`` at ``size`` (libx264 crf 23, yuv420p), made before timing."""
    out = folder / f"{path.stem}_{size[0]}x{size[1]}.mp4"
    if not out.exists():
        try:
            transcode_h264(path, out, size=size)
        except RenderError as err:
            raise VideoSourceError(path, f"cannot re-encode at {size[0]}x{size[1]}: {err}") from err
    return out


def _decoded(source: VideoFileSource, size: tuple[int, int] | None, max_frames: int | None):  # noqa: ANN202
    """Yield (image, timestamp [s], decode time [s]) per frame, resized to ``size`` when given."""
    resized = None if size is None else np.empty((size[1], size[0], 3), np.uint8)
    count = 0
    while max_frames is None or count < max_frames:
        t0 = time.perf_counter()
        frame = source.read()
        if frame is None:
            return
        image = frame.image
        if resized is not None:
            image = cv2.resize(image, size, dst=resized, interpolation=cv2.INTER_LINEAR)
        count += 1
        yield image, frame.timestamp_s, time.perf_counter() - t0


def bench_clip(path: Path, size: tuple[int, int] | None, max_frames: int | None) -> dict:
    """Decode and track one clip at one size; per-frame times in milliseconds."""
    tracker = Tracker()
    decode_ms, track_ms = [], []
    with VideoFileSource(path, threads=1) as source:
        for image, timestamp_s, decode_s in _decoded(source, size, max_frames):
            t1 = time.perf_counter()
            tracker.process(image, timestamp_s)
            track_ms.append((time.perf_counter() - t1) * 1e3)
            decode_ms.append(decode_s * 1e3)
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


def load_baseline(ref: str, folder: Path):  # noqa: ANN201 - a module
    """``tracking`` as it was at git commit ``ref``, importable as ``tracking_baseline``."""
    tar = subprocess.run(
        ["git", "-C", str(REPO), "archive", ref, "tracking"], check=True, capture_output=True
    )
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as archive:
        archive.extractall(folder, filter="data")
    package = folder / "tracking_baseline"
    (folder / "tracking").rename(package)
    for source in package.glob("*.py"):
        text = re.sub(r"\btracking\.", "tracking_baseline.", source.read_text())
        source.write_text(text.replace("from tracking import", "from tracking_baseline import"))
    sys.path.insert(0, str(folder))
    return importlib.import_module("tracking_baseline")


def bench_ab(path: Path, size: tuple[int, int] | None, max_frames: int | None, baseline) -> dict:  # noqa: ANN001
    """Track each decoded frame with the baseline's tracker, then the current one [ms per frame]."""
    old, new = baseline.Tracker(), Tracker()
    old_ms, new_ms = [], []
    with VideoFileSource(path, threads=1) as source:
        for image, timestamp_s, _ in _decoded(source, size, max_frames):
            t0 = time.perf_counter()
            old.process(image, timestamp_s)
            t1 = time.perf_counter()
            new.process(image, timestamp_s)
            t2 = time.perf_counter()
            old_ms.append((t1 - t0) * 1e3)
            new_ms.append((t2 - t1) * 1e3)
    return {"frames": len(new_ms), "old": np.asarray(old_ms), "new": np.asarray(new_ms)}


def _ab_row(name: str, result: dict) -> str:
    old, new = result["old"], result["new"]
    stats = [(np.median(a), np.percentile(a, 90), a.mean()) for a in (old, new)]
    cells = " | ".join(f"{m:6.2f} {p:6.2f} {a:6.2f}" for m, p, a in stats)
    ratios = " ".join(f"{n / max(o, 1e-9):5.2f}" for o, n in zip(stats[0], stats[1], strict=True))
    return f"{name:28s} {result['frames']:6d} | {cells} | {ratios}"


def _pin_to_one_cpu(cpu: int | None) -> str:
    """Pin this process to one CPU (Linux); returns what was done, for the table's header."""
    if cpu is None:
        return "not pinned"
    if not hasattr(os, "sched_setaffinity"):
        raise OSError("this platform cannot pin a process (no os.sched_setaffinity)")
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise ValueError(f"allowed CPUs are {allowed}")
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"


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
    parser.add_argument(
        "--cpu",
        type=int,
        default=None,
        help="pin the process to this CPU (Linux; default: not pinned)",
    )
    parser.add_argument(
        "--baseline", metavar="REF", help="A/B in lockstep against this git commit's tracking package"
    )
    args = parser.parse_args(argv)

    cv2.setNumThreads(1)
    if not args.data.is_dir() and not all(Path(name).is_absolute() for name in args.clips):
        print(f"no clips: {args.data} does not exist (it is ../shared/data/video)", file=sys.stderr)
        return 2
    try:
        pinned = _pin_to_one_cpu(args.cpu)
    except (OSError, ValueError) as err:
        print(f"cannot pin to CPU {args.cpu}: {err}", file=sys.stderr)
        return 2
    print(f"# tracking benchmark: one OpenCV thread (cv2.setNumThreads(1)), 1 decoder thread, {pinned}")
    print(
        f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"OpenCV {cv2.__version__}, {time.strftime('%Y-%m-%d %H:%M')}, load average "
        + " ".join(f"{v:.2f}" for v in os.getloadavg())
    )
    print(
        f"# ms per frame, median and p90, fastest of {max(args.repeats, 1)} passes (the machine is "
        "shared); decode includes the resize where there is one; input: native, resized per frame, "
        "or h264 (a copy re-encoded at that size)"
    )
    if args.baseline:
        return _main_ab(args)
    header = (
        f"{'clip':28s} {'input':>7s} {'size':>9s} {'frames':>6s} | {'decode':>13s} | {'track':>13s} | "
        f"{'decode+track':>13s}"
    )
    print(header)
    print("-" * len(header))
    wall = cpu = 0.0  # over the timed passes only (not the re-encoding)
    with tempfile.TemporaryDirectory(prefix="bench_tracking_") as scratch:
        for name in args.clips:
            path = Path(name) if Path(name).is_absolute() else args.data / name
            for label in args.sizes:
                kind, size = SIZES[label]
                try:
                    clip = encode_copy(path, size, Path(scratch)) if kind == "h264" else path
                    wall0, cpu0 = time.perf_counter(), time.process_time()
                    passes = [
                        bench_clip(clip, size if kind == "resized" else None, args.max_frames)
                        for _ in range(max(args.repeats, 1))
                    ]
                    wall += time.perf_counter() - wall0
                    cpu += time.process_time() - cpu0
                except VideoSourceError as err:
                    print(f"{name:28s} {kind:>7s} {label:>9s}  skipped: {err}")
                    break
                result = min(passes, key=lambda r: float(np.median(r["total"])))
                w, h = result["size"]
                print(
                    f"{name:28s} {kind:>7s} {f'{w}x{h}':>9s} {result['frames']:6d} | "
                    f"{_cell(result['decode'])} | {_cell(result['track'])} | {_cell(result['total'])}"
                )
    print(f"# process CPU time / wall time: {cpu / max(wall, 1e-9):.2f} (one core: at most 1.00)")
    return 0


def _main_ab(args: argparse.Namespace) -> int:
    """The lockstep A/B table: the baseline commit's tracker against the current one."""
    with tempfile.TemporaryDirectory(prefix="bench_tracking_ab_") as scratch:
        try:
            baseline = load_baseline(args.baseline, Path(scratch))
        except subprocess.CalledProcessError as err:
            print(
                f"cannot extract tracking/ at {args.baseline}: {err.stderr.decode().strip()}", file=sys.stderr
            )
            return 2
        print(f"# A/B in lockstep: tracking at {args.baseline} (baseline) then the working tree, same frames")
        columns = f"{'baseline med p90 mean':>21s} | {'current med p90 mean':>21s}"
        print(f"{'clip':28s} {'frames':>6s} | {columns} | ratio med p90 mean")
        for name in args.clips:
            path = Path(name) if Path(name).is_absolute() else args.data / name
            for label in args.sizes:
                kind, size = SIZES[label]
                if kind == "h264":
                    continue
                try:
                    result = bench_ab(path, size if kind == "resized" else None, args.max_frames, baseline)
                except VideoSourceError as err:
                    print(f"{name:28s} skipped: {err}")
                    break
                print(_ab_row(f"{name} {label}", result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
