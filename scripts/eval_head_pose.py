"""Head turn and nick of the tracker against MediaPipe face-mesh head pose on the shared clips.

The shared clips have no recorded head angles. MediaPipe's face mesh (the ``bench`` extra:
``pip install -e '.[bench]'`` in a separate venv, see README) gives 468 landmarks in 3D per
frame. Their rotation relative to the clip's median face shape (Kabsch, after centring and scaling)
is the reference: its yaw turned into the tracker's sign (turn > 0 when the person turns to their
own left, the face moving towards image right) and its pitch (> 0 head down). Landmark axes are image
x right, y down, z away from the camera.

For each clip and nick cue (the default, the foreshortening cue for the paper's camera 30 degrees
above, and equation 1, which :meth:`tracking.HeadMotionConfig.for_camera` picks for a frontal
camera), at the clip's own size, scaled uniformly to 1280x720 and stretched to 640x480, it prints
the Pearson correlation of the tracker's turn and nick with the reference. It gives two figures
each: against the reference angle itself, and against the reference passed through the tracker's
own drift pull-back
(``a_i = k a_(i-1) + (r_i - r_(i-1))``), since the tracker cannot see an absolute angle and
pulls it back to the centre on purpose.

    python scripts/eval_head_pose.py                     # the frontal clips in ../shared/data/video
    python scripts/eval_head_pose.py --clips head_nodding.mp4
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from tracking import HeadMotionConfig, Tracker, TrackerConfig, VideoFileSource

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("RETARGET_SHARED_DATA", REPO.parent / "shared" / "data")) / "video"
CLIPS = ("head_nodding.mp4", "head_stationary.mp4", "WolfgangLanger_Pexels.mp4")
SIZES = {"native": None, "1280x720": (1280, 720), "640x480": (640, 480)}
"""Frame sizes per label: the clip as it is, and resized. The default clips are 640x360, so 1280x720
scales them uniformly and 640x480 stretches them vertically by 4/3 (a face 1.33 times too tall)."""


def _kabsch(reference: npt.NDArray[np.float64], current: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotation R (3 x 3) that best maps the centred (n, 3) ``reference`` onto ``current``."""
    u, _, vt = np.linalg.svd(reference.T @ current)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def reference_pose(path: Path) -> npt.NDArray[np.float64]:
    """(n, 2) reference turn and nick [deg] per frame (NaN where MediaPipe found no face)."""
    import mediapipe as mp

    shapes: list[npt.NDArray[np.float64] | None] = []
    with VideoFileSource(path) as source, mp.solutions.face_mesh.FaceMesh(max_num_faces=1) as mesh:
        for frame in source:
            height, width = frame.image.shape[:2]
            found = mesh.process(cv2.cvtColor(frame.image, cv2.COLOR_BGR2RGB)).multi_face_landmarks
            if not found:
                shapes.append(None)
                continue
            points = np.array([[p.x * width, p.y * height, p.z * width] for p in found[0].landmark])
            centred = points - points.mean(axis=0)
            shapes.append(centred / np.sqrt((centred**2).sum()))
    known = [s for s in shapes if s is not None]
    if not known:
        raise SystemExit(f"{path.name}: MediaPipe found no face")
    median = np.median(np.stack(known), axis=0)
    out = np.full((len(shapes), 2), math.nan)
    for i, shape in enumerate(shapes):
        if shape is not None:
            out[i] = turn_and_nick(_kabsch(median, shape))
    return out


def turn_and_nick(rotation: npt.NDArray[np.float64]) -> tuple[float, float]:
    """The tracker's turn and nick [deg] of a head rotation in image axes (x right, y down, z away).

    A turn to the person's left (the face towards image right) is a negative rotation about y; a
    nod down is a positive rotation about x.
    """
    yaw = math.degrees(math.asin(float(np.clip(-rotation[2, 0], -1.0, 1.0))))
    return -yaw, math.degrees(math.atan2(rotation[2, 1], rotation[2, 2]))


def tracked_angles(path: Path, config: TrackerConfig, size: tuple[int, int] | None) -> npt.NDArray:
    """(n, 2) the tracker's turn and nick [deg] per frame."""
    tracker = Tracker(config)
    out = []
    with VideoFileSource(path) as source:
        for frame in source:
            image = frame.image if size is None else cv2.resize(frame.image, size)
            obs = tracker.process(image, frame.timestamp_s)
            out.append((obs.turn_deg, obs.nick_deg))
    return np.asarray(out, np.float64)


def pulled_back(angle: npt.NDArray[np.float64], factor: float) -> npt.NDArray[np.float64]:
    """The angle's frame-to-frame changes integrated with the tracker's pull-back factor."""
    out = np.zeros_like(angle)
    steps = np.nan_to_num(np.diff(angle, prepend=angle[:1]))  # no change across an unknown frame
    for i in range(1, len(angle)):
        out[i] = factor * out[i - 1] + steps[i]
    return out


def correlation(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> float:
    """Pearson correlation over the frames where both are known (NaN when either is constant)."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or a[ok].std() == 0 or b[ok].std() == 0:
        return math.nan
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the clips")
    parser.add_argument("--clips", nargs="*", default=list(CLIPS), help="clip names in --data, or paths")
    args = parser.parse_args(argv)
    try:
        import mediapipe  # noqa: F401
    except ImportError:
        print("needs MediaPipe: pip install -e '.[bench]' in a separate venv (see README)", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    default = HeadMotionConfig()
    cues = {
        "foreshortening (30 deg camera)": default.for_camera(30.0),
        "equation 1 (frontal camera)": default.for_camera(0.0),
    }
    print(f"# head pose against MediaPipe face mesh, {time.strftime('%Y-%m-%d %H:%M')}")
    print("# r = Pearson correlation with the reference; 'pulled back' = the reference through the")
    print("# tracker's own pull-back (turn 0.97, nick 0.94 a frame); sd = standard deviation [deg]")
    header = (
        f"{'clip':26s} {'size':>8s} {'nick cue':31s} | {'turn r':>6s} {'pulled back':>11s} | "
        f"{'nick r':>6s} {'pulled back':>11s} | {'sd turn':>7s} {'sd nick':>7s} | ref sd yaw pitch"
    )
    print(header)
    print("-" * len(header))
    for name in args.clips:
        path = Path(name) if Path(name).is_absolute() else args.data / name
        if not path.is_file():
            print(f"{name:26s} skipped: {path} not found")
            continue
        ref = reference_pose(path)
        for label, size in SIZES.items():
            for cue, head in cues.items():
                ours = tracked_angles(path, TrackerConfig(head_motion=head), size)
                back = (
                    pulled_back(ref[:, 0], head.pullback),
                    pulled_back(ref[:, 1], head.nick_pullback_factor),
                )
                print(
                    f"{path.name:26s} {label:>8s} {cue:31s} | "
                    f"{correlation(ours[:, 0], ref[:, 0]):6.2f} {correlation(ours[:, 0], back[0]):11.2f} | "
                    f"{correlation(ours[:, 1], ref[:, 1]):6.2f} {correlation(ours[:, 1], back[1]):11.2f} | "
                    f"{np.nanstd(ours[:, 0]):7.1f} {np.nanstd(ours[:, 1]):7.1f} | "
                    f"{np.nanstd(ref[:, 0]):6.1f} {np.nanstd(ref[:, 1]):5.1f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
