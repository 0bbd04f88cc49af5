"""Bandwidth of the shared real clips: FBA stream vs VMC vs H.264 video, as a table.

Usage: python scripts/bench_bandwidth.py [--data ../shared/data] [--quant-scale 1 4 8]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from retarget.avatar import load_avatar
from retarget.fba import read_fba
from retarget.net.bandwidth import fba_stream_rate, h264_rate, vmc_rate

TARGET_KBIT_S = 2.0


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--quant-scale", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--vreng-clips", type=int, default=5, help="how many VREng bap_2020 clips")
    args = parser.parse_args(argv)
    avatar = load_avatar()
    clips = [("comprendpas.bap", read_fba(args.data / "video" / "comprendpas.bap"), None)]
    for path in sorted((args.data / "fba" / "vreng" / "bap_2020").glob("*.bap"))[: args.vreng_clips]:
        clips.append((f"vreng/{path.name}", read_fba(path), None))
    for path in sorted((args.data / "fba" / "xface").glob("*.fap")):
        clips.append((f"xface/{path.name}", None, read_fba(path)))
    scales = args.quant_scale
    head = f"{'clip':24s} {'fps':>5s} " + " ".join(f"{'FBA q' + str(s):>8s}" for s in scales)
    print(head + f" {'FBA+UDP':>8s} {'VMC':>8s}   [kbit/s payload; FBA+UDP = q1 with IPv4/UDP headers]")
    for name, bap, fap in clips:
        fps = (bap or fap).fps
        rates = [fba_stream_rate(bap, fap, quant_scale=s) for s in scales]
        vmc = vmc_rate(avatar, bap, fap)
        cells = " ".join(f"{r.kbit_s:8.2f}" for r in rates)
        print(f"{name:24s} {fps:5.1f} {cells} {rates[0].wire_kbit_s:8.2f} {vmc.kbit_s:8.1f}")
    video = args.data / "video" / "comprendpas.mpg"
    if video.exists():
        h264 = h264_rate(video)
        print(
            f"\nH.264 crf 23 of {video.name}: {h264.kbit_s:.1f} kbit/s "
            f"({h264.payload_bytes} bytes, {h264.duration_s:.2f} s)"
        )
    bap, fap = (
        read_fba(args.data / "video" / "comprendpas.bap"),
        read_fba(args.data / "fba" / "xface" / "joy.fap"),
    )
    both = fba_stream_rate(dataclasses.replace(bap, fps=25.0), fap)
    verdict = "met" if both.kbit_s < TARGET_KBIT_S else "NOT met"
    print(
        f"BAP (comprendpas at 25 fps) + FAP (joy) in one stream: {both.kbit_s:.2f} kbit/s; "
        f"target < {TARGET_KBIT_S} kbit/s {verdict}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
