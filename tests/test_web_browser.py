"""The browser client in a real browser: Debian's headless Chromium (WebGL on SwiftShader), driven
over the DevTools protocol, against the real sender.

- ``retarget send`` on a shared clip, with the page as its WebSocket client and the Python
  receiver on its UDP stream (the same packets): the page decodes >= 95 % of the frames sent, and
  its joint angles match the Python receiver's for the same frames within one quantiser step.
- A raised arm (``retarget serve`` of a frame of the greeting gesture): the hand in the page's
  screenshot is where MuJoCo's renderer draws it, within 3 % of the frame width.
- Bad input: garbage on the socket, the server going away and coming back, avatar documents that
  do not fit the stream or the page, another avatar: a clear status, reconnection, and never an
  uncaught exception or ``console.error`` (the test reads the console).

One Chromium serves the module. Skipped with a reason without ``chromium`` (``.ci/run`` installs
it) or without the built client (``make web``, which needs npm).
"""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest
from net_helpers import WAIT_S
from web_chromium import CHROMIUM, Chromium

from retarget.avatar import load_avatar
from retarget.fba import read_fba, write_bap
from retarget.fba.conversion import animation_to_poses
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import BAPS, FAPS
from retarget.net import (
    FbaEncoder,
    FbaReceiver,
    WebSocketBroadcaster,
    animations_from_frames,
    frames_from_animations,
)
from retarget.net.defaults import DEFAULT_QUANT_SCALE
from retarget.net.page import WebSite
from retarget.render import AvatarRenderer, RenderSettings
from retarget.serve import serve
from retarget.web_avatar import avatar_scene, avatar_scene_json

REPO = Path(__file__).resolve().parents[1]
GESTURES = REPO / "src" / "retarget" / "gestures"
pytestmark = [
    pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)"),
    pytest.mark.skipif(
        not WebSite("/fba").built, reason="the browser client is not built (make web needs npm)"
    ),
]
#: The page's viewport and the Python renderer's frame [px].
SIZE = (640, 480)
#: The hand in the page's screenshot vs MuJoCo's render, as a fraction of the frame width.
HAND_TOLERANCE = 0.03
#: The flat colour the page paints the hand in for finding it in the screenshot (RGB 0-255).
MAGENTA = (255, 0, 255)
HAND_GEOMS = ("r_palm", "r_fingers", "r_thumb")
#: Wait for the page to reach a state [s].
PAGE_WAIT_S = 30.0
#: Where a copy of the README's screenshot goes when RETARGET_WRITE_DOCS is set.
DOCS_SCREENSHOT = REPO / "docs" / "browser_client.png"


@pytest.fixture(scope="module")
def chromium(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Chromium]:
    browser = Chromium(tmp_path_factory.mktemp("profile"), size=SIZE)
    try:
        yield browser
    finally:
        browser.close()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _state(chromium: Chromium, session: str) -> dict:
    return chromium.evaluate(session, "window.retarget.state()")


def _quant_steps(avatar_doc: dict, scale: int) -> dict[str, float]:
    """One quantiser step of each mapped joint [rad or m]: its finest parameter's step x scale."""
    steps: dict[str, float] = {}
    unit = avatar_doc["map"]["bap_unit_rad"]
    for entry in avatar_doc["map"]["bap"]:
        steps[entry["joint"]] = min(BAPS[i - 1].quant_step for i in entry["ids"]) * scale * unit
    for entry in avatar_doc["map"]["fap"]:
        steps[entry["joint"]] = (
            min(FAPS[i - 1].quant_step for i in entry["ids"]) * scale * abs(entry["scale"])
        )
    for entry in avatar_doc["map"]["head"]:
        steps.setdefault(entry["joint"], FAPS[entry["fap"] - 1].quant_step * scale * unit)
    return steps


def test_the_page_decodes_retarget_send_and_matches_the_python_receiver(
    chromium: Chromium, shared_data: Path, tmp_path: Path
) -> None:
    clip = shared_data / "video" / "comprendpas.mpg"
    ws_port = _free_port()
    frames: list = []
    with FbaReceiver("127.0.0.1", 0, buffer_frames=64, max_delay_s=1.0) as udp:
        sender = subprocess.Popen(
            [
                *(sys.executable, "-m", "retarget", "send", str(clip), "--no-render"),
                *(
                    "--out",
                    str(tmp_path / "run"),
                    "--to",
                    f"127.0.0.1:{udp.port}",
                    "--ws",
                    f"127.0.0.1:{ws_port}",
                ),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "MUJOCO_GL": "egl"},
        )
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in sender.stderr], daemon=True).start()  # type: ignore[union-attr]
        deadline = time.monotonic() + PAGE_WAIT_S
        while "waiting up to" not in lines.get(timeout=max(0.1, deadline - time.monotonic())):
            pass  # `send` listens and waits for its first WebSocket client
        # a quarter of the resolution: SwiftShader would take the CPU the sender needs (2 cores here)
        session = chromium.open(f"http://127.0.0.1:{ws_port}/?scale=0.25")
        while sender.poll() is None or udp.buffered():
            frames += udp.poll(0.05)
            assert time.monotonic() < deadline + 60, "retarget send did not finish"
        frames += udp.poll(0.2) + udp.flush()
    out = sender.stdout.read()  # type: ignore[union-attr]
    assert sender.returncode == 0, out + "".join(list(lines.queue))
    sent = int(out.split("sent ")[1].split()[0])
    try:  # TCP loses nothing: every frame should arrive; the criterion is 95 %
        chromium.wait_for(
            session, f"window.retarget.state().stats.decoded >= {sent}", "every frame", timeout_s=10
        )
    except AssertionError as err:
        print(f"\n{err}")
    page = _state(chromium, session)
    recent = chromium.evaluate(session, "window.retarget.recent()")
    problems = chromium.problems(session)
    chromium.close_tab(session)

    decoded_fraction = page["stats"]["decoded"] / sent
    avatar = load_avatar()
    doc = avatar_scene(avatar)
    bap, fap = animations_from_frames(frames, fps=25.0)
    python_poses = animation_to_poses(avatar, bap=bap, fap=fap)[0]
    python_by_seq = {(f.stream_id, f.seq): q for f, q in zip(frames, python_poses, strict=True)}
    steps = _quant_steps(doc, DEFAULT_QUANT_SCALE)
    worst = 0.0
    compared = 0
    for entry in recent:
        reference = python_by_seq.get((entry["streamId"], entry["seq"]))
        if reference is None:
            continue
        compared += 1
        for joint, step in steps.items():
            qpos = avatar.joint(joint).qpos_index
            worst = max(worst, abs(entry["qpos"][qpos] - reference[qpos]) / step)
    print(
        f"\nbrowser: {page['stats']['decoded']} of {sent} frames decoded ({decoded_fraction:.1%}), "
        f"{compared} compared with the Python receiver, worst joint {worst:.2e} quantiser steps off"
    )
    assert problems == []
    assert page["internalErrors"] == 0 and page["stats"]["droppedTotal"] == 0
    for shown in ("fps", "kbit/s", "lost 0", "dropped 0", "latency", "render"):  # the overlay's line
        assert shown in page["overlay"]["stats"], page["overlay"]
    assert len(frames) == sent  # the Python receiver got every UDP packet
    assert decoded_fraction >= 0.95
    assert compared >= 0.95 * sent
    assert worst <= 1.0


def _raised_arm_file(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """A one-frame .bap: the greeting gesture's frame with the right hand highest; and its pose."""
    avatar = load_avatar()
    greeting = read_fba(GESTURES / "greeting.bap")
    poses = animation_to_poses(avatar, bap=greeting)[0]
    data = mujoco.MjData(avatar.model)
    heights = []
    for q in poses:
        data.qpos[:] = q
        mujoco.mj_kinematics(avatar.model, data)
        heights.append(avatar.site_position(data, "r_hand")[2])
    k = int(np.argmax(heights))
    frame = FbaAnimation(
        kind="bap",
        version="3.2",
        name="raised",
        fps=25.0,
        values=greeting.values[k : k + 1],
        mask=greeting.mask[k : k + 1],
    )
    return write_bap(frame, tmp_path / "raised.bap", version="3.2"), poses[k]


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    assert len(xs) > 50, f"only {len(xs)} hand pixels"
    return np.array([xs.mean(), ys.mean()])


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[str, np.ndarray]]:
    path, qpos = _raised_arm_file(tmp_path)
    stop = threading.Event()
    ready: queue.Queue[str] = queue.Queue()
    thread = threading.Thread(
        target=serve,
        args=([path], ("127.0.0.1", 0)),
        kwargs={"on_ready": lambda bc: ready.put(bc.page_url), "should_stop": stop.is_set},
        daemon=True,
    )
    thread.start()
    try:
        yield ready.get(timeout=WAIT_S), qpos
    finally:
        stop.set()
        thread.join(WAIT_S)


def test_a_raised_arm_in_the_page_is_where_mujoco_draws_it(
    chromium: Chromium, served: tuple[str, np.ndarray], tmp_path: Path
) -> None:
    url, qpos = served
    session = chromium.open(url + "?scale=1")  # full resolution, as MuJoCo renders
    chromium.wait_for(
        session, "window.retarget?.state().frame !== null && window.retarget.state().rendered > 0", "a frame"
    )
    time.sleep(2.5 if os.environ.get("RETARGET_WRITE_DOCS") else 0.5)  # the overlay's rates settle over 2 s
    readme_png = chromium.screenshot(session)  # with the overlay: the README's picture
    (tmp_path / "page.png").write_bytes(readme_png)
    if os.environ.get("RETARGET_WRITE_DOCS"):
        DOCS_SCREENSHOT.parent.mkdir(exist_ok=True)
        DOCS_SCREENSHOT.write_bytes(readme_png)
    found = chromium.evaluate(session, f"window.retarget.highlight({json.dumps(HAND_GEOMS)}, [1, 0, 1])")
    chromium.evaluate(session, "window.retarget.showOverlay(false)")
    rendered = chromium.evaluate(session, "window.retarget.state().rendered")
    chromium.wait_for(
        session, f"window.retarget.state().rendered > {rendered}", "a render with the hand painted"
    )
    time.sleep(0.3)
    shot = cv2.imdecode(np.frombuffer(chromium.screenshot(session), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    cv2.imwrite(str(tmp_path / "page_hand.png"), shot[..., ::-1])
    problems = chromium.problems(session)
    chromium.close_tab(session)

    avatar = load_avatar()
    data = avatar.new_data(qpos)
    with AvatarRenderer(avatar.model, RenderSettings(*SIZE)) as renderer:
        ids = renderer.render_geom_ids(data, "front")
        cv2.imwrite(str(tmp_path / "mujoco.png"), renderer.render(data, "front")[..., ::-1])
    hand_ids = [mujoco.mj_name2id(avatar.model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in HAND_GEOMS]
    mujoco_hand = _centroid(np.isin(ids, hand_ids))
    page_hand = _centroid(np.all(np.abs(shot.astype(int) - MAGENTA) < 40, axis=-1))
    head = _centroid(ids == mujoco.mj_name2id(avatar.model, mujoco.mjtObj.mjOBJ_GEOM, "head"))
    offset = np.abs(page_hand - mujoco_hand) / SIZE[0]
    print(f"\nhand in the page {page_hand.round(1)} px, in MuJoCo {mujoco_hand.round(1)} px", end=": ")
    print(f"{offset.max():.2%} of the width")
    assert found == list(HAND_GEOMS) and problems == []
    assert shot.shape[:2] == (SIZE[1], SIZE[0])
    assert mujoco_hand[1] < head[1] and page_hand[1] < head[1]  # raised: above the head's centre
    assert offset.max() <= HAND_TOLERANCE


class _Streamer(threading.Thread):
    """Owns one broadcaster: streams the greeting gesture at 25 fps, with garbage among it."""

    def __init__(self, port: int, avatar_json: bytes | None, garbage_every: int = 0) -> None:
        super().__init__(daemon=True)
        self.bc = WebSocketBroadcaster("127.0.0.1", port, avatar_json=avatar_json, max_queue=256)
        greeting = frames_from_animations(
            bap=read_fba(GESTURES / "greeting.bap"), fap=read_fba(GESTURES / "greeting.fap")
        )
        self.frames = list(greeting)
        self.garbage_every = garbage_every
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:
        rng = np.random.default_rng(16)
        encoder = FbaEncoder(intra_interval=25)
        k = 0
        try:
            while not self.stop.is_set():
                if self.bc.pump(0.04):
                    encoder.force_intra()
                self.bc.send(encoder.encode(self.frames[k % len(self.frames)]), pump=False)
                if self.garbage_every and k % self.garbage_every == 0:
                    self.bc.send(
                        bytes([0xB8 | (k % 4)])
                        + rng.integers(0, 256, int(rng.integers(2, 40)), np.uint8).tobytes()
                    )
                k += 1
            self.bc.close()
        except BaseException as err:  # reported by finish()
            self.error = err

    def finish(self) -> None:
        self.stop.set()
        self.join(WAIT_S)
        assert not self.is_alive() and self.error is None, self.error


def _mismatched_avatar() -> bytes:
    """The shipped avatar's document whose map reads only parameters the stream never sends."""
    doc = avatar_scene(load_avatar())
    doc["map"] = {
        **doc["map"],
        "bap": [{"joint": "vl3_tilt", "qpos": 0, "ids": [200]}],
        "fap": [],
        "head": [],
    }
    return json.dumps(doc).encode()


def _projection(avatar_doc: dict, point: np.ndarray) -> np.ndarray:
    """Where a world point [m] appears in the first camera's image (0-1 from the top left)."""
    camera = avatar_doc["cameras"][0]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array(camera["quat"]))
    p = R.reshape(3, 3).T @ (point - np.array(camera["pos"]))
    t = np.tan(np.radians(camera["fovy_deg"]) / 2)
    x, y = p[0] / (-p[2] * t * SIZE[0] / SIZE[1]), p[1] / (-p[2] * t)
    return np.array([(x + 1) / 2, (1 - y) / 2])


def test_bad_input_gives_a_clear_status_and_the_page_reconnects(chromium: Chromium) -> None:
    port = _free_port()
    session = None
    streamer = _Streamer(port, None, garbage_every=3)
    try:
        session = chromium.open(f"http://127.0.0.1:{port}/")
        garbage = chromium.wait_for(
            session,
            "(s => s.stats.decoded > 10 && s.stats.droppedTotal > 3 ? s : null)(window.retarget.state())",
            "decoded frames and dropped garbage",
        )
        streamer.finish()  # the server goes away
        gone = chromium.wait_for(
            session,
            "(s => s.connection === 'closed' ? s : null)(window.retarget.state())",
            "the disconnection",
        )
        streamer = _Streamer(port, _mismatched_avatar())  # back, with an avatar that does not fit
        mismatch = chromium.wait_for(
            session,
            "(s => s.status.text.includes('does not match the stream') ? s : null)(window.retarget.state())",
            "the mismatch",
        )
        streamer.finish()
        streamer = _Streamer(port, b"{this is not json")
        broken = chromium.wait_for(
            session,
            "(s => s.status.text.includes('not JSON') ? s : null)(window.retarget.state())",
            "the bad JSON",
        )
        streamer.finish()
        newer = avatar_scene(load_avatar())
        newer["version"] = 2
        streamer = _Streamer(port, json.dumps(newer).encode())
        version = chromium.wait_for(
            session,
            "(s => s.status.text.includes('version 2') ? s : null)(window.retarget.state())",
            "the version",
        )
        streamer.finish()
        small = load_avatar(1.5)  # another avatar: built from its document, no new JavaScript
        streamer = _Streamer(port, avatar_scene_json(small))
        live = chromium.wait_for(
            session,
            "(s => s.status.level === 'ok' && s.rendered > 0 ? s : null)(window.retarget.state())",
            "live again",
        )
        time.sleep(0.3)
        head_page = np.array(chromium.evaluate(session, "window.retarget.project('head')"))
        problems = chromium.problems(session)
        log = chromium.log_entries(session)
    finally:
        streamer.finish()
        if session is not None:
            chromium.close_tab(session)
    data = small.new_data()
    head_geom = mujoco.mj_name2id(small.model, mujoco.mjtObj.mjOBJ_GEOM, "head")
    head_mujoco = _projection(avatar_scene(small), data.geom_xpos[head_geom])
    statuses = [garbage, gone, mismatch, broken, version, live]
    print("\n" + "\n".join(f"status: {s['status']['level']}: {s['status']['text']}" for s in statuses))
    assert (
        garbage["status"]["text"].startswith("dropping bad packets") and garbage["status"]["level"] == "warn"
    )
    assert (
        "disconnected from ws://127.0.0.1" in gone["status"]["text"]
        and "reconnecting in" in gone["status"]["text"]
    )
    assert mismatch["status"]["level"] == "error" and mismatch["stats"]["restarts"] >= 1
    assert broken["status"]["level"] == "error" and version["status"]["level"] == "error"
    assert "this page reads version 1" in version["status"]["text"]
    assert live["avatar"]["name"] == "retarget_avatar" and live["reconnects"] >= 4
    assert live["avatar"]["bodies"] == small.model.nbody and live["avatar"]["skipped"] == []
    assert live["avatar"]["geoms"] == int(np.sum(small.model.geom_group <= 2))  # every visible geom drawn
    assert np.abs(head_page - head_mujoco).max() < 0.005, (head_page, head_mujoco)
    for state in statuses:
        assert state["internalErrors"] == 0
    assert problems == [], problems
    # the browser's own reports of the refused connections are network log entries, not page errors
    assert all(
        entry["source"] in ("network", "rendering", "other") for entry in log if entry["level"] == "error"
    ), log


def test_bench_web_prints_its_table() -> None:
    result = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "bench_web.py"), "--seconds", "1", "--sizes", "320x240"]
        + ["--scales", "1"],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
        timeout=120,
        check=False,
        cwd=REPO,
    )
    assert result.returncode == 0, result.stderr
    row = next(line for line in result.stdout.splitlines() if line.startswith("| 320x240 | 1 |"))
    decoded = int(row.split("|")[3])
    assert decoded >= 10 and "page problem" not in result.stdout  # 1 s of a 25 fps stream
