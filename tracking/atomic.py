"""Writing files so that a partly written one never looks complete.

The content goes to a temporary file beside the target, is flushed to disk, gets the usual file
mode (0666 less the umask, as ``open`` would give; ``mkstemp`` alone makes 0600), and is renamed
over the target in one step. Here, in ``tracking`` (which never imports ``retarget``), so that
``tracks.csv`` and ``retarget``'s text, animation and PNG outputs are written the same way. MP4 files
are not: ffmpeg writes them under a temporary name, and ``retarget.render.Mp4Writer`` renames them
when complete, without the flush to disk.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_writer", "write_bytes_atomic", "write_text_atomic"]


def _file_mode() -> int:
    umask = os.umask(0)  # reading the umask means setting it: done once, at import
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _file_mode()


@contextmanager
def atomic_writer(
    path: str | Path, *, binary: bool = False, encoding: str = "utf-8", newline: str | None = "\n"
) -> Iterator[IO[Any]]:
    """A file object whose content replaces ``path`` only when the ``with`` block ends cleanly.

    Raises:
        OSError: the folder is not writable (the temporary file is removed).
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        f: IO[Any] = os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp_name, _FILE_MODE)
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_writer(path, encoding=encoding) as f:
        f.write(text)
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_writer(path, binary=True) as f:
        f.write(data)
    return Path(path)
