"""Soak test of the UDP stream: a sender restarting every few seconds, `retarget receive` for hours.

A sender (`retarget.net.FbaSender`) streams a gesture's frames on a loop at its frame rate to a
`retarget receive` child process on loopback; every ``--restart-every`` seconds the sender is closed
and a new one opened (a new random 32-bit stream id, its sequence from 0, an intra frame first). The
receiver's resident memory is sampled from ``/proc/PID/status`` every ``--sample-every`` seconds. At
the end the table says: frames sent, frames the receiver wrote (read back from its
``animation.bap``), the receiver's own counts (lost, dropped, restarts followed), and the RSS at
the first sample, at the end and its growth.

    python scripts/soak_stream.py --duration 3600 --restart-every 10 [--gesture greeting]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from retarget.behaviours.gestures import builtin_gestures
from retarget.fba import read_bap
from retarget.net import FbaSender
from retarget.net.frame import frames_from_animations
from retarget.playback import load_animations

REPO = Path(__file__).resolve().parents[1]


def rss_kb(pid: int) -> int | None:
    """Resident memory of a process [kB] (Linux), or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    match = re.search(r"^VmRSS:\s+(\d+) kB", text, re.M)
    return int(match.group(1)) if match else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="seconds to stream")
    parser.add_argument("--restart-every", type=float, default=10.0, help="sender restart period [s]")
    parser.add_argument("--sample-every", type=float, default=10.0, help="RSS sample period [s]")
    parser.add_argument("--gesture", default="greeting", help="a shipped gesture streamed on a loop")
    parser.add_argument("--port", type=int, default=9123)
    parser.add_argument("--out", type=Path, help="receiver's folder (default: a temporary one)")
    args = parser.parse_args(argv)

    bap, fap = load_animations(builtin_gestures()[args.gesture])
    frames = list(frames_from_animations(bap=bap, fap=fap))
    fps = (bap or fap).fps  # type: ignore[union-attr]
    out = args.out or Path(tempfile.mkdtemp(prefix="soak_"))
    receiver = subprocess.Popen(
        [
            str(Path(sys.executable).parent / "retarget"),
            "receive",
            "--listen",
            f"127.0.0.1:{args.port}",
            "--out",
            str(out),
            "--no-render",
            "--fps",
            str(fps),
            "--idle-timeout",
            "5",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    time.sleep(2.0)  # the receiver binds its port
    samples: list[tuple[float, int]] = []
    sent = restarts = 0
    start = time.monotonic()
    next_restart = start + args.restart_every
    next_sample = start
    sender = FbaSender("127.0.0.1", args.port)
    try:
        while True:
            now = time.monotonic()
            if now - start >= args.duration:
                break
            if now >= next_restart:
                sender.close()
                sender = FbaSender("127.0.0.1", args.port)
                restarts += 1
                next_restart += args.restart_every
            if now >= next_sample:
                rss = rss_kb(receiver.pid)
                if rss is not None:
                    samples.append((now - start, rss))
                    line = f"# {now - start:7.0f} s: sent {sent}, restarts {restarts}, receiver RSS {rss} kB"
                    print(line, flush=True)
                next_sample += args.sample_every
            sender.send(frames[sent % len(frames)])
            sent += 1
            due = start + sent / fps
            time.sleep(max(0.0, due - time.monotonic()))
    finally:
        sender.close()
    report, _ = receiver.communicate(timeout=60)
    written = read_bap(out / "animation.bap").n_frames if (out / "animation.bap").exists() else 0
    print(f"# soak: {args.duration:.0f} s at {fps:g} fps, sender restarted every {args.restart_every:g} s")
    print(f"# receiver: {report.strip().splitlines()[-1] if report.strip() else '(no output)'}")
    print("| sent | restarts | written by the receiver | RSS first [kB] | RSS end [kB] | growth [kB] |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    first = samples[0][1] if samples else 0
    last = samples[-1][1] if samples else 0
    print(f"| {sent} | {restarts} | {written} | {first} | {last} | {last - first} |")
    if samples:
        peak = max(s for _, s in samples)
        print(f"# RSS samples: {len(samples)}, peak {peak} kB")
    return 0 if receiver.returncode == 0 else 1


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    raise SystemExit(main())
