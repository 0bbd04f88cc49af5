"""One exception hierarchy for the vision front end.

Every error a user can cause in :mod:`tracking` derives from :class:`TrackingError`. Messages say
what was wrong, what was expected and what was given, so that a command line can print them as one
line without a traceback.
"""

from __future__ import annotations

from pathlib import Path


class TrackingError(Exception):
    """Base class of every error raised by ``tracking``."""


class VideoSourceError(TrackingError):
    """A video file, camera or image folder cannot be opened or read.

    Args:
        source: the path or camera index that was asked for.
        problem: what is wrong, what was expected and what was found.
    """

    def __init__(self, source: str | Path | int, problem: str) -> None:
        self.source = source
        self.problem = problem
        what = f"camera {source}" if isinstance(source, int) else f"{source}"
        super().__init__(f"{what}: {problem}")


class FrameError(TrackingError):
    """A frame handed to the tracker has the wrong type, dtype, shape or size."""


class SideError(TrackingError, ValueError):
    """A hand side that is neither ``"right"`` nor ``"left"`` (a ValueError too, as before)."""


class ConfigError(TrackingError):
    """A tracking setting is out of range or inconsistent with another setting."""


class TracksFormatError(TrackingError):
    """A ``tracks.csv`` file could not be parsed.

    Args:
        path: the file being read.
        line: 1-based line number where the problem is (``None`` when it is the whole file).
        problem: what is wrong, what was expected and what was found.
    """

    def __init__(self, path: str | Path, line: int | None, problem: str) -> None:
        self.path = Path(path)
        self.line = line
        self.problem = problem
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {problem}")
