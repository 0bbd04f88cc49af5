"""The outputs of the frame loop (:mod:`retarget.frame_loop`) that every command shares.

Each :class:`~retarget.frame_loop.Sink` writes a frame as it comes and keeps nothing per frame in
memory; its files appear under their names only when it is finished (temporary names beside
them until then), and a sink discarded or left by an exception leaves nothing behind.

- :class:`FbaFileSink`: ``animation.bap`` / ``animation.fap`` (:class:`~retarget.fba.BapWriter`,
  :class:`~retarget.fba.FapWriter`);
- :class:`BvhSink`: ``animation.bvh``, its poses spooled to an unnamed temporary file;
- :class:`AvatarVideoSink`: the avatar rendered to an MP4 and/or PNG frames;
- :class:`CallbackSink`: each pose to a callback (e.g. the network sender);
- :class:`PoseRecorder`: the poses kept in memory, for a caller that asks for them.

``run``'s own outputs (``tracks.csv``, the side-by-side video, the angle plot) are in
:mod:`retarget.run_outputs`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.exceptions import RetargetError
from retarget.frame_loop import LoopFrame, Sink
from retarget.render import AvatarRenderer, Mp4Writer, RenderSettings, write_png
from retarget.stats import Reservoir

if TYPE_CHECKING:
    from retarget.avatar import Avatar
    from retarget.export.bvh_target import TargetSkeleton
    from retarget.fba import BapWriter, FapWriter
    from retarget.pipeline import PoseFrame

logger = logging.getLogger(__name__)


def output_folder(stack: contextlib.ExitStack, path: str | Path, *, what: str = "output folder") -> Path:
    """Create ``path`` (and its parents) if needed and check that it can be written.

    The folders created here are removed again when ``stack`` closes if they are still empty (a
    run that failed leaves no empty folder behind).

    Args:
        stack: the caller's exit stack.
        path: the folder.
        what: how the folder is named in an error message (e.g. ``"--png-dir"``).

    Raises:
        RetargetError: the path is a file, or the folder cannot be created or written.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise RetargetError(f"the {what} {folder} is a file; expected a folder (created if missing)")
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        stack.callback(_remove_if_empty, missing)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise RetargetError(f"cannot write to the {what} {folder}: {err.strerror or err}") from err
    return folder


def _remove_if_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first
        try:
            folder.rmdir()
        except OSError:
            return  # not empty (it holds outputs), or gone


class FbaFileSink(Sink):
    """``animation.bap`` and ``animation.fap``: the frames' parameters, written as they come.

    A file is made for each kind that some frame carries (a stream may carry BAPs only).

    Args:
        folder: where the files go (it must exist).
        name: the files' sequence name (header).
        fps: frame rate of the files [Hz].
        bap_name: file name of the BAP file.
        fap_name: file name of the FAP file.
        bap_version: ``"3.2"`` or ``"3.1"``.
    """

    def __init__(
        self,
        folder: str | Path,
        *,
        name: str,
        fps: float,
        bap_name: str = "animation.bap",
        fap_name: str = "animation.fap",
        bap_version: str = "3.2",
    ) -> None:
        from retarget.fba import BapWriter, FapWriter

        self.folder = Path(folder)
        self._bap: BapWriter | None = None
        self._fap: FapWriter | None = None
        self._make_bap = lambda: BapWriter(self.folder / bap_name, name=name, fps=fps, version=bap_version)
        self._make_fap = lambda: FapWriter(self.folder / fap_name, name=name, fps=fps)
        self._frames = 0
        if not (np.isfinite(fps) and fps > 0):
            raise RetargetError(f"the frame rate of the files must be positive [Hz]; got {fps}")

    @property
    def frames(self) -> int:
        """Frames written (of either kind)."""
        return self._frames

    def write(self, frame: LoopFrame) -> None:
        """Append the frame's BAPs and/or FAPs."""
        fba = frame.fba
        if fba is None:
            raise RetargetError(f"frame {frame.index} carries no FBA parameters to write")
        if fba.bap_values is not None:
            if self._bap is None:
                self._bap = self._make_bap()
            self._bap.write(fba.bap_values, fba.bap_mask)  # type: ignore[arg-type]
        if fba.fap_values is not None:
            if self._fap is None:
                self._fap = self._make_fap()
            self._fap.write(fba.fap_values, fba.fap_mask, viseme=fba.viseme, expression=fba.expression)  # type: ignore[arg-type]
        self._frames += 1

    def finish(self) -> dict[Path, int]:
        """Write the headers and rename the files; returns them with their frame counts."""
        done: dict[Path, int] = {}
        for writer in (self._bap, self._fap):
            if writer is not None:
                if writer.frames:
                    done[writer.close()] = writer.frames
                else:
                    writer.discard()
        self._bap = self._fap = None
        return done

    def discard(self) -> None:
        """Drop the frames; no file is made."""
        for writer in (self._bap, self._fap):
            if writer is not None:
                writer.discard()
        self._bap = self._fap = None


class BvhSink(Sink):
    """``animation.bvh``: the poses, spooled to an unnamed temporary file, written as BVH at the end.

    The BVH writer makes every frame's Euler angles continuous with the ones before it (and, for a
    clip starting at a singular pose, after it), so the file is written from all poses on
    :meth:`finish`: they are read back from the spool (a memory map), not kept in memory during
    the run. Writing then takes about 1.5 kB of memory per frame for a moment.

    Args:
        avatar: the avatar whose skeleton is written.
        path: the ``.bvh`` file.
        fps: frame rate [Hz].
        skeleton: write the motion on this skeleton (``--bvh-skeleton``) instead of the avatar's own.
    """

    def __init__(
        self, avatar: Avatar, path: str | Path, *, fps: float, skeleton: TargetSkeleton | None = None
    ) -> None:
        self.avatar = avatar
        self.path = Path(path)
        self.fps = float(fps)
        self.skeleton = skeleton
        self._nq = int(avatar.model.nq)
        self._spool = tempfile.TemporaryFile(dir=self.path.parent)  # noqa: SIM115 - closed by finish/discard
        self._frames = 0

    @property
    def frames(self) -> int:
        """Poses spooled."""
        return self._frames

    def write(self, frame: LoopFrame) -> None:
        """Spool the frame's pose."""
        if frame.qpos is None:
            raise RetargetError(f"frame {frame.index} carries no pose for the BVH file")
        self._spool.write(np.ascontiguousarray(frame.qpos, dtype=np.float64).tobytes())
        self._frames += 1

    def finish(self) -> dict[Path, int]:
        """Write the BVH file from the spooled poses."""
        from retarget.export import write_bvh

        if self._spool.closed:
            return {}
        try:
            if not self._frames:
                return {}
            self._spool.flush()
            poses = np.memmap(self._spool, dtype=np.float64, mode="r", shape=(self._frames, self._nq))
            if self.skeleton is None:
                write_bvh(self.avatar, poses, self.path, fps=self.fps)
            else:
                self.skeleton.write(self.avatar, poses, self.path, fps=self.fps)
            del poses
            return {self.path: self._frames}
        finally:
            self._spool.close()

    def discard(self) -> None:
        """Drop the spooled poses."""
        self._spool.close()


class AvatarVideoSink(Sink):
    """The avatar rendered from one camera, to an MP4 and/or PNG frames (``frame_00000.png``, ...).

    Everything is checked and opened on construction (camera name, paths, the GL context, ffmpeg),
    before any frame: a bad option fails before anything is written.

    Args:
        model: the model to render (the avatar's, or the physics scene's with the desk).
        settings: render size and quality.
        camera: a camera of the model.
        video: the ``.mp4`` to write, or ``None``.
        png_dir: a folder for PNG frames (created), or ``None``.
        fps: frame rate of the video [Hz].

    Attributes:
        size: (width, height) of the frames [px].
        panel: the last frame rendered (RGB, reused from frame to frame), for a sink composing it.
        render_ms: time of each render [ms].

    Raises:
        RetargetError: an unknown camera, a bad path (see :class:`~retarget.render.Mp4Writer`), no
            GL context.
    """

    group = "render"

    def __init__(
        self,
        model: mujoco.MjModel,
        settings: RenderSettings,
        *,
        camera: str,
        video: str | Path | None,
        png_dir: str | Path | None = None,
        fps: float,
    ) -> None:
        if video is None and png_dir is None:
            raise RetargetError("nothing to write: give an output video and/or a PNG folder")
        self.model = model
        self.camera = camera
        self.size = (settings.width, settings.height)
        self.png_dir = Path(png_dir) if png_dir is not None else None
        self.panel: npt.NDArray[np.uint8] | None = None
        self.render_ms = Reservoir()
        self._data = mujoco.MjData(model)
        self._frames = 0
        self._finished = False
        self._stack = contextlib.ExitStack()
        try:
            if self.png_dir is not None:
                output_folder(self._stack, self.png_dir, what="PNG folder")
            self._renderer = self._stack.enter_context(AvatarRenderer(model, settings))
            if camera not in self._renderer.camera_names:
                raise RetargetError(f"unknown camera {camera!r}; choose from {self._renderer.camera_names}")
            self._writer: Mp4Writer | None = None
            if video is not None:
                self._writer = Mp4Writer(video, fps=fps, size=(settings.width, settings.height))
                self._stack.callback(self._writer.close, keep=False)  # a no-op after a clean close
        except BaseException:
            self._stack.close()
            raise

    @property
    def frames(self) -> int:
        """Frames rendered."""
        return self._frames

    def write(self, frame: LoopFrame) -> None:
        """Render the frame's pose and write it."""
        if frame.qpos is None:
            raise RetargetError(f"frame {frame.index} carries no pose to render")
        self._data.qpos[:] = frame.qpos
        mujoco.mj_kinematics(self.model, self._data)
        t0 = time.perf_counter()
        self.panel = self._renderer.render(self._data, self.camera)
        self.render_ms.add((time.perf_counter() - t0) * 1e3)
        if self._writer is not None:
            self._writer.write(self.panel)
        if self.png_dir is not None:
            write_png(self.png_dir / f"frame_{self._frames:05d}.png", self.panel)
        self._frames += 1

    def finish(self) -> dict[Path, int]:
        """Finish the video and free the GL context; returns the video and the PNG folder."""
        done: dict[Path, int] = {}
        self._finished = True
        try:
            if self._writer is not None and self._frames:
                done[self._writer.close()] = self._frames
            if self.png_dir is not None and self._frames:
                done[self.png_dir] = self._frames
        finally:
            self._stack.close()
        return done

    def discard(self) -> None:
        """Remove the partial video and the PNG frames written; free the GL context."""
        if self.png_dir is not None and not self._finished:
            for k in range(self._frames):
                (self.png_dir / f"frame_{k:05d}.png").unlink(missing_ok=True)
        self._finished = True
        self._stack.close()  # frees the GL context, removes a partial video and an empty folder made


class CallbackSink(Sink):
    """Each frame's (time [s], pose) to a callback as it is made, e.g. to send it over the network.

    Args:
        callback: called as ``callback(time_s, qpos)``.
    """

    group = "stream"

    def __init__(self, callback: Callable[[float, npt.NDArray[np.float64]], None]) -> None:
        self.callback = callback
        self._frames = 0

    @property
    def frames(self) -> int:
        """Frames given to the callback."""
        return self._frames

    def write(self, frame: LoopFrame) -> None:
        """Call the callback."""
        if frame.qpos is None:
            raise RetargetError(f"frame {frame.index} carries no pose for the callback")
        self.callback(frame.time_s, frame.qpos)
        self._frames += 1

    def finish(self) -> dict[Path, int]:
        """Nothing to finish (no file)."""
        return {}

    def discard(self) -> None:
        """Nothing to discard."""


class PoseRecorder(Sink):
    """Keeps every frame's poses in memory, for a caller that asks for them (tests, the demo).

    Memory grows with the run (some kB a frame): not for live runs.
    """

    group = "keep_frames"

    def __init__(self) -> None:
        self.poses: list[npt.NDArray[np.float64]] = []
        self.reference_poses: list[npt.NDArray[np.float64]] = []
        self.pose_frames: list[PoseFrame] = []

    @property
    def frames(self) -> int:
        """Frames kept."""
        return len(self.poses)

    def write(self, frame: LoopFrame) -> None:
        """Keep the frame's poses."""
        if frame.qpos is None:
            raise RetargetError(f"frame {frame.index} carries no pose to keep")
        self.poses.append(frame.qpos)
        if frame.reference_qpos is not None:
            self.reference_poses.append(frame.reference_qpos)
        if frame.pose is not None:
            self.pose_frames.append(frame.pose)

    def finish(self) -> dict[Path, int]:
        """Nothing to finish (no file)."""
        return {}

    def discard(self) -> None:
        """Keep the poses: a caller may still look at them."""
