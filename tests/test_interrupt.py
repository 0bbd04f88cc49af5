"""An interrupted run keeps what it made, and a run of any length keeps nothing per frame.

``retarget run`` in a child process, stopped by a real SIGINT or SIGTERM after at least 100 frames
of a long clip and of a camera-like paced source: every output is there, complete, read back by
the project's readers (the videos decoded by ffmpeg), with the same frame count as summary.json,
exit code 130 / 143, and no temporary file. Then an error midway (an image that does not fit the
sequence), and the memory of a long synthetic live source and of a long received stream.
"""

from __future__ import annotations

import json
import os
import pty
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import pytest

from retarget import cli
from retarget.fba import read_bap, read_fap
from retarget.run import OUTPUTS
from tracking import read_tracks_csv

CHILD = Path(__file__).with_name("interrupt_child.py")
ENV = {**os.environ, "MUJOCO_GL": "egl"}
MIN_FRAMES = 100
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
REASONS = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
CLIP_SIZE = (320, 180)  # head_nodding.mp4 at half size: a cheap run that still finds the head
#: RSS a run may gain from frame 300 to frame 1,800 [kB], in the median of its ten 150-frame windows
#: (a leak grows in every window; a one-time step, such as the 512 kB a run once gained in one
#: window after other tests in the same worker, in one): 0.34 kB a frame (measured alone: 0-44 kB
#: in all, 0-12 kB a window). Before the frame loop a run kept 2.3 kB a frame (observations,
#: poses, timings: 3.4 MB here, 345 kB a window); keep_frames=True keeps 0.85 kB a frame (1.3 MB).
RUN_GROWTH_BOUND_KB = 512
RUN_STEP_BOUND_KB = 2048  # and in all, steps included
#: RSS a receiver may gain from frame 500 to frame 3,000 [kB] (measured: 0-16 kB); it kept 3.4 kB a
#: frame until the end (8.4 MB here).
RECEIVE_GROWTH_BOUND_KB = 512


@pytest.fixture(scope="session")
def small_clip(tmp_path_factory, shared_data) -> Path:
    """head_nodding.mp4 (270 frames, 29.97 fps) at 320x180, H.264."""
    out = tmp_path_factory.mktemp("clips") / "head_nodding_small.mp4"
    subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-loglevel",
            "error",
            "-i",
            str(shared_data / "video/head_nodding.mp4"),
        ]
        + [
            "-vf",
            f"scale={CLIP_SIZE[0]}:{CLIP_SIZE[1]}",
            "-c:v",
            "libx264",
            "-preset",
            "ultrafast",
            str(out),
        ],
        check=True,
        timeout=120,
    )
    return out


@pytest.fixture(scope="session")
def long_clip(small_clip) -> Path:
    """The small clip four times over (1,080 frames): a run takes many seconds to reach its end."""
    out = small_clip.with_name("head_nodding_x4.mp4")
    subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-stream_loop", "3", "-i", str(small_clip)]
        + ["-c", "copy", str(out)],
        check=True,
        timeout=120,
    )
    return out


class _Child:
    """``retarget`` (through interrupt_child.py) in a child process; its stderr read as it comes."""

    def __init__(self, args: list[str], *, tty: bool) -> None:
        self.text = ""
        master = slave = None
        if tty:  # progress is printed only to a terminal
            master, slave = pty.openpty()
        self.process = subprocess.Popen(
            [sys.executable, str(CHILD), *args],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=slave if slave is not None else subprocess.PIPE,
            text=True,
        )
        if slave is not None:
            os.close(slave)
        self._thread = threading.Thread(target=self._read, args=(master,), daemon=True)
        self._thread.start()

    def _read(self, master: int | None) -> None:
        while True:
            try:
                chunk = os.read(master, 4096).decode(errors="replace") if master is not None else None
                if chunk is None:
                    assert self.process.stderr is not None
                    chunk = self.process.stderr.readline()
            except OSError:  # the terminal closed: the child has exited
                chunk = ""
            if not chunk:
                if master is not None:
                    os.close(master)
                return
            self.text += chunk

    def wait_for_frames(self, n: int, timeout_s: float = 180.0) -> int:
        """Wait until the child reports at least ``n`` frames done; returns the count seen."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            counts = [int(c) for c in re.findall(r"(\d+)(?:/\d+)? frames", self.text)]
            if counts and max(counts) >= n:
                return max(counts)
            if self.process.poll() is not None:
                pytest.fail(f"the child exited ({self.process.returncode}) before {n} frames: {self.text}")
            time.sleep(0.05)
        self.process.kill()
        pytest.fail(f"no {n} frames within {timeout_s} s: {self.text[-500:]}")

    def stop(self, signum: int) -> tuple[int, str]:
        """Send ``signum``; returns the exit code and stdout."""
        self.process.send_signal(signum)
        try:
            # not communicate(): it would read and close stderr under the reading thread
            self.process.wait(timeout=120)
        finally:
            self.process.kill()
        self._thread.join(10)
        assert self.process.stdout is not None
        return self.process.returncode, self.process.stdout.read()


def _decoded_frames(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    n = 0
    while capture.read()[0]:
        n += 1
    capture.release()
    return n


def _bvh_frames(path: Path) -> tuple[int, int]:
    """The BVH's announced frame count and the motion rows it holds."""
    lines = path.read_text().splitlines()
    start = lines.index("MOTION")
    announced = int(lines[start + 1].split(":")[1])
    rows = [line for line in lines[start + 3 :] if line.strip()]
    return announced, len(rows)


def _assert_kept(out: Path, reason: str, *, rendered: bool = True, at_least: int = MIN_FRAMES) -> int:
    """Every output complete, read back, all with the frame count summary.json gives; no leftovers."""
    names = [name for name in OUTPUTS if rendered or not name.endswith(".mp4")]
    assert sorted(p.name for p in out.iterdir()) == sorted(names)  # no temporary (.*partial*) file
    summary = json.loads((out / "summary.json").read_text())
    n = summary["frames"]
    assert summary["interrupted"] is True and summary["stopped_by"].startswith(reason), summary["stopped_by"]
    assert n >= at_least
    assert summary["frames_written"] == {name: n for name in names if name != "summary.json"}
    assert summary["outputs"] == names
    bap, fap = read_bap(out / "animation.bap"), read_fap(out / "animation.fap")
    assert bap.n_frames == fap.n_frames == n and not bap.quirks and not fap.quirks  # header count right
    assert len(read_tracks_csv(out / "tracks.csv")) == n
    assert _bvh_frames(out / "animation.bvh") == (n, n)
    assert cv2.imread(str(out / "angles.png")) is not None
    if rendered:
        for video in ("avatar.mp4", "side_by_side.mp4"):
            assert _decoded_frames(out / video) == n, video
    return n


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_run_on_a_long_clip_stopped_by_a_signal_keeps_every_output(tmp_path, long_clip, signum):
    out = tmp_path / "run"
    child = _Child(["run", str(long_clip), "--out", str(out), "--no-physics"], tty=True)
    seen = child.wait_for_frames(MIN_FRAMES + 10)
    code, stdout = child.stop(signum)
    assert code == EXIT_CODES[signum], child.text
    n = _assert_kept(out, REASONS[signum])
    assert seen <= n < 1080  # stopped where it was, not at the end
    assert f"stopped by {REASONS[signum]}: kept {n} frames" in stdout


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_live_run_on_a_paced_camera_stopped_by_a_signal_keeps_every_output(tmp_path, small_clip, signum):
    """A camera-like source: endless, each frame at its time (50 fps), no frame count, no first
    calibration pass; the run reports about once a second how many frames it made."""
    out = tmp_path / "live"
    args = ["--paced-camera", str(small_clip), "50", "run", "--camera", "0", "--out", str(out)]
    child = _Child(args, tty=False)
    seen = child.wait_for_frames(MIN_FRAMES)
    code, _ = child.stop(signum)
    assert code == EXIT_CODES[signum], child.text
    n = _assert_kept(out, REASONS[signum])
    assert n >= seen


def test_an_error_midway_keeps_the_frames_made_and_says_why(tmp_path, small_clip, capsys):
    """An image folder whose 131st image has another size: the source fails at frame 130 (and the
    summary names the error by its own type)."""
    images = tmp_path / "images"
    images.mkdir()
    capture = cv2.VideoCapture(str(small_clip))
    for k in range(130):
        ok, frame = capture.read()
        assert ok
        cv2.imwrite(str(images / f"f{k:03d}.png"), frame)
    cv2.imwrite(str(images / "f130.png"), np.zeros((90, 160, 3), np.uint8))
    out = tmp_path / "run"
    assert cli.main(["run", str(images), "--out", str(out), "--no-physics"]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "f130.png" in err[0] and "all images of a sequence must have one size" in err[0]
    assert "kept 130 frames" in captured.out
    _assert_kept(out, "VideoSourceError", at_least=130)


def _rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def test_memory_stays_flat_on_a_long_live_source(tmp_path, small_clip):
    """1,800 frames from a synthetic live source (the clip's frames over and over, no end of its
    own): from frame 300 to frame 1,800 RSS may grow at the rate of at most RUN_GROWTH_BOUND_KB
    (the median 150-frame window, times ten) and by RUN_STEP_BOUND_KB in all.

    The physics stage is off here: its metrics (retarget.physics.metrics) still keep lists per
    frame, about 0.9 kB a frame (measured; reported in the closing note).
    """
    import dataclasses

    from retarget.config import RunConfig
    from retarget.run import run
    from tracking import Frame, VideoFileSource, VideoSource

    with VideoFileSource(small_clip) as clip:
        images = [frame.image for frame in clip][:120]

    class Endless(VideoSource):
        def __init__(self, frames: int) -> None:
            self._frames, self._k = frames, 0

        fps = 25.0
        size = CLIP_SIZE

        def read(self) -> Frame | None:
            if self._k >= self._frames:
                return None
            k, self._k = self._k, self._k + 1
            cycle = k % (2 * len(images) - 2)  # forwards, then backwards: no jump
            image = images[cycle if cycle < len(images) else 2 * len(images) - 2 - cycle]
            return Frame(k, k / self.fps, image)

    rss: dict[int, int] = {}

    def progress(done: int, total: int | None) -> None:
        if done >= 300 and done % 150 == 0:
            rss[done] = _rss_kb()

    config = RunConfig()
    config = dataclasses.replace(config, physics=dataclasses.replace(config.physics, enabled=False))
    result = run(Endless(1800), tmp_path / "run", config=config, render=False, progress=progress)
    assert result.frames == 1800 and result.poses is None
    samples = [rss[k] for k in range(300, 1801, 150)]
    windows = np.diff(samples)
    figures = f"RSS grew {samples[-1] - samples[0]} kB over 1,500 frames, by window {windows.tolist()}"
    assert len(windows) == 10 and 10 * np.median(windows) < RUN_GROWTH_BOUND_KB, figures
    assert samples[-1] - samples[0] < RUN_STEP_BOUND_KB, figures
    assert read_bap(tmp_path / "run" / "animation.bap").n_frames == 1800


def test_memory_stays_flat_while_receiving_a_long_stream(tmp_path):
    """3,000 frames over UDP to receive(): RSS from frame 500 to 3,000 grows by at most
    RECEIVE_GROWTH_BOUND_KB (the receiver kept 4.3 kB a frame until the end)."""
    from receiver_helpers import ReceiverThread

    from retarget.avatar import load_avatar
    from retarget.streaming import FrameStreamer

    avatar = load_avatar()
    receiver = ReceiverThread(("127.0.0.1", 0), tmp_path / "received", idle_timeout_s=1.0, render=False)
    streamer = FrameStreamer(avatar, ("127.0.0.1", receiver.port), None)
    joint = avatar.joint("r_shoulder_flexion").qpos_index
    rss: dict[int, int] = {}
    try:
        for k in range(3000):
            qpos = avatar.rest_qpos
            qpos[joint] = 0.5 * np.sin(0.05 * k)
            streamer(k / 25.0, qpos)
            time.sleep(0.0005)  # about 2,000 frames a second: the receiver keeps up
            if k + 1 in (500, 3000):
                time.sleep(0.3)  # let the receiver write what arrived
                rss[k + 1] = _rss_kb()
    finally:
        streamer.close()
    result = receiver.join()
    assert result.frames == 3000 and result.stats.lost == 0
    growth = rss[3000] - rss[500]
    assert growth < RECEIVE_GROWTH_BOUND_KB, f"RSS grew {growth} kB over 2,500 received frames"
    assert read_bap(tmp_path / "received" / "animation.bap").n_frames == 3000
