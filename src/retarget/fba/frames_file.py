"""A ``.bap`` / ``.fap`` text file written frame by frame, its header (which counts them) last.

The header line ``<version> <name> <fps> <nframes>`` comes first in the file but its frame count is
known only at the end. The frames go to an unnamed temporary file in the target's folder as they
arrive (``tempfile.TemporaryFile``: no name to leave behind, even if the process is killed); on
:meth:`FramesFile.commit` the header and the frames are copied into a file that appears under its
name complete or not at all (:class:`retarget.atomic.AtomicFile`). The result is byte for byte what
a writer holding every frame in memory writes, and every reader takes it.

A placeholder count patched in at the end would save the copy, but the format (``NOTES.md``) has
no placeholder: a zero-padded count or trailing blanks differ from what other tools write and read.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path
from types import TracebackType
from typing import TypeVar

from retarget.atomic import AtomicFile
from retarget.exceptions import FbaError
from retarget.fba._text import header_text

_COPY_CHUNK = 1 << 20  # bytes


class FramesFile:
    """The body of a text animation file, spooled until the header can be written.

    Args:
        path: the ``.bap`` / ``.fap`` file to write (replaced on :meth:`commit`).

    Raises:
        OSError: the folder does not exist or is not writable.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._body = tempfile.TemporaryFile(dir=self.path.parent)  # noqa: SIM115 - closed by commit/discard
        self.frames = 0

    @property
    def open(self) -> bool:
        """Whether frames can still be written (neither committed nor discarded)."""
        return not self._body.closed

    def write_frame(self, mask_line: str, value_line: str) -> None:
        """Append one frame: its mask line and its value line (one write: a frame is whole or absent)."""
        if self._body.closed:
            raise FbaError(f"{self.path}: frames written after the file was closed")
        self._body.write(f"{mask_line}\n{value_line}\n".encode("ascii"))
        self.frames += 1

    def commit(self, header: str) -> Path:
        """Write ``header`` and the frames to :attr:`path` (atomically) and close; returns the path.

        Raises:
            OSError: the file could not be written (nothing appears under the name).
        """
        if self._body.closed:
            raise FbaError(f"{self.path}: already committed or discarded")
        try:
            self._body.flush()
            self._body.seek(0)
            with AtomicFile(self.path, binary=True) as out:
                out.file.write(f"{header}\n".encode("ascii"))
                shutil.copyfileobj(self._body, out.file, _COPY_CHUNK)
                out.commit()
        finally:
            self._body.close()
        return self.path

    def discard(self) -> None:
        """Drop the frames: nothing is written (idempotent)."""
        self._body.close()

    def __enter__(self) -> FramesFile:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.discard()


_Writer = TypeVar("_Writer", bound="FbaTextWriter")


class FbaTextWriter:
    """The part of the ``.bap`` and ``.fap`` writers that is the same: file, header, mask line.

    :class:`~retarget.fba.bap_io.BapWriter` and :class:`~retarget.fba.fap_io.FapWriter` write
    through a :class:`FramesFile`, the header on :meth:`close`, and keep the mask line while the
    mask stays the same. As a context manager, a clean exit closes and an exception discards.

    Args:
        path: the file to write (replaced if it exists); its folder must exist.
        name: the header's sequence name.
        fps: frame rate [frames/s].
        kind: ``"BAP"`` or ``"FAP"`` (for the error message).
        version: the header's format version.

    Raises:
        FbaError: a frame rate that is not positive.
    """

    def __init__(self, path: str | Path, *, name: str, fps: float, kind: str, version: str) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise FbaError(f"a {kind} file needs a positive frame rate [frames/s], got {fps!r}")
        self.name = name
        self.fps = float(fps)
        self.version = version
        self._file = FramesFile(path)
        self._mask_key = b""
        self._mask_line = ""

    @property
    def path(self) -> Path:
        """The file written."""
        return self._file.path

    @property
    def frames(self) -> int:
        """Frames written so far."""
        return self._file.frames

    def close(self) -> Path:
        """Write the header and make the file appear under its name; returns the path."""
        return self._file.commit(header_text(self.version, self.name, self.fps, self.frames))

    def discard(self) -> None:
        """Drop the frames written: no file appears (idempotent)."""
        self._file.discard()

    def __enter__(self: _Writer) -> _Writer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None and self._file.open:
            self.close()
        else:
            self.discard()
