"""The frame loop's contract with real file sinks: finished on any exit, discarded when refused,
signals acted on between frames."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from retarget.avatar import load_avatar
from retarget.exceptions import RetargetError
from retarget.fba import read_bap, read_fap
from retarget.fba.conversion import fba_map
from retarget.frame_loop import LoopFrame, LoopOutcome, drive
from retarget.net.frame import FbaFrame
from retarget.sinks import BvhSink, FbaFileSink

FRAMES = 12


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def _frames(avatar, n: int = FRAMES, *, at=None, action=None):
    """n frames of a swinging arm; ``action()`` runs just before frame ``at`` is yielded."""
    fmap = fba_map(avatar)
    joint = avatar.joint("r_shoulder_flexion").qpos_index
    for k in range(n):
        qpos = avatar.rest_qpos
        qpos[joint] = 0.4 * np.sin(0.3 * k)
        if k == at and action is not None:
            action()
        fba = FbaFrame(
            bap_values=fmap.pose_to_baps(qpos),
            bap_mask=fmap.bap_mask,
            fap_values=fmap.pose_to_faps(qpos),
            fap_mask=fmap.fap_mask,
        )
        yield LoopFrame(index=k, time_s=k / 25, qpos=qpos, fba=fba)


def _sinks(avatar, folder):
    return [FbaFileSink(folder, name="test", fps=25.0), BvhSink(avatar, folder / "animation.bvh", fps=25.0)]


def _bap_frames(folder) -> int:
    return read_bap(folder / "animation.bap").n_frames


def test_a_complete_pass_finishes_every_sink_and_reports(avatar, tmp_path):
    reports: list[LoopOutcome] = []
    outcome = drive(_frames(avatar), _sinks(avatar, tmp_path), report=reports.append)
    assert outcome.frames == FRAMES and not outcome.interrupted
    assert outcome.outputs == dict.fromkeys(("animation.bap", "animation.fap", "animation.bvh"), FRAMES)
    assert reports == [outcome]
    assert _bap_frames(tmp_path) == read_fap(tmp_path / "animation.fap").n_frames == FRAMES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["animation.bap", "animation.bvh", "animation.fap"]


def test_an_error_in_the_source_midway_keeps_the_frames_made(avatar, tmp_path):
    def fail() -> None:
        raise RetargetError("the camera went away")

    reports: list[LoopOutcome] = []
    with pytest.raises(RetargetError, match="the camera went away"):
        drive(_frames(avatar, at=7, action=fail), _sinks(avatar, tmp_path), report=reports.append)
    assert len(reports) == 1 and reports[0].interrupted and reports[0].frames == 7
    assert reports[0].reason == "RetargetError: the camera went away"
    assert _bap_frames(tmp_path) == 7
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_refused_run_leaves_nothing(avatar, tmp_path):
    def check(outcome: LoopOutcome) -> None:
        raise RetargetError(f"no person found in {outcome.frames} frames")

    reports: list[LoopOutcome] = []
    with pytest.raises(RetargetError, match="no person found in 12 frames"):
        drive(_frames(avatar), _sinks(avatar, tmp_path), check=check, report=reports.append)
    assert reports == [] and list(tmp_path.iterdir()) == []


def test_an_interrupt_before_the_first_frame_leaves_nothing(avatar, tmp_path):
    def interrupt() -> None:
        raise KeyboardInterrupt

    reports: list[LoopOutcome] = []
    with pytest.raises(KeyboardInterrupt):
        drive(_frames(avatar, at=0, action=interrupt), _sinks(avatar, tmp_path), report=reports.append)
    assert reports == [] and list(tmp_path.iterdir()) == []


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler for the test. A process started in the background by a
    non-interactive shell (``cmd &``) inherits SIGINT ignored, and Python then keeps it ignored:
    there Ctrl-C cannot reach the loop at all, and these tests would not see it."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.usefixtures("python_sigint")
def test_ctrl_c_acts_between_frames_so_the_frame_under_way_is_written(avatar, tmp_path):
    """SIGINT while frame 5 is being made: frame 5 still reaches every sink, then the loop stops."""
    reports: list[LoopOutcome] = []
    with pytest.raises(KeyboardInterrupt):
        drive(
            _frames(avatar, at=5, action=lambda: os.kill(os.getpid(), signal.SIGINT)),
            _sinks(avatar, tmp_path),
            report=reports.append,
        )
    assert reports[0].interrupted and reports[0].reason == "SIGINT" and reports[0].frames == 6
    assert _bap_frames(tmp_path) == 6 and reports[0].outputs["animation.bvh"] == 6
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


@pytest.mark.usefixtures("python_sigint")
def test_a_second_ctrl_c_acts_at_once(avatar, tmp_path):
    """Two signals before the frame ends (a source that blocks): the second raises where it lands."""

    def twice() -> None:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        drive(_frames(avatar, at=5, action=twice), _sinks(avatar, tmp_path))
    assert _bap_frames(tmp_path) == 5  # frame 5 was never made


def test_a_sink_that_cannot_finish_does_not_stop_the_others(avatar, tmp_path):
    """The BVH's folder disappears before the end: the run fails, the BAP/FAP files are there."""
    folder = tmp_path / "bvh"
    folder.mkdir()
    bvh = BvhSink(avatar, folder / "animation.bvh", fps=25.0)
    sinks = [FbaFileSink(tmp_path, name="test", fps=25.0), bvh]

    def remove_folder() -> None:
        folder.rmdir()

    with pytest.raises(FileNotFoundError):
        drive(_frames(avatar, at=FRAMES - 1, action=remove_folder), sinks)
    assert _bap_frames(tmp_path) == FRAMES
