"""The command line, run as a user runs it: a subprocess, checked for one clear error line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ENV = {**os.environ, "MUJOCO_GL": "egl"}


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "retarget", *args],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=cwd,
        timeout=300,
        check=False,
    )


def assert_one_line_error(result: subprocess.CompletedProcess, pattern: str) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("retarget") and ": error: " in lines[0]
    import re

    assert re.search(pattern, lines[0]), lines[0]


def test_help_lists_the_subcommands():
    result = run("--help")
    assert result.returncode == 0
    for command in ("play", "inspect", "demo"):
        assert command in result.stdout


def test_unknown_subcommand():
    assert_one_line_error(run("dance"), r"invalid choice: 'dance'")


def test_missing_file(tmp_path):
    assert_one_line_error(run("play", str(tmp_path / "nope.bap")), r"nope\.bap.*No such file")


def test_malformed_fba_file_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.bap"
    bad.write_text("3.1 bad 25 1\n" + " ".join(["1"] * 186) + "\n0 1 2 3\n")
    assert_one_line_error(run("play", str(bad), "--out", str(tmp_path / "x.mp4")), r"bad\.bap:3")
    assert not (tmp_path / "x.mp4").exists()
    assert_one_line_error(run("inspect", str(bad)), r"bad\.bap:3")


def test_unwritable_output(tmp_path):
    gesture = Path(__file__).resolve().parents[1] / "src/retarget/gestures/greeting.bap"
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run("play", str(gesture), "--out", str(blocker / "sub" / "a.mp4"))
    assert_one_line_error(result, r"cannot|Not a directory")


def test_play_writes_a_video_and_inspect_describes_the_file(tmp_path):
    gesture = Path(__file__).resolve().parents[1] / "src/retarget/gestures/greeting.bap"
    out = tmp_path / "greeting.mp4"
    result = run(
        "play",
        str(gesture),
        "--out",
        str(out),
        "--size",
        "320x240",
        "--png-dir",
        str(tmp_path / "png"),
    )
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000
    assert len(list((tmp_path / "png").glob("frame_*.png"))) == 66
    info = run("inspect", str(gesture))
    assert info.returncode == 0
    assert "66 at 25 fps" in info.stdout and "r_shoulder_flexion" in info.stdout


def test_play_the_real_clap_file(tmp_path, shared_data):
    out = tmp_path / "clap.mp4"
    result = run(
        "play",
        str(shared_data / "fba/vreng/bap_2020/clap.bap"),
        "--source-unit",
        "deg*555.6",
        "--camera",
        "operator",
        "--out",
        str(out),
        "--size",
        "320x240",
    )
    assert result.returncode == 0, result.stderr
    assert "played 50 frames at 25 fps" in result.stdout
    assert out.stat().st_size > 1000


def test_ambiguous_vreng_file_gets_a_hint(tmp_path, shared_data):
    result = run(
        "play",
        str(shared_data / "fba/vreng/bap_2020/clap.bap"),
        "--out",
        str(tmp_path / "c.mp4"),
        "--size",
        "160x120",
    )
    assert result.returncode == 0
    assert "--source-unit 'deg*555.6'" in result.stdout


def test_demo_runs_the_pipeline_and_scores_it(tmp_path):
    result = run("demo", "--out", str(tmp_path / "demo"))
    assert result.returncode == 0, result.stderr
    for name in (
        "animation.bap",
        "animation.fap",
        "animation.bvh",
        "tracks.csv",
        "avatar.mp4",
        "side_by_side.mp4",
        "angles.png",
        "summary.json",
    ):
        assert (tmp_path / "demo" / name).stat().st_size > 100, name
    assert (tmp_path / "demo" / "input" / "ground_truth.csv").is_file()
    assert "right hand position" in result.stdout and "head turn" in result.stdout


@pytest.mark.parametrize("size", ["640", "axb"])
def test_bad_size_option(size):
    result = run("play", "x.bap", "--size", size)
    assert_one_line_error(result, r"WIDTHxHEIGHT")


def test_gestures_are_listed_and_rendered(tmp_path):
    listing = run("gestures")
    assert listing.returncode == 0
    for name in ("greeting", "leave_taking", "point_left", "point_right", "nod_yes", "shake_no"):
        assert name in listing.stdout
    out = tmp_path / "g.mp4"
    result = run("gesture", "nod_yes", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000
    assert_one_line_error(run("gesture", "moonwalk"), r"unknown gesture 'moonwalk'")


def test_run_behaviour_options_are_checked(tmp_path):
    assert_one_line_error(run("run", "x.mp4", "--gesture", "greeting"), r"NAME@SECONDS")
    assert_one_line_error(run("run", "x.mp4", "--expression", "smug:0.5"), r"unknown expression 'smug'")
    assert_one_line_error(run("run", "x.mp4", "--gesture", "moonwalk@1"), r"unknown gesture 'moonwalk'")


def test_send_needs_a_destination_and_receive_refuses_wss(tmp_path):
    assert_one_line_error(run("send", str(tmp_path / "clip.mp4")), r"--to HOST:PORT .* --ws HOST:PORT")
    result = run("receive", "--from", "wss://127.0.0.1:9/fba", "--out", str(tmp_path / "r"))
    assert_one_line_error(result, r"TLS")
