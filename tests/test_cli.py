"""The command line, checked for one clear error line: ``cli.main`` in-process (as fast as a library
call), and the installed entry point once as a subprocess."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from cli_helpers import assert_one_line_error, run_process
from cli_helpers import run_cli as run

from retarget import cli


def test_help_lists_the_subcommands():
    result = run_process("--help")
    assert result.returncode == 0
    for command in ("play", "inspect", "demo"):
        assert command in result.stdout


def test_unknown_subcommand():
    assert_one_line_error(run_process("dance"), r"invalid choice: 'dance'")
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


# ------------------------------------------------------------------ bad paths and options, in-process

GREETING = Path(__file__).resolve().parents[1] / "src/retarget/gestures/greeting.bap"
UNWRITABLE = Path("/sys/retarget-test")  # sysfs: not writable, even by root


def _one_line_error(capsys, code: int, pattern: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code != 0, captured
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture
def video(shared_data) -> Path:
    return shared_data / "video/comprendpas.mpg"


def test_a_folder_as_config_is_one_line(tmp_path, capsys, video):
    (tmp_path / "config").mkdir()
    code = cli.main(["run", str(video), "--config", str(tmp_path / "config"), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, r"--config .*config is a folder; expected a TOML file")
    assert _listing(tmp_path) == ["config"]


def test_play_refuses_a_folder_and_a_name_that_is_not_mp4(tmp_path, capsys):
    (tmp_path / "videos").mkdir()
    code = cli.main(["play", str(GREETING), "--out", str(tmp_path / "videos")])
    _one_line_error(capsys, code, r"videos is a folder; expected the path of the \.mp4 file")
    code = cli.main(["play", str(GREETING), "--out", str(tmp_path / "x.txt")])
    _one_line_error(capsys, code, r"give a path ending in \.mp4, not '.*x\.txt'")
    assert _listing(tmp_path) == ["videos"]


def test_play_refuses_a_file_as_png_folder_before_writing_the_video(tmp_path, capsys):
    (tmp_path / "frames").write_text("notes\n")
    out = tmp_path / "a.mp4"
    code = cli.main(["play", str(GREETING), "--out", str(out), "--png-dir", str(tmp_path / "frames")])
    _one_line_error(capsys, code, r"the PNG folder .*frames is a file; expected a folder")
    assert _listing(tmp_path) == ["frames"] and (tmp_path / "frames").read_text() == "notes\n"


def test_receive_refuses_a_file_as_out_or_png_folder_before_listening(tmp_path, capsys):
    (tmp_path / "taken").write_text("")
    args = ["receive", "--listen", "127.0.0.1:0", "--duration", "0.1"]
    code = cli.main([*args, "--out", str(tmp_path / "taken")])
    _one_line_error(capsys, code, r"the output folder .*taken is a file")
    code = cli.main([*args, "--out", str(tmp_path / "r"), "--png-dir", str(tmp_path / "taken")])
    _one_line_error(capsys, code, r"the PNG folder .*taken is a file")
    assert _listing(tmp_path) == ["taken"]


def test_receive_on_a_refused_address_or_with_no_frames_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "deep" / "received"
    code = cli.main(["receive", "--listen", "0.0.0.0:0", "--duration", "0.1", "--out", str(out)])
    _one_line_error(capsys, code, r"refusing to listen on '0.0.0.0'")
    args = ["receive", "--listen", "127.0.0.1:0", "--duration", "0.2", "--out", str(out)]
    assert cli.main([*args, "--png-dir", str(tmp_path / "png")]) == 1
    err = capsys.readouterr().err.strip().splitlines()  # "receiving from 127.0.0.1:PORT", the error
    assert len(err) == 2
    assert re.fullmatch(r"retarget: error: no FBA frames arrived from 127\.0\.0\.1:\d+", err[1]), err
    assert _listing(tmp_path) == []


@pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="needs sysfs (Linux), which nobody can write")
def test_unwritable_paths_are_one_line(tmp_path, capsys, video):
    code = cli.main(["run", str(video), "--out", str(UNWRITABLE / "run")])
    _one_line_error(capsys, code, r"cannot write to the output folder /sys/retarget-test/run")
    code = cli.main(["play", str(GREETING), "--out", str(UNWRITABLE / "a.mp4")])
    _one_line_error(capsys, code, r"cannot write the video /sys/retarget-test/a\.mp4")
    code = cli.main(["play", str(GREETING), "--out", str(tmp_path / "a.mp4"), "--png-dir", str(UNWRITABLE)])
    _one_line_error(capsys, code, r"cannot write to the PNG folder /sys/retarget-test")
    code = cli.main(["receive", "--listen", "127.0.0.1:0", "--duration", "0.1", "--out", str(UNWRITABLE)])
    _one_line_error(capsys, code, r"cannot write to the output folder /sys/retarget-test")
    assert _listing(tmp_path) == []


def test_max_frames_zero_is_an_argument_error(tmp_path, capsys, video):
    with pytest.raises(SystemExit) as stop:
        cli.main(["run", str(video), "--max-frames", "0", "--out", str(tmp_path / "o")])
    assert stop.value.code == 2
    _one_line_error(capsys, 2, r"argument --max-frames: must be a whole number of frames >= 1; got '0'")
    assert _listing(tmp_path) == []


def test_a_run_that_finds_nobody_leaves_nothing(tmp_path, capsys, shared_data):
    out = tmp_path / "out"
    code = cli.main(["run", str(shared_data / "video/no_face.mp4"), "--out", str(out), "--max-frames", "20"])
    _one_line_error(capsys, code, r"no person found in 20 frames")
    assert _listing(tmp_path) == []
