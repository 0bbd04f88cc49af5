"""Every script in scripts/ runs (smoke tests); generated data in the package is up to date."""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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


@pytest.mark.slow  # the benchmark's own timing loops (4-5 s)
def test_bench_ik_prints_its_table():
    result = run_script("bench_ik.py")
    assert result.returncode == 0, result.stderr
    assert "IK, arms-only model (ours)" in result.stdout
    assert "render 640x480, CPU settings (ours)" in result.stdout


@pytest.mark.slow  # every shared recording encoded at several settings (6-10 s)
def test_bench_bandwidth_prints_its_table(shared_data):
    result = run_script("bench_bandwidth.py", "--vreng-clips", "1", "--max-frames", "20")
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
        assert result.stdout.count("head_stationary.mp4") == 6  # 3 sizes x 2 nick cues


def _load_script(name: str):  # noqa: ANN202 - a module
    spec = importlib.util.spec_from_file_location(name.removesuffix(".py"), REPO / "scripts" / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_eval_head_pose_reads_turn_and_nick_from_a_rotation_with_the_trackers_signs():
    """What the script does without MediaPipe: Kabsch, the angle signs, the pull-back, correlation."""
    eval_head_pose = _load_script("eval_head_pose.py")
    a = np.radians(12.0)
    nod_down = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    to_left = np.array([[np.cos(-a), 0, np.sin(-a)], [0, 1, 0], [-np.sin(-a), 0, np.cos(-a)]])
    points = np.random.default_rng(1).normal(size=(50, 3))
    points -= points.mean(axis=0)
    for rotation in (nod_down, to_left, nod_down @ to_left):
        assert np.allclose(eval_head_pose._kabsch(points, points @ rotation.T), rotation)
    # nose (z < 0, towards the camera) moves down / towards image right
    assert np.allclose(eval_head_pose.turn_and_nick(nod_down), (0.0, 12.0))
    assert np.allclose(eval_head_pose.turn_and_nick(to_left), (12.0, 0.0))
    assert (nod_down @ [0, 0, -1])[1] > 0 and (to_left @ [0, 0, -1])[0] > 0
    step = np.r_[np.zeros(3), np.full(5, 10.0)]
    back = eval_head_pose.pulled_back(step, 0.5)
    assert np.allclose(back, [0, 0, 0, 10, 5, 2.5, 1.25, 0.625])
    assert math.isnan(eval_head_pose.correlation(np.ones(5), np.arange(5.0)))
    assert eval_head_pose.correlation(np.arange(5.0), -np.arange(5.0)) == pytest.approx(-1.0)


def test_bench_pipeline_reports_the_physics_stage(shared_data):
    result = run_script(
        "bench_pipeline.py", "--data", str(shared_data / "video"), "--clips", "SOUP.mp4", "--max-frames", "5"
    )
    assert result.returncode == 0, result.stderr
    lines = [line.replace("no render", "no_render") for line in result.stdout.splitlines()]
    header = next(line.split() for line in lines if line.startswith("clip"))
    rows = [line.split() for line in lines if line.startswith("SOUP.mp4")]
    assert [row[1] for row in rows] == ["no_render", "640x480"]
    assert all(float(row[header.index("physics")]) > 0 for row in rows)  # physics median [ms]
    assert all("% of" in line for line in lines if line.startswith("SOUP.mp4"))  # share of MediaPipe's time


def test_eval_physics_prints_a_row_per_clip_with_its_verdict(shared_data):
    result = run_script(
        "eval_physics.py", "--data", str(shared_data / "video"), "--clips", "SOUP.mp4", "nothing.mp4"
    )
    assert result.returncode == 0, result.stderr
    assert "not found in" in result.stderr and "nothing.mp4" in result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith("| SOUP.mp4 |")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    median, p95 = (float(v) for v in cells[1].removesuffix(" cm").split(" / "))
    assert 0.0 <= median <= p95
    simulated, reference = (float(v) for v in cells[7].removesuffix(" m/s^3").split(" / "))
    assert simulated > 0.0 and reference > 0.0  # SOUP's hands move
    assert cells[8] == "yes"  # SOUP meets every criterion (README, Physics)


def test_eval_physics_names_each_criterion_a_clip_misses():
    eval_physics = _load_script("eval_physics.py")

    def block(**changes: float) -> dict:
        values = {"median": 0.2, "p95": 3.0, "pen": 0.0, "sim": 100.0, "ref": 200.0, "force": 0.7} | changes
        return {
            "hand_error_cm": {"median": values["median"], "p95": values["p95"]},
            "joint_tracking_rms_deg": 1.0,
            "penetration_mm": {
                "max": values["pen"],
                "reference_frames_interpenetrating": 0,
                "reference_frames_over_tolerance": 0,
                "reference_max": 0.0,
            },
            "force_saturation": {"fraction": 0.0, "max_force_over_limit": values["force"]},
            "hand_jerk_m_s3": {"simulated": {"rms": values["sim"]}, "reference": {"rms": values["ref"]}},
        }

    def verdict(**changes: float) -> str:
        return eval_physics.row("clip", block(**changes)).strip("|").split("|")[-1].strip()

    assert verdict() == "yes"
    assert verdict(median=2.1) == verdict(p95=5.1) == "no: error"
    assert verdict(pen=5.1) == "no: penetration"
    assert verdict(sim=200.0) == "no: jerk"
    assert verdict(force=1.01) == "no: force"
    assert verdict(median=3.0, force=1.5) == "no: error, force"
