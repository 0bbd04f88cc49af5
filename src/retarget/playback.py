"""The receiving side of the paper: play BAP/FAP animation on the avatar and render a video.

FBA frames -> avatar poses (:mod:`retarget.fba.conversion`) -> offscreen render -> MP4 / PNG.
Nothing here needs the tracker. The file is authoritative: the poses are shown as they are, unless
``physics=True`` plays them through the simulated avatar (:mod:`retarget.physics`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from retarget.avatar import Avatar, load_avatar
from retarget.exceptions import FbaError, RetargetError
from retarget.fba import FbaAnimation, read_fba
from retarget.fba.conversion import ClipReport, animation_to_poses
from retarget.fba.inspect import vreng_degree_hint
from retarget.render import AvatarRenderer, Mp4Writer, RenderSettings, write_png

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

    Args:
        paths: one ``.bap`` and/or one ``.fap`` file.
        out: MP4 path (H.264), or ``None`` for none.
        png_dir: folder for ``frame_00000.png`` ..., or ``None``.
        camera: ``front`` or ``operator`` (any camera of the model).
        settings: render size and quality (default 640x480, CPU-cheap).
        avatar: the avatar (default: the shipped one).
        source_unit: see :func:`load_animations`.
        progress: called as ``progress(done, total)`` after each frame.
        physics: show the simulated avatar following the file's poses (every arm driven) instead
            of the poses themselves.
    """
    if out is None and png_dir is None:
        raise RetargetError("nothing to write: give an output video and/or a PNG folder")
    avatar = avatar or load_avatar()
    bap, fap = load_animations(paths, source_unit=source_unit)
    fps = (bap or fap).fps  # type: ignore[union-attr]
    poses, clip = animation_to_poses(avatar, bap=bap, fap=fap)
    notes = []
    if bap is not None and source_unit is None:
        hint = vreng_degree_hint(bap)
        if hint:
            notes.append(hint)
    settings = settings or RenderSettings()
    model = avatar.model
    report = None
    if physics:
        from retarget.physics import PhysicsStage

        stage = PhysicsStage(avatar, fps=fps)
        poses = np.array([stage.step(qpos).qpos for qpos in poses])
        model, report = stage.model, stage.report()
    data = mujoco.MjData(model)
    png_path = Path(png_dir) if png_dir is not None else None
    times: list[float] = []

    with AvatarRenderer(model, settings) as renderer:
        if camera not in renderer.camera_names:
            raise RetargetError(f"unknown camera {camera!r}; choose from {renderer.camera_names}")
        writer = Mp4Writer(out, fps=fps, size=(settings.width, settings.height)) if out else None
        try:
            for k, qpos in enumerate(poses):
                data.qpos[:] = qpos
                mujoco.mj_kinematics(model, data)
                t0 = time.perf_counter()
                frame = renderer.render(data, camera)
                times.append(time.perf_counter() - t0)
                if writer is not None:
                    writer.write(frame)
                if png_path is not None:
                    write_png(png_path / f"frame_{k:05d}.png", frame)
                if progress is not None:
                    progress(k + 1, len(poses))
        except BaseException:
            if writer is not None:
                writer.close(keep=False)
            raise
        video = writer.close() if writer is not None else None
    return PlayResult(
        video=video,
        png_dir=png_path,
        frames=len(poses),
        fps=fps,
        clip=clip,
        render_ms_median=float(np.median(times) * 1e3) if times else 0.0,
        notes=tuple(notes),
        physics=report,
    )
