"""Writing files so that a partly written one never looks complete.

The content goes to a temporary file beside the target, is flushed to disk, and is renamed over the
target in one step. The temporary file is created with mode 0666 and the process umask applies, as
for ``open``: the file gets the usual mode (``mkstemp`` would give 0600), and the umask is never read
or changed. Here, in ``tracking`` (which never imports ``retarget``), so that ``tracks.csv`` and
``retarget``'s text, animation and PNG outputs are written the same way. MP4 files are not: ffmpeg
writes them under a temporary name, and ``retarget.render.Mp4Writer`` renames them when complete,
without the flush to disk.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_writer", "write_bytes_atomic", "write_text_atomic"]

_ATTEMPTS = 100


def _create_temporary(path: Path) -> tuple[int, Path]:
    """A new file beside ``path`` (``.<name>.<random>.partial``), mode 0666 less the umask."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(_ATTEMPTS):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.partial")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path} after {_ATTEMPTS} attempts")


@contextmanager
def atomic_writer(
    path: str | Path, *, binary: bool = False, encoding: str = "utf-8", newline: str | None = "\n"
) -> Iterator[IO[Any]]:
    """A file object whose content replaces ``path`` only when the ``with`` block ends cleanly.

    Raises:
        OSError: the folder is not writable (the temporary file is removed).
    """
    path = Path(path)
    fd, tmp = _create_temporary(path)
    try:
        f: IO[Any] = os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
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
