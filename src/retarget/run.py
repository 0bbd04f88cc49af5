"""``retarget run``: video or camera in; BAP/FAP, BVH, tracks, videos and a summary out.

Frames -> :class:`tracking.Tracker` -> :class:`retarget.pipeline.Pipeline` -> behaviours ->
physics -> the outputs of one run folder, each written frame by frame as the frames come
(:func:`retarget.frame_loop.drive`):

- ``animation.bap`` / ``animation.fap``: the standard MPEG-4 text files,
- ``animation.bvh``: the avatar's skeleton and motion (written at the end from spooled poses),
- ``tracks.csv``: the tracker's per-frame output,
- ``avatar.mp4``: the avatar alone; ``side_by_side.mp4``: the input with the paper's overlays
  (boxes, skin pixels, features) next to the avatar,
- ``angles.png``: head turn and nick over time as FAP values (the paper's figure 6),
- ``summary.json``: frames, source fps, per-stage milliseconds, how well the hands and the head
  were tracked, the calibration, the nick cue (from the camera's tilt), the physics, whether the
  run was interrupted; written last.

Every file is written under a temporary name and renamed when complete. A run stopped midway
(Ctrl-C, SIGTERM, an error) still finishes every output that has frames, and ``summary.json``
says ``"interrupted": true``; memory stays flat however long a live run lasts (nothing is kept
per frame: see :mod:`retarget.stats` for the timings' percentiles).

With ``[physics] enabled`` (the default) the pose of every frame (IK and behaviours) is the
reference of the simulated avatar (:class:`retarget.physics.PhysicsStage`) and every output shows
the simulated pose; disabled, the reference is written as it is (the kinematic avatar).
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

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
from retarget.fba.conversion import fba_map
from retarget.frame_loop import LoopFrame, LoopOutcome, Sink, drive
from retarget.physics import SIDES, PhysicsStage
from retarget.pipeline import Pipeline, PoseFrame
from retarget.render import RenderSettings
from retarget.run_outputs import AnglesPlotSink, SideBySideSink, TracksSink
from retarget.run_outputs import avatar_size as default_avatar_size
from retarget.run_summary import RunStats, run_summary
from retarget.sinks import AvatarVideoSink, BvhSink, CallbackSink, FbaFileSink, PoseRecorder, output_folder
from tracking.observation import TargetState

if TYPE_CHECKING:
    from retarget.export.bvh_target import TargetSkeleton
    from tracking import TrackerConfig, VideoSource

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
            simulated when the physics is on; ``None`` unless ``keep_frames``.
        pose_frames: the pipeline's per-frame output (live motion alone); empty unless
            ``keep_frames``.
        summary: the content of ``summary.json``.
        reference_poses: (n, nq) the kinematic poses the simulation followed (physics on and
            ``keep_frames``), else ``None`` (with the physics off ``poses`` are the kinematic poses).
    """

    out_dir: Path
    frames: int
    fps: float
    poses: npt.NDArray[np.float64] | None = None
    pose_frames: list[PoseFrame] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    reference_poses: npt.NDArray[np.float64] | None = None


def run(
    source: str | Path | int | VideoSource,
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
    keep_frames: bool = False,
    bvh_skeleton: TargetSkeleton | None = None,
) -> RunResult:
    """Run the whole pipeline on a video file (or an image folder, or a camera index).

    The outputs are written as the frames come. If the run is stopped midway (``KeyboardInterrupt``,
    another exception, or SIGTERM where it raises one), every output that has frames is finished
    all the same, ``summary.json`` says ``"interrupted": true`` with the frames written, and the
    exception goes on up.

    Args:
        source: a video path, an image folder, a camera index (live), or an open
            :class:`tracking.VideoSource` (read once, to its end, and closed: like a camera, no
            first calibration pass).
        out_dir: the run folder (created).
        config: run settings (camera set-up, mapping, smoothing).
        avatar: the avatar (default: the shipped one).
        max_frames: stop after this many frames (at least 1).
        render: write the two videos (off: animation files only, much faster).
        avatar_camera: the avatar camera for the videos.
        avatar_size: (width, height) of the avatar render [px]; default 4:3 at the input's height.
        behaviour_layers: gestures, expression and speech layered over the live motion (default:
            idle blinking and head motion where tracking is lost).
        on_frame: called with (time [s], final pose) of every frame as it is made (e.g. to send it).
        progress: called as ``progress(done, total_or_None)`` per frame.
        live_report: for live sources, called about once a second with an fps/latency line.
        keep_frames: keep every frame's poses in the result (memory grows with the run: for
            tests and short clips, not live runs).
        bvh_skeleton: write ``animation.bvh`` on this skeleton (``--bvh-skeleton``) instead of the
            avatar's own.

    Raises:
        RetargetError: the source cannot be opened or has no frames, no person was found in any
            frame (nothing is written then), ``max_frames`` < 1, or the output folder cannot be
            written.
        TrackingError: as the tracker raises it (e.g. :class:`tracking.VideoSourceError`: the
            source cannot be opened or read; :class:`tracking.FrameError`: a bad frame).
    """
    from tracking import Tracker, VideoSource, draw_overlay, open_source

    if max_frames is not None and max_frames < 1:
        raise RetargetError(f"max_frames must be at least 1 (or None for every frame); got {max_frames}")
    config = config or RunConfig()
    avatar = avatar or load_avatar()
    behaviours = behaviour_layers or BehaviourLayers(avatar)
    given = isinstance(source, VideoSource)
    live = isinstance(source, int)
    with ExitStack() as stack:
        stack.callback(behaviours.close)  # stops a microphone
        out = output_folder(stack, out_dir)
        src = source if isinstance(source, VideoSource) else open_source(source)
        stack.enter_context(src)
        calibration = None if live or given else _calibrate(source, config, avatar, max_frames)  # type: ignore[arg-type]
        fps = float(src.fps)
        behaviours.start(fps)
        physics = None
        if config.physics.enabled:
            physics = PhysicsStage(avatar, fps=fps, config=config.physics, scene=config.scene)
        scene_model = physics.model if physics is not None else avatar.model  # the desk shows
        width, height = src.size
        pipeline = Pipeline((width, height), config=config, avatar=avatar)
        if calibration is not None:
            pipeline.mapping.adopt_calibration(calibration)
        tracker = Tracker(tracker_config(config))

        sinks: list[Sink] = []
        if on_frame is not None:
            _add(stack, sinks, CallbackSink(on_frame))  # first: the network sees the frame first
        _add(stack, sinks, FbaFileSink(out, name="animation", fps=fps))
        _add(stack, sinks, BvhSink(avatar, out / "animation.bvh", fps=fps, skeleton=bvh_skeleton))
        _add(stack, sinks, TracksSink(out / "tracks.csv"))
        if render:
            settings = RenderSettings(*(avatar_size or default_avatar_size(height)))
            mp4 = out / "avatar.mp4"
            video = _add(
                stack, sinks, AvatarVideoSink(scene_model, settings, camera=avatar_camera, video=mp4, fps=fps)
            )

            def overlay(frame: LoopFrame) -> npt.NDArray[np.uint8]:
                return draw_overlay(frame.image, frame.observation, tracker.debug)  # type: ignore[arg-type]

            side = SideBySideSink(
                out / "side_by_side.mp4", fps=fps, input_size=(width, height), avatar=video, overlay=overlay
            )
            _add(stack, sinks, side)
        _add(stack, sinks, AnglesPlotSink(out / "angles.png", fps=fps))
        recorder = _add(stack, sinks, PoseRecorder()) if keep_frames else None

        stats = RunStats()
        frames = _frames(src, tracker, pipeline, behaviours, physics, stats, avatar, max_frames)
        total = None if live else getattr(src, "frame_count_hint", None)
        summary: dict[str, Any] = {}

        def report(outcome: LoopOutcome) -> None:
            nick_cue = tracker.config.head_motion.nick_cue
            summary.update(run_summary(source, outcome, stats, pipeline, fps, render, nick_cue))
            summary["physics"] = physics.report() if physics is not None else {"enabled": False}
            written = {*outcome.outputs, "summary.json"}
            summary["outputs"] = [name for name in OUTPUTS if name in written]
            write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")

        def check(outcome: LoopOutcome) -> None:
            if not outcome.frames:
                raise RetargetError(f"{source}: no frames could be read (empty or not a video)")
            if not stats.head_found.hits:
                raise RetargetError(
                    f"{source}: no person found in {outcome.frames} frames (no head and hands in skin colour)"
                )

        outcome = drive(
            frames,
            sinks,
            check=check,
            report=report,
            progress=_progress_reporter(progress, live_report if live else None, total),
        )
    return RunResult(
        out_dir=out,
        frames=outcome.frames,
        fps=fps,
        poses=np.array(recorder.poses) if recorder is not None else None,
        pose_frames=recorder.pose_frames if recorder is not None else [],
        summary=summary,
        reference_poses=(
            np.array(recorder.reference_poses) if recorder is not None and physics is not None else None
        ),
    )


_SinkT = TypeVar("_SinkT", bound=Sink)


def _add(stack: ExitStack, sinks: list[Sink], sink: _SinkT) -> _SinkT:
    """Enter ``sink`` in ``stack`` (whatever happens, it leaves no temporary file) and list it."""
    stack.enter_context(sink)
    sinks.append(sink)
    return sink


def _frames(
    src: VideoSource,
    tracker: Any,  # noqa: ANN401 - a tracking.Tracker
    pipeline: Pipeline,
    behaviours: BehaviourLayers,
    physics: PhysicsStage | None,
    stats: RunStats,
    avatar: Avatar,
    max_frames: int | None,
) -> Iterator[LoopFrame]:
    """The frame source of a run: decode, track, map and solve, mix the behaviours, simulate."""
    from retarget.net.frame import FbaFrame

    fmap = fba_map(avatar)
    frames_iter = iter(src)
    k = 0
    while max_frames is None or k < max_frames:
        t0 = time.perf_counter()
        try:
            frame = next(frames_iter)
        except StopIteration:
            return
        t1 = time.perf_counter()
        obs = tracker.process(frame.image, frame.timestamp_s)  # a bad frame: FrameError, with its index
        t2 = time.perf_counter()
        pose = pipeline.process(obs)  # times its own stages (map_filter, ik, head)
        t_mix = time.perf_counter()
        mixed = behaviours.mix(pose, obs)
        t_physics = time.perf_counter()
        reference = None
        if physics is not None:
            reference = mixed
            mixed = physics.step(mixed, drive=behaviours.arm_drive(pose)).qpos
        t3 = time.perf_counter()
        stats.stage_ms["decode"].add((t1 - t0) * 1e3)
        stats.stage_ms["track"].add((t2 - t1) * 1e3)
        stats.stage_ms["behaviours"].add((t_physics - t_mix) * 1e3)
        if physics is not None:
            stats.stage_ms["physics"].add((t3 - t_physics) * 1e3)
        stats.observe(obs)
        fba = FbaFrame(
            bap_values=fmap.pose_to_baps(mixed),
            bap_mask=fmap.bap_mask,
            fap_values=fmap.pose_to_faps(mixed),
            fap_mask=fmap.fap_mask,
            timestamp_ms=int(round(pose.time_s * 1e3)) & 0xFFFFFFFF,
        )
        yield LoopFrame(
            index=k,
            time_s=pose.time_s,
            qpos=mixed,
            fba=fba,
            observation=obs,
            image=frame.image,
            pose=pose,
            reference_qpos=reference,
            input_at_s=t1,
        )
        k += 1


def _progress_reporter(
    progress: Callable[[int, int | None], None] | None,
    live_report: Callable[[str], None] | None,
    total: int | None,
) -> Callable[[LoopOutcome], None] | None:
    if progress is None and live_report is None:
        return None
    last_report = time.perf_counter()

    def report(outcome: LoopOutcome) -> None:
        nonlocal last_report
        if progress is not None:
            progress(outcome.frames, total)
        now = time.perf_counter()
        if live_report is not None and now - last_report > 1.0 and outcome.recent_latency_ms:
            recent = list(outcome.recent_latency_ms)
            capacity = 1e3 / max(float(np.mean(recent)), 1e-3)
            live_report(
                f"{outcome.frames} frames, {capacity:.1f} fps capacity, latency {np.median(recent):.1f} ms"
            )
            last_report = now

    return report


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
        if obs.head.state is not TargetState.LOST:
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
    """The tracker's settings for a run.

    The config file's (:attr:`RunConfig.tracker`), else the defaults with the nick cue for the run's
    camera. A camera looking down by the paper's 30 degrees keeps the foreshortening cue; a frontal one
    (tilted less than 15 degrees) gets equation 1 (:meth:`tracking.HeadMotionConfig.for_camera`).
    """
    from tracking import HeadMotionConfig, TrackerConfig

    if config.tracker is not None:
        return config.tracker
    return TrackerConfig(head_motion=HeadMotionConfig().for_camera(config.camera.tilt_down_deg))


def _calibrate(source: str | Path, config: RunConfig, avatar: Avatar, max_frames: int | None):  # noqa: ANN202
    """A first pass over the first ``calibration_s`` of a file: the operator mapping's calibration.

    With it, the main pass drives the avatar from the first frame instead of after calibrating.
    Returns the calibrated :class:`retarget.mapping.OperatorMapping`, or ``None`` if no head was seen.
    """
    from retarget.mapping import OperatorMapping
    from tracking import Tracker, open_source

    mapping = None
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
    if mapping is None:
        return None
    mapping.force_calibration()
    return mapping if mapping.calibrated else None


def stderr_progress(label: str) -> Callable[[int, int | None], None]:
    """A progress callback printing a one-line counter on a terminal's stderr."""
    enabled = sys.stderr.isatty()

    def report(done: int, total: int | None) -> None:
        if enabled and (done % 10 == 0 or done == total):
            suffix = f"/{total}" if total else ""
            sys.stderr.write(f"\r{label}: {done}{suffix} frames")
            sys.stderr.flush()

    return report
