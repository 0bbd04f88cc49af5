"""``retarget run`` end to end: the synthetic operator against its truth, a real clip against its
recorded BAP file, every output readable by other tools' standards, and every bad input."""

from __future__ import annotations

import csv
import dataclasses
import json
import stat
import subprocess

import cv2
import imageio_ffmpeg
import numpy as np
import pytest
from cli_helpers import assert_one_line_error, run_cli

from retarget.avatar import HAND_POINT_SITES, load_avatar
from retarget.config import RunConfig
from retarget.fba import read_bap, read_fap
from retarget.fba.conversion import animation_to_poses
from retarget.run import OUTPUTS, run, tracker_config
from retarget.synthetic import synthetic_camera_config
from tracking import HeadMotionConfig

HAND_TOLERANCE_M = 0.03
HEAD_TOLERANCE_DEG = 5.0
BAP_CORRELATION = 0.8


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory, avatar, synthetic_clip):
    folder = tmp_path_factory.mktemp("synthetic_run")
    clip = synthetic_clip
    config = RunConfig(camera=synthetic_camera_config(avatar))
    result = run(clip.video, folder / "out", config=config, keep_frames=True)
    with open(clip.ground_truth, newline="") as f:
        truth = list(csv.DictReader(f))
    return clip, result, truth


def _parse_bvh(path):
    """A minimal BVH reader of this test's own: joint names, channel counts, frames."""
    names, channels, frames, frame_time = [], [], [], None
    lines = iter(path.read_text().splitlines())
    for line in lines:
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] in ("ROOT", "JOINT"):
            names.append(tokens[1])
        elif tokens[0] == "CHANNELS":
            channels.append(tokens[2:])
        elif tokens[0] == "Frame" and tokens[1] == "Time:":
            frame_time = float(tokens[2])
            frames = [list(map(float, row.split())) for row in lines if row.strip()]
    return names, channels, np.array(frames), frame_time


def test_every_output_is_present_and_readable(synthetic_run):
    clip, result, _ = synthetic_run
    out = result.out_dir
    for name in OUTPUTS:
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*partial*"))
    reference = out / "made_by_open.txt"
    reference.write_text("")  # the mode open() gives: 0666 less the umask
    modes = {name: stat.S_IMODE((out / name).stat().st_mode) for name in OUTPUTS}
    assert set(modes.values()) == {stat.S_IMODE(reference.stat().st_mode)}, modes  # tracks.csv was 0600
    reference.unlink()
    bap, fap = read_bap(out / "animation.bap"), read_fap(out / "animation.fap")
    assert bap.n_frames == fap.n_frames == clip.frames
    assert bap.fps == pytest.approx(25.0)
    with open(out / "tracks.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == clip.frames and rows[0]["frame"] == "0"
    for video in ("avatar.mp4", "side_by_side.mp4"):
        probe = subprocess.run(
            [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(out / video)],
            capture_output=True,
            text=True,
            check=False,
        ).stderr
        assert "Video: h264" in probe and "yuv420p" in probe, video
    plot = cv2.imread(str(out / "angles.png"))
    assert plot is not None and plot.shape[1] >= 600
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == clip.frames and summary["source_fps"] == pytest.approx(25.0)
    assert {"decode", "track", "ik", "render"} <= set(summary["stages"])
    assert 0.0 <= summary["hand_tracked_fraction"]["right"] <= 1.0
    assert summary["nick_cue"] == "foreshortening"  # the paper's camera, 30 deg down


def test_bvh_read_back_by_an_independent_parser_matches_the_baps(synthetic_run):
    _, result, _ = synthetic_run
    names, channels, frames, frame_time = _parse_bvh(result.out_dir / "animation.bvh")
    assert len(names) == 13 and names[0] == "HumanoidRoot"
    assert frames.shape == (result.frames, sum(len(c) for c in channels))
    assert frame_time == pytest.approx(1 / 25)
    bap = read_bap(result.out_dir / "animation.bap")
    column = 0
    offsets = {}
    for name, chans in zip(names, channels, strict=True):
        offsets[name] = {c: column + i for i, c in enumerate(chans)}
        column += len(chans)
    # The neck and head use the avatar's own rotation order (tilt X, torsion Y, roll Z): the BVH
    # angles are the BAPs, in degrees.
    for bap_id, channel in ((50, "Xrotation"), (49, "Yrotation"), (48, "Zrotation")):
        bvh_deg = frames[:, offsets["skullbase"][channel]]
        bap_deg = np.degrees(bap.values[:, bap_id - 1] * 1e-5)
        np.testing.assert_allclose(bvh_deg, bap_deg, atol=1e-3)


def test_synthetic_hands_and_head_follow_the_truth(synthetic_run, avatar):
    _, result, truth = synthetic_run
    hand_err, turn_err, nick_err = [], [], []
    for pose, qpos, row in zip(result.pose_frames, result.poses, truth, strict=True):
        if row["present"] != "1":
            continue
        data = avatar.new_data(qpos)  # the pose written and rendered (live motion + behaviours)
        for side in ("right", "left"):
            if pose.targets[side] is not None and int(row[f"{side}_hand_area_px"]) > 150:
                true = np.array([float(row[f"{side}_hand_w{c}"]) for c in "xyz"])
                hand_err.append(np.linalg.norm(avatar.site_position(data, HAND_POINT_SITES[side]) - true))
        turn = np.degrees(qpos[avatar.joint("skullbase_torsion").qpos_index])
        nick = np.degrees(qpos[avatar.joint("skullbase_tilt").qpos_index])
        turn_err.append(abs(turn - float(row["turn_deg"])))
        nick_err.append(abs(nick - float(row["nick_deg"])))
    assert np.median(hand_err) < HAND_TOLERANCE_M, f"hand error median {np.median(hand_err) * 100:.1f} cm"
    assert np.median(turn_err) < HEAD_TOLERANCE_DEG and np.median(nick_err) < HEAD_TOLERANCE_DEG


def test_synthetic_hand_at_the_face_is_at_the_face(synthetic_run, avatar):
    """The hand-to-face segment: the hand is reprojected at the face's depth, not on the hand
    plane (which put it 27 cm off, median 18 cm)."""
    _, result, truth = synthetic_run
    errors = []
    for pose, qpos, row in zip(result.pose_frames, result.poses, truth, strict=True):
        if row["segment"] == "hand_to_face" and pose.targets["right"] is not None:
            true = np.array([float(row[f"right_hand_w{c}"]) for c in "xyz"])
            got = avatar.site_position(avatar.new_data(qpos), HAND_POINT_SITES["right"])
            errors.append(np.linalg.norm(got - true))
    assert len(errors) > 20
    assert np.median(errors) < 0.10 and np.max(errors) < 0.15, (np.median(errors), np.max(errors))


def test_real_signer_hands_at_the_face_do_not_jump(tmp_path, shared_data):
    """SOUP.mp4: a signer's hand in front of the face; its targets at the face's depth must stay
    outside the avatar's head, or the arm jumps from one IK solution to another.

    The paper's tracker (``skin.mode = "fixed"``) drives it: its cloud takes the overexposed right
    hand, which has no skin colour left for the default tracker to find (tests/test_tracking_criteria).
    """
    path = tmp_path / "paper.toml"
    path.write_text('[skin]\nmode = "fixed"\n')
    result = run(
        shared_data / "video/SOUP.mp4",
        tmp_path / "out",
        config=RunConfig.from_toml(path),
        render=False,
        keep_frames=True,
    )
    assert sum(f.targets["right"] is not None for f in result.pose_frames) > 20
    assert np.abs(np.diff(result.poses, axis=0)).max() < 0.3  # rad a frame


def _frontal_config(tmp_path):
    """comprendpas.mpg: a frontal camera at head height, about 3 m away.

    These tests hold the mapping and the IK against the recorded BAP file, with the paper's tracker
    (``skin.mode = "fixed"``) as their input. The default tracker's face skin lies 5 px higher and
    its head box is 5 % narrower in the calibration second (188 against 193 px, 76 against 80 px),
    which moves the IK's split of the shrug between shoulder flexion and abduction: the left
    shoulder flexion then correlates at 0.73 (0.83 with the paper's), the elbows at 0.92 and 0.87
    (0.96 and 0.97), measured 2026-12-21.
    """
    path = tmp_path / "frontal.toml"
    path.write_text(
        "[camera]\ntilt_down_deg = 0\nabove_head_m = 0.0\nfovy_deg = 40\n"
        'distance_m = 3.0\nplane_depth_m = 2.7\n[skin]\nmode = "fixed"\n'
    )
    return RunConfig.from_toml(path)


@pytest.fixture(scope="module")
def comprendpas_run(tmp_path_factory, shared_data, avatar):
    folder = tmp_path_factory.mktemp("comprendpas")
    config = _frontal_config(folder)
    result = run(shared_data / "video/comprendpas.mpg", folder, config=config, render=False, keep_frames=True)
    reference = read_bap(shared_data / "video/comprendpas.bap")
    return result, reference


def _correlation(ours, reference, bap_id):
    n = min(ours.n_frames, reference.n_frames)
    a = ours.values[:n, bap_id - 1].astype(float)
    b = reference.held_values()[:n, bap_id - 1].astype(float)  # unsent values hold
    return float(np.corrcoef(a, b)[0, 1])


def test_real_clip_elbows_and_left_shoulder_follow_the_recorded_baps(comprendpas_run):
    result, reference = comprendpas_run
    ours = read_bap(result.out_dir / "animation.bap")
    for bap_id in (32, 38, 39):  # l_shoulder_flexion, l/r_elbow_flexion
        assert _correlation(ours, reference, bap_id) >= BAP_CORRELATION, bap_id


@pytest.mark.xfail(
    strict=True,
    reason="the recording's right shoulder flexion differs by 43 deg between the first and the last "
    "frames, where the video shows the same pose and the tracked hand the same pixel (see the test "
    "below); its forward lift is depth a frontal camera does not see (measured 0.56-0.66; plane "
    "depths 2.4-2.9 m gave 0.23-0.62, an IK free along the viewing ray 0.55-0.61; our IK on the "
    "recording's own 3D hand positions gives 0.97)",
)
def test_real_clip_right_shoulder_flexion_follows_the_recorded_baps(comprendpas_run):
    result, reference = comprendpas_run
    assert _correlation(read_bap(result.out_dir / "animation.bap"), reference, 33) >= BAP_CORRELATION


def test_real_clip_right_shoulder_flexion_is_not_in_the_image(comprendpas_run):
    """Why the test above cannot pass: the clip starts and ends with the arms hanging, the tracked
    right hand on the same pixel, yet the recorded file lifts that arm forward by some 40 deg at
    the end. Our output, driven by the image, gives the same flexion at both ends."""
    result, reference = comprendpas_run
    with open(result.out_dir / "tracks.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    n = min(len(rows), reference.n_frames)
    hand = np.array([[float(r["right_hand_x"]), float(r["right_hand_y"])] for r in rows[:n]])
    first, last = slice(0, 5), slice(n - 5, n)
    assert np.linalg.norm(hand[first].mean(axis=0) - hand[last].mean(axis=0)) < 3.0  # px
    recorded = np.degrees(reference.held_values()[:n, 32].astype(float) * 1e-5)
    assert recorded[last].mean() - recorded[first].mean() > 35.0
    ours = np.degrees(read_bap(result.out_dir / "animation.bap").values[:n, 32].astype(float) * 1e-5)
    assert abs(ours[last].mean() - ours[first].mean()) < 5.0


def test_real_clip_hands_move_in_the_image_plane_like_the_recording(comprendpas_run, avatar):
    result, reference = comprendpas_run
    ref_poses, _ = animation_to_poses(avatar, bap=reference)
    n = min(len(ref_poses), result.frames)
    for side in ("right", "left"):
        site = HAND_POINT_SITES[side]
        ref = np.array([avatar.site_position(avatar.new_data(q), site) for q in ref_poses[:n]])
        ours = np.array([avatar.site_position(avatar.new_data(q), site) for q in result.poses[:n]])
        for axis in (0, 2):  # lateral and vertical: what one camera sees
            assert np.corrcoef(ref[:, axis], ours[:, axis])[0, 1] >= 0.85, (side, axis)


def test_bad_inputs_give_one_clear_line(tmp_path, shared_data):
    out = str(tmp_path / "out")
    assert_one_line_error(run_cli("run", str(tmp_path / "missing.mp4"), "--out", out), r"no such file")
    text = tmp_path / "notes.mp4"
    text.write_text("not a video\n")
    assert_one_line_error(run_cli("run", str(text), "--out", out), r"not a video")
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    assert_one_line_error(run_cli("run", str(empty), "--out", out), r"empty\.mp4")
    assert_one_line_error(run_cli("run", "--camera", "57", "--out", out), r"camera 57")
    no_face = str(shared_data / "video/no_face.mp4")
    assert_one_line_error(run_cli("run", no_face, "--out", out), r"no person found")
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    assert_one_line_error(
        run_cli("run", str(shared_data / "video/comprendpas.mpg"), "--out", str(blocker / "x")),
        r"cannot write to the output folder",
    )
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\ntilt_down_degrees = 30\n")
    assert_one_line_error(
        run_cli("run", str(shared_data / "video/comprendpas.mpg"), "--config", str(bad)),
        r"unknown key\(s\) \['tilt_down_degrees'\] in \[camera\]",
    )
    bad.write_text("[camera\n")
    assert_one_line_error(
        run_cli("run", str(shared_data / "video/comprendpas.mpg"), "--config", str(bad)), r"malformed TOML"
    )
    assert not (tmp_path / "out" / "summary.json").exists()


def test_behaviour_layers_show_in_the_written_animation(tmp_path, shared_data, avatar):
    """Speech moves the jaw, an expression holds the lip corners up, and a gesture plays on the
    arms the tracker does not drive (head_nodding.mp4 shows no hands)."""
    from retarget.behaviours import load_gesture, parse_expression, visemes_from_wav
    from retarget.run import BehaviourLayers

    speech = visemes_from_wav(shared_data / "fba/xface/sample.wav", fps=29.97)
    layers = BehaviourLayers(
        avatar,
        gestures=[(load_gesture("greeting", avatar=avatar), 2.0)],
        expression=parse_expression("joy:0.8"),
        audio=shared_data / "fba/xface/sample.wav",  # aligned by the run at the clip's 29.97 fps
    )
    clip = shared_data / "video/head_nodding.mp4"
    result = run(clip, tmp_path, render=False, behaviour_layers=layers, keep_frames=True)
    fap = read_fap(tmp_path / "animation.fap")
    jaw = fap.values[:, 2].astype(float)
    n = min(len(jaw), len(speech.faps))
    assert np.corrcoef(jaw[:n], speech.faps[:n, 2])[0, 1] > 0.9  # the jaw follows the speech
    assert np.all(fap.values[10:, 58] > 50)  # raise_l_cornerlip_o: joy holds the corners up
    flexion = result.poses[:, avatar.joint("r_shoulder_flexion").qpos_index]
    t = np.arange(len(flexion)) / result.fps
    assert flexion[(t > 2.4) & (t < 3.6)].max() > np.radians(25)  # the greeting's raised arm
    assert np.abs(flexion[t < 1.9] - flexion[0]).max() < np.radians(2)  # not before it starts
    assert np.abs(np.diff(result.poses, axis=0)).max() < 0.3  # no jumps


def test_side_by_side_frame_is_the_resized_input_beside_the_panel_and_reuses_its_buffer():
    import cv2

    from retarget.run_outputs import side_by_side

    rng = np.random.default_rng(0)
    overlay = rng.integers(0, 256, (360, 640, 3), dtype=np.uint8)  # BGR, 16:9
    panel = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)  # RGB
    out = side_by_side(overlay, panel)
    left = cv2.resize(overlay, (852, 480), interpolation=cv2.INTER_LINEAR)[..., ::-1]  # 853.3 -> 852, even
    np.testing.assert_array_equal(out, np.hstack([left, panel]))
    again = side_by_side(overlay[::-1].copy(), panel, out)
    assert again is out
    np.testing.assert_array_equal(out[:, 852:], panel)


def test_the_nick_cue_follows_the_camera_tilt() -> None:
    """A frontal webcam (tilt 0) gets equation 1 for the nick; the paper's camera keeps the default."""
    frontal = RunConfig(camera=dataclasses.replace(RunConfig().camera, tilt_down_deg=0.0))
    assert tracker_config(frontal).head_motion.nick_cue == "relative_motion"
    assert tracker_config(RunConfig()).head_motion == HeadMotionConfig()


@pytest.mark.parametrize(
    ("width", "height", "panel_height", "left_width"),
    [
        (103, 100, None, 124),
        (1280, 720, 488, 868),
        (640, 360, 480, 852),
        (641, 359, None, 638),
        (99, 77, 120, 154),
    ],
)
def test_the_side_by_side_writer_size_is_the_size_of_the_frames_it_is_given(
    width: int, height: int, panel_height: int | None, left_width: int
) -> None:
    """One width for the side-by-side writer and each composed frame (103x100: 282 vs 284 once)."""
    from retarget.run_outputs import avatar_size, left_panel_width, side_by_side

    panel_w, panel_h = avatar_size(height) if panel_height is None else (640, panel_height)
    writer_w = left_panel_width(width, height, panel_h) + panel_w  # the size run() opens the writer at
    assert writer_w == left_width + panel_w  # the input resized to the panel's height, rounded, even
    overlay = np.zeros((height, width, 3), np.uint8)
    panel = np.zeros((panel_h, panel_w, 3), np.uint8)
    assert side_by_side(overlay, panel).shape == (panel_h, writer_w, 3)


def test_the_summary_tracking_block_agrees_with_tracks_csv(synthetic_run):
    """Per hand the share of frames known (any state but lost) and tracked, the head's, counted
    from the run's own tracks.csv."""
    _, result, _ = synthetic_run
    summary = json.loads((result.out_dir / "summary.json").read_text())
    block = summary["tracking"]
    with open(result.out_dir / "tracks.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for side in ("right", "left"):
        states = [row[f"{side}_hand_state"] for row in rows]
        known = sum(s != "lost" for s in states) / len(rows)
        tracked = sum(s == "tracked" for s in states) / len(rows)
        assert block[f"{side}_hand"] == {"known_fraction": known, "tracked_fraction": tracked}
        assert 0.0 < tracked <= known
    assert block["head_found_fraction"] == sum(r["head_state"] != "lost" for r in rows) / len(rows)
    assert summary["interrupted"] is False and summary["stopped_by"] is None
    assert summary["frames_written"] == {name: result.frames for name in OUTPUTS if name != "summary.json"}
    statuses = block["face_status"]  # counted where the tracker reports one (Observation.face_status)
    assert statuses == {} or sum(statuses.values()) == result.frames


def test_no_person_found_frees_the_renderer_and_writes_nothing(tmp_path, shared_data):
    """The error keeps its traceback (and with it the run's frames) alive: no GL context may be
    held by it, and no file is left."""
    import gc

    import mujoco

    from retarget.exceptions import RetargetError

    def live_contexts() -> int:
        return sum(isinstance(r, mujoco.Renderer) and r._gl_context is not None for r in gc.get_objects())

    before = live_contexts()
    with pytest.raises(RetargetError, match="no person found in 15 frames") as caught:
        run(shared_data / "video/no_face.mp4", tmp_path / "out", max_frames=15)
    assert caught.value.__traceback__ is not None
    assert live_contexts() == before
    assert not (tmp_path / "out").exists()


def test_max_frames_below_one_is_refused(tmp_path, shared_data):
    from retarget.exceptions import RetargetError

    with pytest.raises(RetargetError, match="max_frames must be at least 1"):
        run(shared_data / "video/SOUP.mp4", tmp_path / "out", max_frames=0)
    assert not (tmp_path / "out").exists()


def test_demo_scores_the_run_against_the_ground_truth(tmp_path, synthetic_clip):
    """`retarget demo`'s scoring on the session's synthetic clip (no render: test_run renders it)."""
    from retarget.demo import run_demo

    report = run_demo(tmp_path, clip=synthetic_clip, render=False)
    for side in ("right", "left"):
        median, p90 = report.hand_error_cm[side]
        assert 0 < median <= p90 < 100, (side, median, p90)
    assert report.turn_error_deg[0] < HEAD_TOLERANCE_DEG and report.nick_error_deg[0] < HEAD_TOLERANCE_DEG
    assert (tmp_path / "summary.json").is_file() and not (tmp_path / "avatar.mp4").exists()
