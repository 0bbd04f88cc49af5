"""Speed of the browser client: decoding and rendering in headless Chromium (WebGL on SwiftShader).

``retarget serve`` streams a BAP+FAP take at its frame rate (default: the shipped greeting
gesture, 25 fps, 30 BAPs and 20 FAPs a frame) to the page opened with ``?bench=1``, which then
renders on every animation frame and waits for the GPU after each (``readPixels`` of one pixel),
so the render time is the real cost, not the time to queue commands. Per viewport size it prints
and render scale (the page's ``?scale=``: render resolution / window) it prints
the decode time per packet (receiver, arithmetic decoder, pose), the render time per frame
(forward kinematics, three.js, SwiftShader), their medians and p90s, and whether the two together
fit a 25 fps stream's 40 ms. Needs ``chromium`` and the built client (``make web``).

    python scripts/bench_web.py [--seconds 10] [--sizes 640x480 1280x720] [--scales 1 0.5 auto] [FILES]
"""

from __future__ import annotations

import argparse
import os
import queue
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the tests' DevTools driver
os.environ.setdefault("MUJOCO_GL", "egl")

from web_chromium import CHROMIUM, Chromium  # noqa: E402

from retarget.net.page import WebSite  # noqa: E402
from retarget.serve import serve  # noqa: E402

GESTURES = REPO / "src" / "retarget" / "gestures"
FRAME_BUDGET_MS = 40.0  # a 25 fps stream


def _size(text: str) -> tuple[int, int]:
    width, height = (int(v) for v in text.lower().split("x"))
    return width, height


def _summary(values: list[float]) -> dict[str, float]:
    return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", type=Path, help="a .bap and/or .fap file (default: greeting)")
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring time per size [s]")
    parser.add_argument("--sizes", nargs="+", type=_size, default=[(640, 480), (1280, 720)], help="WxH")
    parser.add_argument(
        "--scales",
        nargs="+",
        default=["1", "0.5", "auto"],
        help="the page's ?scale= options (auto: its default)",
    )
    args = parser.parse_args()
    if CHROMIUM is None:
        print("bench_web: chromium is not installed (apt-get install chromium)", file=sys.stderr)
        return 1
    if not WebSite("/fba").built:
        print("bench_web: the browser client is not built: run `make web` (needs npm)", file=sys.stderr)
        return 1
    files = args.files or [GESTURES / "greeting.bap", GESTURES / "greeting.fap"]
    stop = threading.Event()
    ready: queue.Queue[str] = queue.Queue()
    server = threading.Thread(
        target=serve,
        args=(files, ("127.0.0.1", 0)),
        kwargs={"on_ready": lambda bc: ready.put(bc.page_url), "should_stop": stop.is_set},
        daemon=True,
    )
    server.start()
    url = ready.get(timeout=30)
    rows = []
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
        browser = Chromium(Path(profile), size=args.sizes[0])
        try:
            renderer = None
            for size, scale in ((size, scale) for size in args.sizes for scale in args.scales):
                browser.size = size
                session = browser.open(url + f"?bench=1&overlay=0&scale={scale}")
                browser.wait_for(session, "window.retarget?.state().rendered > 0", "a first render")
                if renderer is None:
                    renderer = browser.evaluate(
                        session,
                        "(() => { const gl = document.getElementById('view').getContext('webgl2');"
                        " const i = gl.getExtension('WEBGL_debug_renderer_info');"
                        " return gl.getParameter(i ? i.UNMASKED_RENDERER_WEBGL : gl.RENDERER); })()",
                    )
                if scale == "auto":
                    time.sleep(3.0)  # let it settle on a resolution
                before = browser.evaluate(session, "window.retarget.state()")
                skip = browser.evaluate(session, "window.retarget.timings()")
                time.sleep(args.seconds)
                state = browser.evaluate(session, "window.retarget.state()")
                every = browser.evaluate(session, "window.retarget.timings()")
                timings = {  # only the measuring window's (the page keeps the last 5000)
                    kind: _summary(every[f"{kind}Ms"][len(skip[f"{kind}Ms"]) :])
                    for kind in ("decode", "render")
                }
                problems = browser.problems(session)
                browser.close_tab(session)
                rendered = state["rendered"] - before["rendered"]
                decoded = state["stats"]["decoded"] - before["stats"]["decoded"]
                if scale == "auto":
                    scale = f"auto ({state['renderScale']:.2g})"
                rows.append((size, scale, decoded, rendered / args.seconds, timings, problems))
        finally:
            browser.close()
            stop.set()
            server.join(10)
    print(f"browser client, headless Chromium {CHROMIUM}; WebGL: {renderer}")
    print(f"stream: {', '.join(p.name for p in files)} served at its frame rate; {args.seconds:g} s per size")
    print("(decode: per packet, receiver + arithmetic decoder + pose;")
    print(" render: per frame, kinematics + three.js + waiting for the GPU)\n")
    print("| viewport | render scale | frames decoded | decode ms median / p90 | render ms median / p90 "
          "| sum ms median / p90 | rendered fps | fits 40 ms |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for (width, height), scale, decoded, fps, t, problems in rows:
        d, r = t["decode"], t["render"]
        total = (d["median"] + r["median"], d["p90"] + r["p90"])
        fits = (
            "yes" if total[1] <= FRAME_BUDGET_MS else ("median only" if total[0] <= FRAME_BUDGET_MS else "no")
        )
        print(
            f"| {width}x{height} | {scale} | {decoded} | {d['median']:.2f} / {d['p90']:.2f} "
            f"| {r['median']:.1f} / {r['p90']:.1f} | {total[0]:.1f} / {total[1]:.1f} | {fps:.1f} | {fits} |"
        )
        for problem in problems:
            print(f"  page problem: {problem}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
