"""``retarget`` in a child process for the interrupt tests (``test_interrupt.py``).

    python tests/interrupt_child.py [--paced-camera CLIP FPS] RETARGET-ARGS...

SIGINT gets Python's default handler back (a child started from a background job inherits it
ignored). With ``--paced-camera``, ``retarget run --camera N`` reads a camera-like source instead of
``/dev/videoN``, which this machine does not have: the frames of CLIP, looped without end, each
delivered at its time at FPS (the source waits like a camera does), stamped with a monotonic clock
from the first frame. Everything else is the real command.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path


def _install_paced_camera(clip: Path, fps: float) -> None:
    import tracking.sources as sources

    class PacedCamera(sources.VideoSource):
        """CLIP's frames on a loop, at ``fps`` in real time, like a live camera."""

        def __init__(self, index: int = 0, **_options: object) -> None:
            self.index = index
            self._file = sources.VideoFileSource(clip)
            self._frames = iter(self._file)
            self._size = self._file.size
            self._k = 0
            self._t0: float | None = None

        @property
        def fps(self) -> float:
            return fps

        @property
        def size(self) -> tuple[int, int]:
            return self._size

        def read(self) -> sources.Frame | None:
            frame = next(self._frames, None)
            if frame is None:  # the clip ended: loop
                self._file.close()
                self._file = sources.VideoFileSource(clip)
                self._frames = iter(self._file)
                frame = next(self._frames)
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = now
            wait = self._t0 + self._k / fps - now
            if wait > 0:
                time.sleep(wait)
            self._k += 1
            return sources.Frame(self._k - 1, time.monotonic() - self._t0, frame.image)

        def close(self) -> None:
            self._file.close()

    sources.CameraSource = PacedCamera  # type: ignore[misc, assignment]


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if argv[:1] == ["--paced-camera"]:
        _install_paced_camera(Path(argv[1]), float(argv[2]))
        argv = argv[3:]
    from retarget.cli import main as retarget_main

    return retarget_main(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
