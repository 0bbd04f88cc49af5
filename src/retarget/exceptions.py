"""One exception hierarchy for the retargeting side.

Every error a user can cause derives from :class:`RetargetError`; the CLI turns these into one line
on stderr and a non-zero exit code. Messages say what was wrong, what was expected and what was
given, and where the fix is (a file, a config key, the MJCF).
"""

from __future__ import annotations

from pathlib import Path


class RetargetError(Exception):
    """Base class of every error raised by ``retarget``."""


class AvatarError(RetargetError):
    """The avatar model or its metadata (``avatar.toml``) is missing or inconsistent."""


class IKError(RetargetError):
    """The IK solver could not be set up or failed on a frame."""


class RenderError(RetargetError):
    """Offscreen rendering or video writing failed (no GL context, size too large, no encoder)."""


class FbaError(RetargetError):
    """An MPEG-4 FBA parameter, table or conversion problem."""


class FileFormatError(RetargetError):
    """A file another tool wrote (or a user edited) could not be parsed.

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


class FbaFormatError(FileFormatError, FbaError):
    """A ``.bap`` or ``.fap`` file could not be parsed."""


class BvhError(RetargetError):
    """A BVH file cannot be written from the given poses or avatar."""


class BvhFormatError(FileFormatError, BvhError):
    """A ``.bvh`` file could not be parsed."""


class ConfigError(RetargetError):
    """A configuration file or option is malformed or out of range."""
