"""Line handling shared by the ``.bap`` and ``.fap`` text formats (readers and writers).

The format (NOTES.md)::

    # optional comment lines
    <version> <name> <fps> <nframes>
    <mask: one 0/1 flag per parameter>
    <frame#> <one value per masked parameter, in id order>
    ... (a mask line and a value line per frame)

What the reader accepts beyond that, because real files do it: ``#`` comment lines anywhere
(VREng's sweep files have one between the header and the first mask), blank lines, trailing
whitespace, Windows and old-Mac line endings, a name made of several tokens or a Windows path
(version = first token, fps and nframes = last two), and a header frame count that disagrees
with the frames present (logged; the frames present win). Everything else that is off raises
:class:`~retarget.exceptions.FbaFormatError` with the 1-based line number.

Numbers are ASCII decimals (``[0-9]``, not other Unicode digits); values, frame numbers and the
header's frame count must lie within +-:data:`VALUE_LIMIT`, the 32-bit range that FBA tools and
this package's stream codec use. Every pattern here is linear in the length of its line.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from retarget.atomic import write_text_atomic
from retarget.exceptions import FbaFormatError

logger = logging.getLogger(__name__)

VALUE_LIMIT = (1 << 31) - 1
"""Largest |value|, frame number and header frame count read (a 32-bit signed integer; BAP
rotations span +-628,318 [1e-5 rad])."""

# [0-9], not \d (which takes any Unicode digit); no nested or adjacent repeats, so a failed match
# of a long token costs one pass, not one per split of its digits.
_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_VERSION = re.compile(r"[0-9]+(?:\.[0-9]+)?")
_MAX_DIGITS = 100  # longer integer tokens are out of range (and int() refuses 4,301 digits)


@dataclass(frozen=True)
class TextLine:
    """One non-blank, non-comment line: its 1-based number, its text and its tokens."""

    number: int
    text: str
    tokens: tuple[str, ...]


@dataclass(frozen=True)
class Header:
    """The header line ``<version> <name> <fps> <nframes>``."""

    version: str
    name: str
    fps: float
    n_frames: int
    line: int


@dataclass(frozen=True)
class RawFile:
    """A file split into comments, header and body lines (nothing interpreted yet)."""

    path: Path
    comments: tuple[str, ...]
    header: Header
    body: tuple[TextLine, ...]


def load(path: str | Path) -> RawFile:
    """Read ``path`` and split it into comments, the parsed header and the body lines.

    Raises:
        FbaFormatError: unreadable or binary file, empty file, missing or malformed header.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise FbaFormatError(path, None, f"cannot read the file: {err.strerror}") from err
    if b"\x00" in data:
        raise FbaFormatError(path, None, "not a text file (it contains NUL bytes)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")  # EPFL-era comment headers are not always UTF-8
    comments: list[str] = []
    lines: list[TextLine] = []
    for number, line in enumerate(re.split(r"\r\n|\r|\n", text), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            comments.append(stripped[1:].strip())
            continue
        lines.append(TextLine(number, stripped, tuple(stripped.split())))
    if not lines:
        what = f"only {len(comments)} comment lines" if comments else "empty file"
        raise FbaFormatError(path, None, f"{what}: expected a header line '<version> <name> <fps> <nframes>'")
    return RawFile(path, tuple(comments), _parse_header(path, lines[0]), tuple(lines[1:]))


def _parse_header(path: Path, line: TextLine) -> Header:
    tokens = line.tokens
    if all(token in ("0", "1") for token in tokens) and len(tokens) > 4:
        raise FbaFormatError(
            path,
            line.number,
            f"missing header line: this line looks like a mask ({len(tokens)} flags); "
            "expected '<version> <name> <fps> <nframes>' first",
        )
    if len(tokens) < 3 or not _VERSION.fullmatch(tokens[0]):
        raise FbaFormatError(
            path,
            line.number,
            f"malformed header {line.text[:80]!r}: expected '<version> <name> <fps> <nframes>' "
            "with a version such as 3.2 or 2.1",
        )
    fps_token, count_token = tokens[-2], tokens[-1]
    fps = float(fps_token) if _FLOAT.fullmatch(fps_token) else math.nan
    if not (math.isfinite(fps) and fps > 0):
        raise FbaFormatError(
            path, line.number, f"header fps {_shorten(fps_token)!r} is not a positive number [frames/s]"
        )
    n_frames = _whole_number(count_token)
    if n_frames is None or n_frames < 0:
        raise FbaFormatError(
            path,
            line.number,
            f"header frame count {_shorten(count_token)!r} is not a whole number from 0 to {VALUE_LIMIT}",
        )
    # The name is what lies between the version and the last two tokens, inner spaces kept.
    name = line.text.split(None, 1)[1].rsplit(None, 2)[0].strip() if len(tokens) >= 4 else ""
    return Header(tokens[0], name, fps, n_frames, line.number)


def _shorten(token: str, limit: int = 40) -> str:
    """``token`` for an error message: cut to ``limit`` characters, with its length when cut."""
    return token if len(token) <= limit else f"{token[: limit - 10]}...({len(token)} characters)"


def _whole_number(token: str) -> int | None:
    """An ASCII integer token within +-:data:`VALUE_LIMIT`, else ``None``."""
    if len(token) > _MAX_DIGITS or not _INT.fullmatch(token):
        return None
    value = int(token)
    return value if abs(value) <= VALUE_LIMIT else None


_MAJOR = {"BAP": "3", "FAP": "2"}


def check_kind(raw: RawFile, kind: str) -> None:
    """Refuse a file whose header version is not of ``kind`` ("BAP": 3.x, "FAP": 2.x).

    Raises:
        FbaFormatError: naming the header line and the reader for the other kind.
    """
    other = "FAP" if kind == "BAP" else "BAP"
    if raw.header.version.split(".")[0] != _MAJOR[kind]:
        raise FbaFormatError(
            raw.path,
            raw.header.line,
            f"version {raw.header.version!r} is not a {kind} version ({kind} files are {_MAJOR[kind]}.x, "
            f"{other} files {_MAJOR[other]}.x); read {other} files with read_{other.lower()} or read_fba",
        )


class MaskLength:
    """The mask length of a file: set by its first mask, which every later mask must match."""

    def __init__(self, raw: RawFile) -> None:
        self.raw = raw
        self.length: int | None = None
        self._first_line = 0

    def check(self, line: TextLine, length: int, n_flags: int) -> None:
        """Record or check one mask of ``length`` (``n_flags`` as written) on ``line``.

        Raises:
            FbaFormatError: the length differs from the first mask's.
        """
        if self.length is None:
            self.length, self._first_line = length, line.number
        elif length != self.length:
            raise FbaFormatError(
                self.raw.path,
                line.number,
                f"mask has {n_flags} flags but the first mask (line {self._first_line}) had "
                f"{self.length}: one file uses one mask length",
            )


def frame_pairs(raw: RawFile) -> Iterator[tuple[int, TextLine, TextLine]]:
    """Yield ``(frame_index, mask_line, value_line)`` for each frame of the body.

    Raises:
        FbaFormatError: a mask line with no value line after it.
    """
    body = raw.body
    for index in range(0, len(body), 2):
        if index + 1 >= len(body):
            mask_line = body[index]
            raise FbaFormatError(
                raw.path,
                mask_line.number,
                f"missing value line: the file ends after the mask line of frame {index // 2}; "
                "expected '<frame#> <values>' after it",
            )
        yield index // 2, body[index], body[index + 1]


def parse_flags(raw: RawFile, line: TextLine, frame: int) -> list[bool]:
    """The 0/1 flags of a mask line.

    Raises:
        FbaFormatError: a flag that is not ``0`` or ``1``.
    """
    for position, token in enumerate(line.tokens, start=1):
        if token not in ("0", "1"):
            raise FbaFormatError(
                raw.path,
                line.number,
                f"expected the mask line of frame {frame} (0/1 flags), found {_shorten(token)!r} as flag "
                f"{position}",
            )
    return [token == "1" for token in line.tokens]


def parse_values(raw: RawFile, line: TextLine, quirks: list[str]) -> tuple[int, list[int]]:
    """The frame number and the integer values of a value line.

    Decimal values (some writers print floats) are rounded to the nearest unit and noted once in
    ``quirks``.

    Raises:
        FbaFormatError: a token that is not an ASCII number, or one beyond +-:data:`VALUE_LIMIT`.
    """
    frame_token = line.tokens[0]
    number = _whole_number(frame_token)
    if number is None:
        raise FbaFormatError(
            raw.path,
            line.number,
            f"expected a whole frame number first (within +-{VALUE_LIMIT}), found {_shorten(frame_token)!r}",
        )
    values = []
    for position, token in enumerate(line.tokens[1:], start=1):
        value = _whole_number(token)
        if value is None and _FLOAT.fullmatch(token) and not _INT.fullmatch(token):
            decimal = float(token)  # a long or huge decimal is inf here, never an exception
            if math.isfinite(decimal) and abs(decimal) <= VALUE_LIMIT:
                value = round(decimal)
                note = "decimal values rounded to the nearest unit"
                if note not in quirks:
                    quirks.append(note)
        if value is None:
            if _FLOAT.fullmatch(token):
                problem = f"beyond the range +-{VALUE_LIMIT} of a parameter value"
            else:
                problem = "expected an integer parameter value"
            raise FbaFormatError(raw.path, line.number, f"value {position} is {_shorten(token)!r}: {problem}")
        values.append(value)
    return number, values


def value_count_error(
    raw: RawFile, mask_line: TextLine, value_line: TextLine, frame: int, expected: str, found: int
) -> FbaFormatError:
    """The error for a value line whose length does not fit its mask."""
    hint = ""
    if all(token in ("0", "1") for token in value_line.tokens) and len(value_line.tokens) == len(
        mask_line.tokens
    ):
        hint = f" (this looks like a mask line: the value line of frame {frame} is missing)"
    return FbaFormatError(
        raw.path,
        value_line.number,
        f"frame {frame}: the mask on line {mask_line.number} asks for {expected} after the frame "
        f"number, found {found}{hint}",
    )


def check_frame_count(raw: RawFile, n_frames: int, quirks: list[str]) -> None:
    """Log and note a header frame count that disagrees with the frames present.

    Raises:
        FbaFormatError: the header announces frames but the file has none.
    """
    announced = raw.header.n_frames
    if n_frames == 0 and announced > 0:
        raise FbaFormatError(
            raw.path,
            raw.header.line,
            f"no frames: the header announces {announced} frames but nothing follows it",
        )
    if announced != n_frames:
        logger.warning(
            "%s: header announces %d frames, the file holds %d; using %d",
            raw.path,
            announced,
            n_frames,
            n_frames,
        )
        quirks.append(f"header announces {announced} frames, file holds {n_frames}")


def header_text(version: str, name: str, fps: float, n_frames: int) -> str:
    """The header line; whitespace in ``name`` becomes ``_`` so every reader finds 4 tokens."""
    token = re.sub(r"\s+", "_", name.strip()) or "unnamed"
    return f"{version} {token} {fps:.10g} {n_frames}"


def write_atomic(path: str | Path, lines: Iterable[str]) -> Path:
    """Write ``lines`` (newline-terminated) atomically (see :mod:`retarget.atomic`).

    Raises:
        OSError: the folder is not writable (the temporary file is removed).
    """
    return write_text_atomic(path, "".join(f"{line}\n" for line in lines), encoding="ascii")
