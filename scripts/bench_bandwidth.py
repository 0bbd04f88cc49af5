"""Bandwidth of the shared real clips: FBA stream vs VMC vs H.264 video, as a table.

Two tables: the stream ``retarget send`` sends (the pipeline run on real videos, BAP plus FAP at
the video's frame rate, with speech for the lips on one), and the real FBA files of other tools.

Usage: python scripts/bench_bandwidth.py [--data ../shared/data] [--quant-scale 1 8] [--max-frames N]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

from retarget.avatar import load_avatar
from retarget.fba import read_fba
from retarget.net.bandwidth import fba_stream_rate, h264_rate, vmc_rate
from retarget.net.codec import DEFAULT_INTRA_INTERVAL, DEFAULT_QUANT_SCALE
from retarget.run import BehaviourLayers, run

#: (video, speech WAV or None) run through the pipeline for the first table.
PIPELINE_CLIPS = (
    ("video/head_nodding.mp4", None),
    ("video/comprendpas.mpg", None),
    ("video/WolfgangLanger_Pexels.mp4", "speech/the_north_wind_and_the_sun.wav"),
)

TARGET_KBIT_S = 2.0


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--quant-scale", type=int, nargs="+", default=[DEFAULT_QUANT_SCALE, 1])
    parser.add_argument("--vreng-clips", type=int, default=5, help="how many VREng bap_2020 clips")
    parser.add_argument(
        "--max-frames",
        type=int,
        default=None,
        help="the pipeline and H.264 rates over the first N frames of each video (smoke tests)",
    )
    args = parser.parse_args(argv)
    avatar = load_avatar()
    print(
        f"FBA stream defaults: quantiser scale {DEFAULT_QUANT_SCALE}, an intra frame every "
        f"{DEFAULT_INTRA_INTERVAL} frames; rates are UDP payload [kbit/s], target < {TARGET_KBIT_S}\n"
    )
    if args.max_frames is not None and args.max_frames < 1:
        parser.error(f"--max-frames must be at least 1, got {args.max_frames}")
    _pipeline_table(args.data, avatar, args.quant_scale, args.max_frames)
    clips = [("comprendpas.bap", read_fba(args.data / "video" / "comprendpas.bap"), None)]
    for path in sorted((args.data / "fba" / "vreng" / "bap_2020").glob("*.bap"))[: args.vreng_clips]:
        clips.append((f"vreng/{path.name}", read_fba(path), None))
    for path in sorted((args.data / "fba" / "xface").glob("*.fap")):
        clips.append((f"xface/{path.name}", None, read_fba(path)))
    scales = args.quant_scale
    head = f"{'clip':24s} {'fps':>5s} {_scale_heads(scales)}"
    print(f"\nreal FBA files of other tools\n{head} {'FBA+UDP':>8s} {'VMC':>8s} [+UDP: default scale]")
    for name, bap, fap in clips:
        fps = (bap or fap).fps  # type: ignore[union-attr]
        default, cells = _rates(bap, fap, scales)
        vmc = vmc_rate(avatar, bap, fap)
        print(f"{name:24s} {fps:5.1f} {cells} {default.wire_kbit_s:8.2f} {vmc.kbit_s:8.1f}")
    video = args.data / "video" / "comprendpas.mpg"
    if video.exists():
        h264 = h264_rate(video, max_frames=args.max_frames)
        print(
            f"\nH.264 crf 23 of {video.name}: {h264.kbit_s:.1f} kbit/s "
            f"({h264.payload_bytes} bytes, {h264.duration_s:.2f} s)"
        )
    bap, fap = (
        read_fba(args.data / "video" / "comprendpas.bap"),
        read_fba(args.data / "fba" / "xface" / "joy.fap"),
    )
    both = fba_stream_rate(dataclasses.replace(bap, fps=25.0), fap)
    print(
        f"worst case: the mocap BAP file (15 fps) played at 25 fps + Xface joy (42 FAPs) in one stream: "
        f"{both.kbit_s:.2f} kbit/s"
    )
    return 0


def _scale_heads(scales: list[int]) -> str:
    return " ".join(f"{'FBA q' + str(s):>8s}" for s in scales)


def _rates(bap, fap, scales: list[int]):  # noqa: ANN001, ANN202 - FbaAnimation | None
    """The stream rate at the default quantiser scale, and the table cells of ``scales``."""
    wanted = dict.fromkeys([DEFAULT_QUANT_SCALE, *scales])  # each scale once, in order
    rates = {s: fba_stream_rate(bap, fap, quant_scale=s) for s in wanted}
    return rates[DEFAULT_QUANT_SCALE], " ".join(f"{rates[s].kbit_s:8.2f}" for s in scales)


def _pipeline_table(data: Path, avatar, scales: list[int], max_frames: int | None) -> None:  # noqa: ANN001
    head = f"{'pipeline stream (retarget send)':40s} {'fps':>5s} {_scale_heads(scales)}"
    print(head + f" {'verdict':>8s} {'VMC':>8s} {'H.264':>8s}  [verdict: default scale]")
    with tempfile.TemporaryDirectory() as tmp:
        for k, (video, speech) in enumerate(PIPELINE_CLIPS):
            if not (data / video).exists():
                print(f"{video}: missing, skipped")
                continue
            layers = BehaviourLayers(avatar, audio=data / speech) if speech else None
            out = run(
                data / video,
                Path(tmp) / str(k),
                render=False,
                avatar=avatar,
                behaviour_layers=layers,
                max_frames=max_frames,
            )
            bap, fap = read_fba(out.out_dir / "animation.bap"), read_fba(out.out_dir / "animation.fap")
            default, cells = _rates(bap, fap, scales)
            verdict = "met" if default.kbit_s < TARGET_KBIT_S else "NOT met"
            name = Path(video).name + (" + speech" if speech else "")
            vmc = vmc_rate(avatar, bap, fap).kbit_s
            h264 = h264_rate(data / video, max_frames=max_frames).kbit_s
            print(f"{name:40s} {bap.fps:5.1f} {cells} {verdict:>8s} {vmc:8.1f} {h264:8.1f}")


if __name__ == "__main__":
    sys.exit(main())
