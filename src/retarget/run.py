"""``retarget run``: video or camera in; BAP/FAP, BVH, tracks, videos and a summary out.

Frames -> :class:`tracking.Tracker` -> :class:`retarget.pipeline.Pipeline` -> avatar poses, then
the outputs of one run folder:

- ``animation.bap`` / ``animation.fap``: the standard MPEG-4 text files,
- ``animation.bvh``: the avatar's skeleton and motion,
- ``tracks.csv``: the tracker's per-frame output,
- ``avatar.mp4``: the avatar alone; ``side_by_side.mp4``: the input with the paper's overlays
  (boxes, skin pixels, features) next to the avatar,
- ``angles.png``: head turn and nick over time as FAP values (the paper's figure 6),
- ``summary.json``: frames, source fps, per-stage milliseconds, fraction of frames with each hand
  tracked, the calibration, the nick cue (from the camera's tilt), the physics; written last.

With ``[physics] enabled`` (the default) the pose of every frame (IK and behaviours) is the
reference of the simulated avatar (:class:`retarget.physics.PhysicsStage`) and every output shows
the simulated pose; disabled, the reference is written as it is (the kinematic avatar).

Every file is written under a temporary name and renamed when complete. This module is one of
the edges allowed to use OpenCV (drawing the overlay and the plot).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np
import numpy.typing as npt

from retarget.atomic import write_text_atomic
from retarget.avatar import Avatar, load_avatar
from retarget.behaviours.audio import read_wav
from retarget.behaviours.gestures import Gesture
from retarget.behaviours.idle import IdleSettings
from retarget.behaviours.live_visemes import MicrophoneVisemes
from retarget.behaviours.microphone import Microphone
from retarget.behaviours.mixer import BehaviourMixer
from retarget.behaviours.visemes import visemes_from_audio
from retarget.config import RunConfig
from retarget.exceptions import RetargetError
from retarget.export import write_bvh
from retarget.fba import write_bap, write_fap
from retarget.fba.conversion import poses_to_animations
from retarget.physics import SIDES, PhysicsStage
from retarget.pipeline import Pipeline, PoseFrame
from retarget.render import AvatarRenderer, Mp4Writer, RenderSettings, write_png

if TYPE_CHECKING:
    from retarget.export.bvh_target import TargetSkeleton
    from tracking import TrackerConfig

logger = logging.getLogger(__name__)

OUTPUTS = (
    "animation.bap",
    "animation.fap",
    "animation.bvh",
    "tracks.csv",
    "avatar.mp4",
    "side_by_side.mp4",
    "angles.png",
    "summary.json",
)


@dataclass
class RunResult:
    """What :func:`run` produced.

    Attributes:
        out_dir: the run folder.
        frames: frames processed.
        fps: the source's frame rate [Hz].
        poses: (n, nq) avatar poses written and rendered: live motion with the behaviour layers,
            simulated when the physics is on.
        pose_frames: the pipeline's per-frame output (live motion alone).
        summary: the content of ``summary.json``.
        reference_poses: (n, nq) the kinematic poses the simulation followed (physics on), else
            ``None`` (then ``poses`` are the kinematic poses).
    """

    out_dir: Path
    frames: int
    fps: float
    poses: npt.NDArray[np.float64]
    pose_frames: list[PoseFrame]
    summary: dict = field(default_factory=dict)
    reference_poses: npt.NDArray[np.float64] | None = None


def _check_writable(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out_dir, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise RetargetError(f"cannot write to the output folder {out_dir}: {err.strerror or err}") from err


def _avatar_size(height: int) -> tuple[int, int]:
    """An even 4:3 render size for the avatar panel, within the 1280x720 offscreen buffer."""
    h = min(720, max(120, height - height % 2))
    w = min(1280, (h * 4 // 3) // 2 * 2)
    return w, h


def run(
    source: str | Path | int,
    out_dir: str | Path,
    *,
    config: RunConfig | None = None,
    avatar: Avatar | None = None,
    max_frames: int | None = None,
    render: bool = True,
    avatar_camera: str = "front",
    avatar_size: tuple[int, int] | None = None,
    behaviour_layers: BehaviourLayers | None = None,
    on_frame: Callable[[float, npt.NDArray[np.float64]], None] | None = None,
    progress: Callable[[int, int | None], None] | None = None,
    live_report: Callable[[str], None] | None = None,
    bvh_skeleton: TargetSkeleton | None = None,
) -> RunResult:
    """Run the whole pipeline on a video file (or an image folder, or a camera index).

    Args:
        source: a video path, an image folder, or a camera index (live).
        out_dir: the run folder (created).
        config: run settings (camera set-up, mapping, smoothing).
        avatar: the avatar (default: the shipped one).
        max_frames: stop after this many frames.
        render: write the two videos (off: animation files only, much faster).
        avatar_camera: the avatar camera for the videos.
        avatar_size: (width, height) of the avatar render [px]; default 4:3 at the input's height.
        behaviour_layers: gestures, expression and speech layered over the live motion (default:
            idle blinking and head motion where tracking is lost).
        on_frame: called with (time [s], final pose) of every frame as it is made (e.g. to send it).
        progress: called as ``progress(done, total_or_None)`` per frame.
        live_report: for live sources, called about once a second with an fps/latency line.
        bvh_skeleton: write ``animation.bvh`` on this skeleton (``--bvh-skeleton``) instead of the
            avatar's own.

    Raises:
        RetargetError: the source cannot be opened or has no frames, no person was found, or the
            output folder cannot be written. Tracking errors are re-raised as RetargetError.
    """
    from tracking import Tracker, TrackingError, draw_overlay, open_source, write_tracks_csv

    out = Path(out_dir)
    _check_writable(out)
    config = config or RunConfig()
    avatar = avatar or load_avatar()
    live = isinstance(source, int)
    try:
        src = open_source(source)
    except TrackingError as err:
        raise RetargetError(str(err)) from err
    calibration = None if isinstance(source, int) else _calibrate(source, config, avatar, max_frames)
    observations: list = []
    pose_frames: list[PoseFrame] = []
    mixed_poses: list[npt.NDArray[np.float64]] = []
    reference_poses: list[npt.NDArray[np.float64]] = []
    behaviours = behaviour_layers or BehaviourLayers(avatar)
    stage_ms: dict[str, list[float]] = {
        "decode": [],
        "track": [],
        "behaviours": [],
        "physics": [],
        "render": [],
        "latency": [],
    }
    physics: PhysicsStage | None = None
    tracker = Tracker(tracker_config(config))
    pipeline: Pipeline | None = None
    renderer = avatar_writer = side_writer = None
    side_frame: npt.NDArray[np.uint8] | None = None
    last_report = time.perf_counter()
    fps = 25.0
    try:
        with src:
            fps = float(src.fps)
            behaviours.start(fps)
            if config.physics.enabled:
                physics = PhysicsStage(avatar, fps=fps, config=config.physics, scene=config.scene)
            scene_model = physics.model if physics is not None else avatar.model  # the desk shows
            data = mujoco.MjData(scene_model)
            total = None if live else getattr(src, "frame_count_hint", None)
            frames_iter = iter(src)
            while max_frames is None or len(observations) < max_frames:
                t0 = time.perf_counter()
                try:
                    frame = next(frames_iter)
                except StopIteration:
                    break
                except TrackingError as err:
                    raise RetargetError(str(err)) from err
                t1 = time.perf_counter()
                image = frame.image
                if pipeline is None:
                    height, width = image.shape[:2]
                    pipeline = Pipeline((width, height), config=config, avatar=avatar)
                    if calibration is not None:
                        pipeline.mapping.adopt_calibration(calibration)
                    if render:
                        size = avatar_size or _avatar_size(height)
                        renderer = AvatarRenderer(scene_model, RenderSettings(*size))
                        avatar_writer = Mp4Writer(out / "avatar.mp4", fps=fps, size=size)
                        side_w = _left_panel_width(width, height, size[1]) + size[0]
                        side_writer = Mp4Writer(out / "side_by_side.mp4", fps=fps, size=(side_w, size[1]))
                try:
                    obs = tracker.process(image, frame.timestamp_s)
                except TrackingError as err:
                    raise RetargetError(f"frame {frame.index}: {err}") from err
                t2 = time.perf_counter()
                pose = pipeline.process(obs)  # times its own stages (map_filter, ik, head)
                observations.append(obs)
                pose_frames.append(pose)
                t_mix = time.perf_counter()
                mixed = behaviours.mix(pose, obs)
                t_physics = time.perf_counter()
                if physics is not None:
                    reference_poses.append(mixed)
                    mixed = physics.step(mixed, drive=behaviours.arm_drive(pose)).qpos
                physics_s = time.perf_counter() - t_physics
                mixed_poses.append(mixed)
                if on_frame is not None:
                    on_frame(pose.time_s, mixed)
                t3 = time.perf_counter()
                stage_ms["behaviours"].append((t3 - t_mix - physics_s) * 1e3)
                if physics is not None:
                    stage_ms["physics"].append(physics_s * 1e3)
                if renderer is not None:
                    data.qpos[:] = mixed
                    mujoco.mj_kinematics(scene_model, data)
                    panel = renderer.render(data, avatar_camera)
                    avatar_writer.write(panel)  # type: ignore[union-attr]
                    overlay = draw_overlay(image, obs, tracker.debug)
                    side_frame = _side_by_side(overlay, panel, side_frame)
                    side_writer.write(side_frame)  # type: ignore[union-attr]
                t4 = time.perf_counter()
                stage_ms["decode"].append((t1 - t0) * 1e3)
                stage_ms["track"].append((t2 - t1) * 1e3)
                stage_ms["render"].append((t4 - t3) * 1e3)
                stage_ms["latency"].append((t4 - t1) * 1e3)
                if progress is not None:
                    progress(len(observations), total)
                if live and live_report is not None and t4 - last_report > 1.0:
                    recent = stage_ms["latency"][-30:]
                    capacity = 1e3 / max(float(np.mean(recent)), 1e-3)
                    live_report(
                        f"{len(observations)} frames, {capacity:.1f} fps capacity, "
                        f"latency {np.median(recent):.1f} ms"
                    )
                    last_report = t4
    except BaseException:
        for writer in (avatar_writer, side_writer):
            if writer is not None:
                writer.close(keep=False)
        if renderer is not None:
            renderer.close()
        raise
    finally:
        behaviours.close()  # stops a microphone
    if pipeline is None or not observations:
        raise RetargetError(f"{source}: no frames could be read (empty or not a video)")
    if not any(o.head.state.value != "lost" for o in observations):
        for writer in (avatar_writer, side_writer):
            if writer is not None:
                writer.close(keep=False)
        raise RetargetError(
            f"{source}: no person found in {len(observations)} frames (no head and hands in skin colour)"
        )
    for writer in (avatar_writer, side_writer):
        if writer is not None:
            writer.close()
    if renderer is not None:
        renderer.close()
    poses = np.array(mixed_poses)
    bap, fap = poses_to_animations(avatar, poses, fps=fps, name="animation")
    write_bap(bap, out / "animation.bap", version="3.2")
    write_fap(fap, out / "animation.fap")
    if bvh_skeleton is None:
        write_bvh(avatar, poses, out / "animation.bvh", fps=fps)
    else:
        bvh_skeleton.write(avatar, poses, out / "animation.bvh", fps=fps)
    write_tracks_csv(out / "tracks.csv", observations)
    write_png(out / "angles.png", plot_angles(fap.values[:, 47], fap.values[:, 48], fps=fps))
    summary = _summary(
        source,
        observations,
        pose_frames,
        pipeline,
        stage_ms,
        fps,
        render,
        tracker.config.head_motion.nick_cue,
    )
    summary["physics"] = physics.report() if physics is not None else {"enabled": False}
    _write_json(out / "summary.json", summary)
    return RunResult(
        out_dir=out,
        frames=len(observations),
        fps=fps,
        poses=poses,
        pose_frames=pose_frames,
        summary=summary,
        reference_poses=np.array(reference_poses) if physics is not None else None,
    )


class BehaviourLayers:
    """The behaviour layers of a run: gestures at times, an expression, visemes from speech.

    Args:
        avatar: the avatar.
        gestures: (gesture, start time [s]) pairs.
        expression: FAP 2 codes (select, intensity 0-63), or ``None`` for neutral.
        viseme_faps: (n_frames, 68) mouth FAPs from speech, indexed by frame; ``None`` for none.
        audio: a speech WAV instead of ``viseme_faps``: read now (a bad file fails before the
            run), turned into visemes by :meth:`start` at the video's frame rate.
        microphone: live speech instead: an ffmpeg capture device ``FORMAT:INPUT`` (see
            :class:`~retarget.behaviours.microphone.Microphone`), opened now (no microphone
            fails before the camera opens), analysed frame by frame; :meth:`close` stops it.
        seed: idle behaviour seed.

    Raises:
        RetargetError: both ``audio`` and ``microphone``.
        AudioError: the WAV cannot be read, or the microphone cannot be opened.
    """

    def __init__(
        self,
        avatar: Avatar,
        *,
        gestures: Sequence[tuple[Gesture, float]] = (),
        expression: tuple[int, int] | None = None,
        viseme_faps: npt.NDArray[np.float64] | None = None,
        audio: str | Path | None = None,
        microphone: str | None = None,
        seed: int = 0,
    ) -> None:
        if audio is not None and microphone is not None:
            raise RetargetError("give speech as a WAV file or from a microphone, not both")
        self.mixer = BehaviourMixer(avatar, idle=IdleSettings(seed=seed))
        for gesture, at_s in gestures:
            self.mixer.trigger(gesture, at_s)
        self._gestures = list(gestures)
        self._arm_joints = {
            side: np.array([j.side == side for j in avatar.joints], dtype=bool) for side in SIDES
        }
        if expression is not None:
            self.mixer.set_expression(*expression)
        self.viseme_faps = viseme_faps
        self._audio = read_wav(audio) if audio is not None else None
        self._microphone = Microphone(microphone) if microphone is not None else None
        self._live_mouth: MicrophoneVisemes | None = None
        self._frame = 0

    def start(self, fps: float) -> None:
        """Called once the video's frame rate is known: align the speech with the frames."""
        if self._audio is not None and self.viseme_faps is None:
            self.viseme_faps = visemes_from_audio(self._audio, fps=fps).faps.astype(np.float64)
        if self._microphone is not None:
            self._live_mouth = MicrophoneVisemes(self._microphone, fps)

    def mix(self, pose: PoseFrame, obs) -> npt.NDArray[np.float64]:  # noqa: ANN001 - an Observation
        """The final pose of one frame."""
        parts = {f"{side}_arm" for side in ("right", "left") if pose.targets[side] is not None}
        if obs.head.state.value != "lost":
            parts.add("head")
        faps = None
        if self._live_mouth is not None:
            faps = self._live_mouth.faps_now()
        elif self.viseme_faps is not None and self._frame < len(self.viseme_faps):
            faps = self.viseme_faps[self._frame]
        self._frame += 1
        return self.mixer.mix(pose.time_s, live_qpos=pose.qpos, live_parts=parts, viseme_faps=faps)

    def arm_drive(self, pose: PoseFrame) -> dict[str, bool]:
        """Per side, whether something drives that arm this frame: a tracked hand or a gesture.

        The physics releases an arm that nothing drives (:class:`retarget.physics.PhysicsStage`).
        """
        playing = [g.animated for g, at in self._gestures if at <= pose.time_s <= at + g.duration_s]
        return {
            side: pose.targets[side] is not None
            or any(bool(np.any(mask & self._arm_joints[side])) for mask in playing)
            for side in SIDES
        }

    def close(self) -> None:
        """Stop the microphone, if any (idempotent)."""
        if self._microphone is not None:
            self._microphone.close()


def tracker_config(config: RunConfig) -> TrackerConfig:
    """The tracker's settings for a run: the defaults, with the nick cue for the run's camera.

    A camera looking down by the paper's 30 degrees keeps the foreshortening cue; a frontal one
    (tilted less than 15 degrees) gets equation 1 (:meth:`tracking.HeadMotionConfig.for_camera`).
    """
    from tracking import HeadMotionConfig, TrackerConfig

    return TrackerConfig(head_motion=HeadMotionConfig().for_camera(config.camera.tilt_down_deg))


def _calibrate(source: str | Path, config: RunConfig, avatar: Avatar, max_frames: int | None):  # noqa: ANN202
    """A first pass over the first ``calibration_s`` of a file: the operator mapping's calibration.

    With it, the main pass drives the avatar from the first frame instead of after calibrating.
    Returns the calibrated :class:`retarget.mapping.OperatorMapping`, or ``None`` if no head was seen.
    """
    from retarget.mapping import OperatorMapping
    from tracking import Tracker, TrackingError, open_source

    mapping = None
    try:
        with open_source(source) as src:
            fps = float(src.fps)
            limit = int(np.ceil(config.mapping.calibration_s * fps))
            if max_frames is not None:
                limit = min(limit, max_frames)
            tracker = Tracker(tracker_config(config))
            for frame in src:
                if frame.index >= limit:
                    break
                if mapping is None:
                    height, width = frame.image.shape[:2]
                    mapping = OperatorMapping(avatar, config.camera, config.mapping, (width, height))
                mapping.observe(tracker.process(frame.image, frame.timestamp_s))
    except TrackingError as err:
        raise RetargetError(str(err)) from err
    if mapping is None:
        return None
    mapping.force_calibration()
    return mapping if mapping.calibrated else None


def _left_panel_width(width: int, height: int, panel_height: int) -> int:
    """Width [px] of a width x height input resized to ``panel_height``, rounded, then down to even.

    The one formula for the side-by-side video's writer size and for each frame it is given.
    """
    return int(round(width * (panel_height / height))) // 2 * 2


def _side_by_side(
    overlay_bgr: npt.NDArray[np.uint8],
    panel_rgb: npt.NDArray[np.uint8],
    out: npt.NDArray[np.uint8] | None = None,
) -> npt.NDArray[np.uint8]:
    """The input with overlays (resized to the avatar panel's height) left, the avatar right [RGB].

    ``out``: a frame of the right size to fill (reused from frame to frame), else a new one.
    """
    h = panel_rgb.shape[0]
    w = _left_panel_width(overlay_bgr.shape[1], overlay_bgr.shape[0], h)
    if out is None or out.shape != (h, w + panel_rgb.shape[1], 3):
        out = np.empty((h, w + panel_rgb.shape[1], 3), np.uint8)
    left = cv2.resize(overlay_bgr, (w, h), interpolation=cv2.INTER_LINEAR)
    out[:, :w] = cv2.cvtColor(left, cv2.COLOR_BGR2RGB)
    out[:, w:] = panel_rgb
    return out


def plot_angles(
    head_pitch: npt.ArrayLike, head_yaw: npt.ArrayLike, *, fps: float, size: tuple[int, int] = (900, 360)
) -> npt.NDArray[np.uint8]:
    """An RGB plot of head nick (FAP 48, head_pitch) and turn (FAP 49, head_yaw) over time [AU]."""
    width, height = size
    img = np.full((height, width, 3), 255, np.uint8)
    pitch, yaw = np.asarray(head_pitch, float), np.asarray(head_yaw, float)
    n = len(pitch)
    left, right, top, bottom = 70, 20, 30, 40
    vmax = max(1000.0, float(np.max(np.abs(np.concatenate([pitch, yaw])))) if n else 1000.0) * 1.1

    def xy(k: float, v: float) -> tuple[int, int]:
        x = left + (width - left - right) * (k / max(n - 1, 1))
        y = top + (height - top - bottom) * (0.5 - 0.5 * v / vmax)
        return int(round(x)), int(round(y))

    grey, black = (200, 200, 200), (0, 0, 0)
    cv2.line(img, xy(0, 0), xy(max(n - 1, 1), 0), grey, 1)
    cv2.rectangle(img, (left, top), (width - right, height - bottom), black, 1)
    for value in (-vmax / 1.1, vmax / 1.1):
        cv2.putText(img, f"{value:+.0f}", (5, xy(0, value)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1)
    for seconds in range(0, int(n / fps) + 1, max(1, int(n / fps / 10) or 1)):
        x = xy(seconds * fps, 0)[0]
        cv2.putText(
            img, f"{seconds}s", (x - 8, height - bottom + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, black, 1
        )
    curves = (
        (pitch, (200, 30, 30), "nick: FAP 48 head_pitch [1e-5 rad]", left + 5),
        (yaw, (30, 30, 200), "turn: FAP 49 head_yaw [1e-5 rad]", left + 330),
    )
    for values, colour, label, label_x in curves:
        if n > 1:
            pts = np.array([xy(k, v) for k, v in enumerate(values)], np.int32)
            cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        cv2.putText(img, label, (label_x, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
    return img


def _summary(source, observations, pose_frames, pipeline, stage_ms, fps, render, nick_cue) -> dict:  # noqa: ANN001
    n = len(observations)
    tracked = {
        side: sum(getattr(o, f"{side}_hand").state.value == "tracked" for o in observations) / n
        for side in ("right", "left")
    }
    stages = {
        k: {"median_ms": float(np.median(v)), "p90_ms": float(np.percentile(v, 90))}
        for k, v in stage_ms.items()
        if v
    }
    stages.update(pipeline.timer.summary())
    return {
        "source": str(source),
        "frames": n,
        "source_fps": fps,
        "duration_s": n / fps,
        "rendered": bool(render),
        "hand_tracked_fraction": tracked,
        "head_tracked_fraction": sum(o.head.state.value != "lost" for o in observations) / n,
        "nick_cue": nick_cue,
        "calibration": {
            "calibrated": pipeline.mapping.calibrated,
            "scale": pipeline.mapping.scale,
        },
        "stages": stages,
        "outputs": [name for name in OUTPUTS if render or not name.endswith(".mp4")],
    }


def _write_json(path: Path, payload: dict) -> None:
    write_text_atomic(path, json.dumps(payload, indent=2) + "\n")


def stderr_progress(label: str) -> Callable[[int, int | None], None]:
    """A progress callback printing a one-line counter on a terminal's stderr."""
    enabled = sys.stderr.isatty()

    def report(done: int, total: int | None) -> None:
        if enabled and (done % 10 == 0 or done == total):
            suffix = f"/{total}" if total else ""
            sys.stderr.write(f"\r{label}: {done}{suffix} frames")
            sys.stderr.flush()

    return report
