"""The simulated avatar's figures on the shared clips and the demo clip: the README's physics table.

Each clip runs through ``retarget run --no-render`` with the defaults (the demo clip, the synthetic
operator, with its own camera set-up), and one row per clip is printed from the ``physics`` block of
its ``summary.json``: hand error of the simulation against the kinematic reference (median / p95),
joint tracking RMS, the deepest simulated penetration, how often the reference itself
interpenetrates, force saturation, the largest force against its limit, and the hand jerk RMS of the
simulation and of the reference. The last column says whether the issue's criteria hold on that
clip (hand error median <= 2 cm and p95 <= 5 cm, penetration <= 5 mm, simulated jerk below the
reference's, no force beyond its limit).

    python scripts/eval_physics.py [--data ../shared/data/video] [--clips a.mp4 ...] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from retarget.config import RunConfig  # noqa: E402
from retarget.physics import PENETRATION_TOLERANCE_M  # noqa: E402
from retarget.run import run  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("RETARGET_SHARED_DATA", REPO.parent / "shared" / "data")) / "video"
CLIPS = (
    "comprendpas.mpg",
    "SOUP.mp4",
    "liveportrait_s20.mp4",
    "head_nodding.mp4",
    "head_stationary.mp4",
    "WolfgangLanger_Pexels.mp4",
    "liveportrait_d9.mp4",
)
DEMO = "demo"
"""The name of the synthetic operator clip in ``--clips``."""


def physics_block(source: Path, out: Path, config: RunConfig) -> dict:
    result = run(source, out, config=config, render=False)
    return result.summary["physics"]


def demo_block(out: Path) -> dict:
    from retarget.demo import run_demo

    return run_demo(out, render=False).result.summary["physics"]


def row(name: str, p: dict) -> str:
    err, pen, sat, jerk = p["hand_error_cm"], p["penetration_mm"], p["force_saturation"], p["hand_jerk_m_s3"]
    sim, ref = jerk["simulated"]["rms"], jerk["reference"]["rms"]
    checks = {
        "error": err["median"] <= 2.0 and err["p95"] <= 5.0,
        "penetration": pen["max"] <= PENETRATION_TOLERANCE_M * 1e3,
        "jerk": sim < ref,
        "force": sat["max_force_over_limit"] <= 1.0,
    }
    failed = [k for k, ok in checks.items() if not ok]
    verdict = "yes" if not failed else "no: " + ", ".join(failed)
    reference = (
        f"{pen['reference_frames_interpenetrating']} / {pen['reference_frames_over_tolerance']} / "
        f"{pen['reference_max']:.1f} mm"
    )
    return (
        f"| {name} | {err['median']:.2f} / {err['p95']:.2f} cm | {p['joint_tracking_rms_deg']:.2f} deg | "
        f"{pen['max']:.2f} mm | {reference} | {sat['fraction']:.4f} | {sat['max_force_over_limit']:.2f} | "
        f"{sim:.1f} / {ref:.1f} m/s^3 | {verdict} |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared clips' folder")
    parser.add_argument(
        "--clips", nargs="+", default=[*CLIPS, DEMO], help=f"clip names in --data, or {DEMO!r}"
    )
    parser.add_argument("--out", type=Path, help="keep the run folders here (default: a temporary folder)")
    args = parser.parse_args(argv)
    clips = [c for c in args.clips if c == DEMO or (args.data / c).is_file()]
    missing = sorted(set(args.clips) - set(clips))
    if missing:
        print(f"not found in {args.data}: {', '.join(missing)}", file=sys.stderr)
    if not clips:
        return 2
    print(f"# retarget run --no-render, defaults, physics on; {time.strftime('%Y-%m-%d %H:%M')}")
    print(
        "| clip | hand error median / p95 | joint RMS | simulated max penetration | reference: frames "
        "interpenetrating / > 5 mm / deepest | saturation | max force / limit | hand jerk RMS, "
        "simulated / reference | criteria met |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        for name in clips:
            out = root / Path(name).stem
            t0 = time.perf_counter()
            block = demo_block(out) if name == DEMO else physics_block(args.data / name, out, RunConfig())
            print(row(name, block), flush=True)
            print(f"  {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
