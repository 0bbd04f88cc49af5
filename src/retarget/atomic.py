"""Writing files so that a partly written one never looks complete (see :mod:`tracking.atomic`).

``retarget`` writes its outputs with the same helpers as the tracker writes ``tracks.csv``;
:class:`AtomicFile` is the same for a file written bit by bit (an output that grows frame by frame).
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import IO, Any

from tracking.atomic import atomic_writer, write_bytes_atomic, write_text_atomic

__all__ = ["AtomicFile", "atomic_writer", "write_bytes_atomic", "write_text_atomic"]


class _Discarded(Exception):
    """Thrown into :func:`atomic_writer` to make it remove its temporary file."""


class AtomicFile:
    """A file that appears under ``path`` only when :meth:`commit` is called.

    The content goes to a temporary file beside ``path`` (:func:`tracking.atomic.atomic_writer`);
    :meth:`commit` flushes it to disk and renames it over ``path``, :meth:`discard` removes it.
    Used as a context manager, leaving the block without a commit discards.

    Args:
        path: the file to write (replaced if it exists).
        binary: a binary file object instead of a text one.
        encoding: the text encoding.
        newline: as for ``open``.

    Raises:
        OSError: the folder is not writable.
    """

    def __init__(
        self, path: str | Path, *, binary: bool = False, encoding: str = "utf-8", newline: str | None = "\n"
    ) -> None:
        self.path = Path(path)
        self._stack = ExitStack()
        self.file: IO[Any] = self._stack.enter_context(
            atomic_writer(self.path, binary=binary, encoding=encoding, newline=newline)
        )
        self._open = True

    @property
    def open(self) -> bool:
        """Whether the file is neither committed nor discarded yet."""
        return self._open

    def commit(self) -> Path:
        """Flush, sync and rename the file to ``path``; returns ``path``.

        Raises:
            OSError: the file could not be completed (the temporary file is removed).
        """
        if not self._open:
            raise ValueError(f"{self.path} was already committed or discarded")
        self._open = False
        self._stack.close()
        return self.path

    def discard(self) -> None:
        """Remove the temporary file (idempotent; nothing after a commit)."""
        if self._open:
            self._open = False
            self._stack.__exit__(_Discarded, _Discarded(), None)

    def __enter__(self) -> AtomicFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.discard()
