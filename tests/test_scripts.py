"""Every script in scripts/ runs (smoke tests); generated data in the package is up to date."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "MUJOCO_GL": "egl"}


def run_script(name: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO / "scripts" / name), *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
        check=False,
        cwd=REPO,
    )


def test_shipped_gestures_are_what_make_gestures_writes(tmp_path):
    result = run_script("make_gestures.py", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    for path in tmp_path.iterdir():
        shipped = REPO / "src/retarget/gestures" / path.name
        assert shipped.read_text() == path.read_text(), f"regenerate {shipped}"


def test_bench_ik_prints_its_table():
    result = run_script("bench_ik.py")
    assert result.returncode == 0, result.stderr
    assert "IK, arms-only model (ours)" in result.stdout
    assert "render 640x480, CPU settings (ours)" in result.stdout


def test_bench_bandwidth_prints_its_table(shared_data):
    result = run_script("bench_bandwidth.py", "--vreng-clips", "1")
    assert result.returncode == 0, result.stderr
    assert "kbit/s" in result.stdout


def test_bench_tracking_times_a_resized_and_a_reencoded_clip(shared_data):
    result = run_script(
        "bench_tracking.py",
        *("--data", str(shared_data / "video"), "--clips", "head_nodding.mp4"),
        *("--sizes", "640x480", "640x480-h264", "--max-frames", "10", "--repeats", "1"),
    )
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith("head_nodding.mp4")]
    assert [row[1:4] for row in rows] == [["resized", "640x480", "10"], ["h264", "640x480", "10"]]
    assert all(float(row[-2]) > 0 for row in rows)  # decode + track median [ms]


def test_bench_tracking_skips_a_clip_it_cannot_reencode(tmp_path):
    bad = tmp_path / "notes.mp4"
    bad.write_text("not a video\n")
    result = run_script("bench_tracking.py", "--clips", str(bad), "--sizes", "640x480-h264", "--repeats", "1")
    assert result.returncode == 0, result.stderr
    assert "skipped:" in result.stdout and "cannot re-encode" in result.stdout


def test_eval_head_pose_says_it_needs_mediapipe_or_prints_its_table():
    """MediaPipe is the ``bench`` extra, absent from the test venv: a clear exit 2; with it, the table."""
    result = run_script("eval_head_pose.py", "--clips", "head_stationary.mp4")
    if result.returncode == 2:
        assert "needs MediaPipe" in result.stderr and result.stdout == ""
    else:
        assert result.returncode == 0, result.stderr
        assert result.stdout.count("head_stationary.mp4") == 4  # 2 sizes x 2 nick cues
