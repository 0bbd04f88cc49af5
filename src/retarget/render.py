"""Offscreen rendering of the avatar with MuJoCo (EGL by default), to H.264 MP4 and PNG frames.

``MUJOCO_GL`` is set to ``egl`` before MuJoCo is imported when the user has not chosen a backend:
EGL works without a display, on a GPU or on the CPU (Mesa llvmpipe). Quality settings are explicit
because shadows, MSAA and reflections cost about 10x on a CPU.
"""

from __future__ import annotations

import logging
import os
import secrets
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from retarget.atomic import write_bytes_atomic  # noqa: E402
from retarget.exceptions import RenderError  # noqa: E402

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RenderSettings:
    """Image size and the quality switches that dominate CPU cost.

    Attributes:
        width: image width [px].
        height: image height [px].
        shadows: shadow mapping (about 10x slower on a CPU).
        reflections: mirror reflections of reflective materials.
        skybox: draw the skybox (off: the background colour of the model shows).
    """

    width: int = 640
    height: int = 480
    shadows: bool = False
    reflections: bool = False
    skybox: bool = False

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise RenderError(f"image size must be at least 16x16 px; got {self.width}x{self.height}")


class AvatarRenderer:
    """A context-managed offscreen renderer over :class:`mujoco.Renderer`.

    Args:
        model: the compiled avatar model.
        settings: image size and quality.

    Raises:
        RenderError: the size exceeds the model's offscreen buffer (``<visual><global
            offwidth/offheight>`` in the MJCF) or no OpenGL context can be made.
    """

    def __init__(self, model: mujoco.MjModel, settings: RenderSettings | None = None) -> None:
        self.settings = settings or RenderSettings()
        s = self.settings
        offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
        if s.width > offwidth or s.height > offheight:
            raise RenderError(
                f"render size {s.width}x{s.height} exceeds the model's offscreen buffer "
                f"{offwidth}x{offheight}; raise <visual><global offwidth/offheight> in the MJCF "
                "(avatar.toml [render]) or render smaller"
            )
        self.model = model
        try:
            self._renderer = mujoco.Renderer(model, height=s.height, width=s.width)
        except Exception as err:  # mujoco raises plain Exceptions for GL failures
            raise RenderError(
                f"cannot create an OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {err}"
            ) from err
        scene_flags = self._renderer.scene.flags
        scene_flags[mujoco.mjtRndFlag.mjRND_SHADOW] = s.shadows
        scene_flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = s.reflections
        scene_flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = s.skybox
        self._pixels = np.empty((s.height, s.width, 3), dtype=np.uint8)
        self._segmenter: mujoco.Renderer | None = None
        self._camera_names = [model.camera(i).name for i in range(model.ncam)]

    @property
    def camera_names(self) -> list[str]:
        """Names of the model's cameras."""
        return list(self._camera_names)

    def render(
        self, data: mujoco.MjData, camera: str = "front", *, option: mujoco.MjvOption | None = None
    ) -> npt.NDArray[np.uint8]:
        """Render one RGB frame of ``data``'s current pose.

        ``data`` must hold up-to-date kinematics (``mj_kinematics`` or ``mj_forward``); lights and
        cameras are refreshed here with ``mj_camlight``.

        Args:
            data: the pose to draw.
            camera: a camera name of the model.
            option: visualisation options (e.g. geom groups to hide); default MuJoCo's.

        Returns:
            (height, width, 3) RGB image; the buffer is reused: copy it to keep it.
        """
        if camera not in self._camera_names:
            raise RenderError(f"unknown camera {camera!r}; cameras in the model: {self._camera_names}")
        mujoco.mj_camlight(self.model, data)
        self._renderer.update_scene(data, camera=camera, scene_option=option)
        self._renderer.render(out=self._pixels)
        return self._pixels

    def render_geom_ids(
        self, data: mujoco.MjData, camera: str = "front", *, option: mujoco.MjvOption | None = None
    ) -> npt.NDArray[np.int32]:
        """Which geom each pixel shows: (height, width) geom ids, -1 for background.

        A segmentation render of the same view (used for ground truth, e.g. silhouettes).
        """
        if camera not in self._camera_names:
            raise RenderError(f"unknown camera {camera!r}; cameras in the model: {self._camera_names}")
        if self._segmenter is None:
            s = self.settings
            self._segmenter = mujoco.Renderer(self.model, height=s.height, width=s.width)
            self._segmenter.enable_segmentation_rendering()
        mujoco.mj_camlight(self.model, data)
        self._segmenter.update_scene(data, camera=camera, scene_option=option)
        seg = self._segmenter.render()
        ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        return ids.astype(np.int32)

    def close(self) -> None:
        """Free the GL contexts."""
        for name in ("_renderer", "_segmenter"):
            renderer = getattr(self, name, None)
            if renderer is not None:
                renderer.close()
                setattr(self, name, None)

    def __enter__(self) -> AvatarRenderer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class Mp4Writer:
    """Writes RGB frames to an H.264 MP4 (yuv420p, faststart) with imageio-ffmpeg's ffmpeg.

    Browsers play the result. The file is written under a temporary name beside ``path`` and
    renamed on a clean close, so a partly written video never looks complete. ffmpeg runs in a
    session of its own (a Ctrl-C at the terminal reaches this process, which then finishes the
    video, not ffmpeg), and its messages go to an unnamed temporary file: a chatty ffmpeg never
    blocks on a full pipe.

    Args:
        path: output ``.mp4`` path (its folder is created).
        fps: frame rate [Hz].
        size: (width, height) [px]; both must be even for yuv420p.

    Raises:
        RenderError: a path that does not end in ``.mp4`` or is a folder, a folder that cannot be
            written, an odd size or a frame rate that is not positive, or no ffmpeg.
    """

    def __init__(self, path: str | Path, *, fps: float, size: tuple[int, int]) -> None:
        import imageio_ffmpeg

        width, height = size
        if width % 2 or height % 2:
            raise RenderError(f"H.264 (yuv420p) needs an even frame size; got {width}x{height}")
        if not fps > 0:
            raise RenderError(f"fps must be positive; got {fps}")
        self.path = Path(path)
        check_video_path(self.path)
        self.size = (width, height)
        self.frames = 0
        self._tmp = self._create_temporary()
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-y", "-loglevel", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps:.6g}",
            "-i", "-",
            "-c:v", "libx264", "-preset", "ultrafast", "-tune", "zerolatency", "-crf", "23",
            "-pix_fmt", "yuv420p",
            "-movflags", "+faststart",
            str(self._tmp),
        ]  # fmt: skip
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - closed in close()
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                start_new_session=True,
            )
        except OSError as err:
            self._log.close()
            self._tmp.unlink(missing_ok=True)
            raise RenderError(f"cannot start ffmpeg to write {self.path}: {err}") from err
        self._closed = False

    def _create_temporary(self) -> Path:
        """The temporary file ffmpeg writes, made here: an unwritable folder fails now, not at the end.

        Mode 0666 less the umask, as ffmpeg would make it.
        """
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            while True:
                tmp = self.path.with_name(f".{self.path.stem}.{secrets.token_hex(4)}.partial.mp4")
                try:
                    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
                    return tmp
                except FileExistsError:
                    continue
        except OSError as err:
            raise RenderError(f"cannot write the video {self.path}: {err.strerror or err}") from err

    def write(self, frame_rgb: npt.NDArray[np.uint8]) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        width, height = self.size
        if frame_rgb.shape != (height, width, 3) or frame_rgb.dtype != np.uint8:
            raise RenderError(
                f"frame must be ({height}, {width}, 3) uint8; got {frame_rgb.shape} {frame_rgb.dtype}"
            )
        if self._closed:
            raise RenderError(f"{self.path}: frame written after the video was closed")
        try:
            assert self._proc.stdin is not None
            self._proc.stdin.write(np.ascontiguousarray(frame_rgb).data)  # no copy to bytes
        except BrokenPipeError as err:
            self._proc.wait()
            raise RenderError(f"ffmpeg stopped while writing {self.path}: {self._messages()}") from err
        self.frames += 1

    def _messages(self) -> str:
        """What ffmpeg said (its last lines), for an error message."""
        self._log.seek(0)
        lines = self._log.read().decode(errors="replace").strip().splitlines()
        return " / ".join(lines[-3:]) or f"exit status {self._proc.returncode}"

    def close(self, *, keep: bool = True) -> Path:
        """Finish the file; with ``keep=False`` (an error happened) the partial file is removed.

        Idempotent. With ``keep=True`` and no frame written, no file is made and this raises.

        Raises:
            RenderError: ffmpeg failed, or no frame was written (``keep=True``).
        """
        if self._closed:
            return self.path
        self._closed = True
        try:
            if self._proc.stdin is not None and not self._proc.stdin.closed:
                try:
                    self._proc.stdin.close()
                except BrokenPipeError:
                    pass  # ffmpeg is gone: its exit status says why
            rc = self._proc.wait()
            if not keep or rc != 0 or self.frames == 0:
                self._tmp.unlink(missing_ok=True)
                if keep and rc != 0:
                    raise RenderError(f"ffmpeg failed writing {self.path}: {self._messages()}")
                if keep and self.frames == 0:
                    raise RenderError(f"no frames were written to {self.path}")
                return self.path
            os.replace(self._tmp, self.path)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        finally:
            self._log.close()
        return self.path

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(keep=exc_type is None)


def check_video_path(path: str | Path) -> Path:
    """Refuse a video path that would not give an MP4 under its name: not ``.mp4``, or a folder.

    Raises:
        RenderError: naming the path and what is expected.
    """
    path = Path(path)
    if path.is_dir():
        raise RenderError(f"{path} is a folder; expected the path of the .mp4 file to write")
    if path.suffix.lower() != ".mp4":
        raise RenderError(f"the video is written as H.264 MP4: give a path ending in .mp4, not {str(path)!r}")
    return path


def transcode_h264(
    source: str | Path,
    out: str | Path,
    *,
    crf: int = 23,
    size: tuple[int, int] | None = None,
    max_frames: int | None = None,
) -> Path:
    """Re-encode a video as H.264 (libx264, yuv420p, no audio) with imageio-ffmpeg's ffmpeg.

    Args:
        source: any video ffmpeg reads.
        out: the ``.mp4`` to write.
        crf: libx264's constant rate factor (23: its default quality).
        size: (width, height) to scale to [px], or None to keep the source's.
        max_frames: encode only the first N frames (None: all).

    Raises:
        RenderError: ffmpeg failed or took more than 5 minutes.
    """
    import imageio_ffmpeg

    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-i", str(source), "-an"]
    if size is not None:
        command += ["-vf", f"scale={size[0]}:{size[1]}"]
    if max_frames is not None:
        command += ["-frames:v", str(int(max_frames))]
    command += ["-c:v", "libx264", "-crf", str(crf), "-pix_fmt", "yuv420p", str(out)]
    try:
        subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    except subprocess.CalledProcessError as err:
        last = (err.stderr or "").strip().splitlines()[-1:] or [f"exit status {err.returncode}"]
        raise RenderError(f"ffmpeg could not encode {source} as H.264: {last[0]}") from err
    except subprocess.TimeoutExpired as err:
        raise RenderError(f"ffmpeg took over {err.timeout:.0f} s to encode {source} as H.264") from err
    return Path(out)


def write_png(path: str | Path, frame_rgb: npt.NDArray[np.uint8]) -> Path:
    """Write one RGB frame as PNG (atomically: temporary name, then rename)."""
    import cv2  # an image-writing edge: the only place render needs OpenCV

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(frame_rgb[..., ::-1]))
    if not ok:
        raise RenderError(f"cannot encode PNG {path}")
    return write_bytes_atomic(path, png.tobytes())
