"""The receiving side of the paper: play BAP/FAP animation on the avatar and render a video.

FBA frames -> avatar poses (:class:`retarget.fba.conversion.FbaPoser`) -> offscreen render ->
MP4 / PNG, frame by frame through the one frame loop (:mod:`retarget.frame_loop`).
Nothing here needs the tracker. The file is authoritative: the poses are shown as they are, unless
``physics=True`` plays them through the simulated avatar (:mod:`retarget.physics`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import FbaError, RetargetError
from retarget.fba import FbaAnimation, read_fba
from retarget.fba.conversion import ClipReport, FbaPoser, animation_frames
from retarget.fba.inspect import vreng_degree_hint
from retarget.frame_loop import LoopFrame, drive
from retarget.render import RenderSettings
from retarget.sinks import AvatarVideoSink

logger = logging.getLogger(__name__)

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class PlayResult:
    """What :func:`play` wrote.

    Attributes:
        video: the MP4 written, or ``None``.
        png_dir: the folder of PNG frames written, or ``None``.
        frames: frames rendered.
        fps: frame rate of the output [Hz].
        clip: joint values clipped to the avatar's limits.
        render_ms_median: median render time per frame [ms].
        notes: warnings for the user (e.g. a BAP file whose angle unit is ambiguous).
        physics: the simulation's report (:meth:`retarget.physics.PhysicsStage.report`) when the
            file was played through it, else ``None``.
    """

    video: Path | None
    png_dir: Path | None
    frames: int
    fps: float
    clip: ClipReport
    render_ms_median: float
    notes: tuple[str, ...] = ()
    physics: dict | None = None


def load_animations(
    paths: Sequence[str | Path], *, source_unit: str | None = None
) -> tuple[FbaAnimation | None, FbaAnimation | None]:
    """Read one ``.bap`` and/or one ``.fap`` file; returns (bap, fap).

    Args:
        paths: the files.
        source_unit: the BAP file's angle unit when it cannot be told from the file (VREng's
            296-flag "3.2" files store degrees * 555.6: pass ``"deg*555.6"``).
    """
    if not 1 <= len(paths) <= 2:
        raise FbaError(f"give one .bap and/or one .fap file; got {len(paths)} files")
    found: dict[str, FbaAnimation] = {}
    for path in paths:
        is_bap = str(path).lower().endswith(".bap")
        anim = read_fba(path, source_unit=source_unit if is_bap else None)
        if anim.kind in found:
            raise FbaError(f"two {anim.kind.upper()} files given ({path}); give at most one of each")
        found[anim.kind] = anim
    return found.get("bap"), found.get("fap")


def play(
    paths: Sequence[str | Path],
    *,
    out: str | Path | None = "avatar.mp4",
    png_dir: str | Path | None = None,
    camera: str = "front",
    settings: RenderSettings | None = None,
    avatar: Avatar | None = None,
    source_unit: str | None = None,
    progress: ProgressCallback | None = None,
    physics: bool = False,
) -> PlayResult:
    """Play FBA files on the avatar and write a video and/or PNG frames.

    The frames are rendered and written one by one (:func:`retarget.frame_loop.drive`): stopped
    midway, the video holds the frames rendered so far.

    Args:
        paths: one ``.bap`` and/or one ``.fap`` file.
        out: MP4 path (H.264, ending in ``.mp4``), or ``None`` for none.
        png_dir: folder for ``frame_00000.png`` ..., or ``None``.
        camera: ``front`` or ``operator`` (any camera of the model).
        settings: render size and quality (default 640x480, CPU-cheap).
        avatar: the avatar (default: the shipped one).
        source_unit: see :func:`load_animations`.
        progress: called as ``progress(done, total)`` after each frame.
        physics: show the simulated avatar following the file's poses (every arm driven) instead
            of the poses themselves.

    Raises:
        RetargetError: nothing to write, an unknown camera, a bad output path; FbaError for a
            bad file (before anything is written).
    """
    if out is None and png_dir is None:
        raise RetargetError("nothing to write: give an output video and/or a PNG folder")
    avatar = avatar or load_avatar()
    bap, fap = load_animations(paths, source_unit=source_unit)
    fps = (bap or fap).fps  # type: ignore[union-attr]
    total = max(a.n_frames for a in (bap, fap) if a is not None)
    notes = []
    if bap is not None and source_unit is None:
        hint = vreng_degree_hint(bap)
        if hint:
            notes.append(hint)
    settings = settings or RenderSettings()
    stage = None
    if physics:
        from retarget.physics import PhysicsStage

        stage = PhysicsStage(avatar, fps=fps)
    model = stage.model if stage is not None else avatar.model
    poser = FbaPoser(avatar)

    def frames() -> Iterator[LoopFrame]:
        for k, parameters in enumerate(animation_frames(bap, fap)):
            qpos = poser.pose(**parameters)
            if stage is not None:
                qpos = stage.step(qpos).qpos
            yield LoopFrame(index=k, time_s=k / fps, qpos=qpos)

    with ExitStack() as stack:
        video = AvatarVideoSink(model, settings, camera=camera, video=out, png_dir=png_dir, fps=fps)
        stack.enter_context(video)
        outcome = drive(
            frames(),
            [video],
            progress=(lambda o: progress(o.frames, total)) if progress is not None else None,
        )
    clip = poser.report()
    if clip.total:
        logger.info("clipped %d joint values to the avatar's limits: %s", clip.total, clip.clipped)
    return PlayResult(
        video=Path(out) if out is not None else None,
        png_dir=Path(png_dir) if png_dir is not None else None,
        frames=outcome.frames,
        fps=fps,
        clip=clip,
        render_ms_median=video.render_ms.percentile(50) if video.render_ms.count else 0.0,
        notes=tuple(notes),
        physics=stage.report() if stage is not None else None,
    )
