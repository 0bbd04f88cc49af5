"""Read a user's BVH skeleton (``--bvh-skeleton FILE.bvh``): its hierarchy and its frames.

What other tools write: tabs or spaces, CRLF line ends, 6 channels on every joint (Bandai Namco),
a rotation order per joint (CMU, Second Life), names with colons (Mixamo's ``mixamorig:Hips``).
Malformed input raises :class:`~retarget.exceptions.BvhFormatError` with the file and line. The
hierarchy is read without recursion; frames are read as they come (``Frames:`` is not trusted to
size anything).

Forward kinematics follows the convention of Blender's importer: rotation channels apply in the
order listed, intrinsic (``Zrotation Xrotation Yrotation`` is ``R = Rz Ry... = Rz @ Rx @ Ry``); a
child's position is ``p_parent + G_parent @ t_child``; position channels replace the OFFSET on the
axes they name.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from retarget.exceptions import BvhFormatError

#: Channel names as written by BVH files (compared case-insensitively).
CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_BY_LOWER = {c.lower(): c for c in CHANNELS}
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_COUNT = re.compile(r"[0-9]{1,9}")


@dataclass(frozen=True, eq=False)
class BvhNode:
    """One ROOT or JOINT of a BVH hierarchy.

    Attributes:
        name: as written.
        parent: index of its parent, ``None`` for the root.
        offset: (3,) rest offset from the parent [file unit].
        channels: channel names in file order.
        end_site: (3,) End Site offset [file unit] or ``None``.
        column: index of its first channel in a frame row.
    """

    name: str
    parent: int | None
    offset: npt.NDArray[np.float64] = field(repr=False)
    channels: tuple[str, ...]
    end_site: npt.NDArray[np.float64] | None = field(repr=False)
    column: int

    @property
    def rotation_order(self) -> str:
        """The rotation channels' axes in file order (``""`` when it has none)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))


@dataclass(frozen=True, eq=False)
class BvhFile:
    """A parsed BVH file.

    Attributes:
        path: where it was read from.
        nodes: every joint in file order (parents first).
        frames: (n_frames, n_channels) channel values [file unit, deg].
        frame_time: [s].
    """

    path: Path
    nodes: tuple[BvhNode, ...]
    frames: npt.NDArray[np.float64] = field(repr=False)
    frame_time: float

    @property
    def names(self) -> tuple[str, ...]:
        """Joint names in file order."""
        return tuple(n.name for n in self.nodes)

    def pose(self, frame: int | None) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """World positions (n, 3) [file unit] and rotations (n, 3, 3) of a frame (``None``: all zero)."""
        n = len(self.nodes)
        positions, rotations = np.zeros((n, 3)), np.zeros((n, 3, 3))
        row = self.frames[frame] if frame is not None else np.zeros(self.frames.shape[1])
        for i, node in enumerate(self.nodes):
            translation, local = node_transform(node, row)
            if node.parent is None:
                positions[i], rotations[i] = translation, local
            else:
                p = node.parent
                positions[i] = positions[p] + rotations[p] @ translation
                rotations[i] = rotations[p] @ local
        return positions, rotations


def node_transform(
    node: BvhNode, row: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """A joint's translation [file unit] and rotation relative to its parent in one frame row."""
    translation = node.offset.copy()
    rotation = np.eye(3)
    for k, channel in enumerate(node.channels):
        value = float(row[node.column + k])
        axis = "XYZ".index(channel[0])
        if channel.endswith("position"):
            translation[axis] = value
        else:
            rotation = rotation @ Rotation.from_euler(channel[0], math.radians(value)).as_matrix()
    return translation, rotation


class _Lines:
    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.items = [(k + 1, line.split()) for k, line in enumerate(text.splitlines())]
        self.items = [(k, words) for k, words in self.items if words]
        self.at = 0

    def error(self, problem: str, line: int | None = None) -> BvhFormatError:
        if line is None:
            line = self.items[min(self.at, len(self.items) - 1)][0] if self.items else None
        return BvhFormatError(self.path, line, problem)

    def next(self, what: str) -> tuple[int, list[str]]:
        if self.at >= len(self.items):
            raise self.error(f"the file ends where {what} was expected")
        item = self.items[self.at]
        self.at += 1
        return item

    def peek(self) -> list[str] | None:
        return self.items[self.at][1] if self.at < len(self.items) else None


def _numbers(lines: _Lines, line: int, words: list[str], what: str) -> list[float]:
    out = []
    for word in words:
        if not _NUMBER.fullmatch(word):
            raise lines.error(f"{what}: not a number: {word[:40]!r}", line)
        value = float(word)
        if not math.isfinite(value):
            raise lines.error(f"{what}: values must be finite, found {word[:40]!r}", line)
        out.append(value)
    return out


def _offset(lines: _Lines, owner: str) -> npt.NDArray[np.float64]:
    line, words = lines.next(f"OFFSET of {owner}")
    if words[0].upper() != "OFFSET" or len(words) != 4:
        raise lines.error(f"expected 'OFFSET x y z' for {owner}, found {' '.join(words)[:60]!r}", line)
    return np.array(_numbers(lines, line, words[1:], f"OFFSET of {owner}"))


def _channels(lines: _Lines, owner: str) -> tuple[str, ...]:
    line, words = lines.next(f"CHANNELS of {owner}")
    if words[0].upper() != "CHANNELS" or len(words) < 2 or not _COUNT.fullmatch(words[1]):
        raise lines.error(f"expected 'CHANNELS n name...' for {owner}", line)
    count = int(words[1])
    names = words[2:]
    if len(names) != count:
        raise lines.error(f"CHANNELS of {owner} says {count} but lists {len(names)}", line)
    out = []
    for name in names:
        if name.lower() not in _BY_LOWER:
            raise lines.error(f"unknown channel {name[:40]!r} of {owner}; channels: {list(CHANNELS)}", line)
        out.append(_BY_LOWER[name.lower()])
    if len(set(out)) != len(out):
        raise lines.error(f"CHANNELS of {owner} repeat a channel: {out}", line)
    return tuple(out)


def parse_bvh_text(text: str, path: str | Path = "<string>") -> BvhFile:
    """Parse BVH text (see the module docstring).

    Raises:
        BvhFormatError: malformed input; the message has the file and line.
    """
    lines = _Lines(Path(path), text.lstrip("\ufeff"))
    if not lines.items:
        raise BvhFormatError(Path(path), None, "the file is empty")
    line, words = lines.next("HIERARCHY")
    if words[0].upper() != "HIERARCHY":
        raise lines.error("expected 'HIERARCHY'", line)
    line, words = lines.next("ROOT")
    if words[0].upper() != "ROOT" or len(words) < 2:
        raise lines.error("expected 'ROOT name'", line)
    nodes: list[BvhNode] = []
    stack: list[int] = []  # open joints
    column = 0

    def open_joint(name: str, parent: int | None) -> None:
        nonlocal column
        line, words = lines.next("'{'")
        if words != ["{"]:
            raise lines.error(f"expected '{{' after joint {name}", line)
        offset = _offset(lines, name)
        channels = _channels(lines, name)
        nodes.append(BvhNode(name, parent, offset, channels, None, column))
        column += len(channels)
        stack.append(len(nodes) - 1)

    open_joint(" ".join(words[1:]), None)
    while stack:
        line, words = lines.next(f"JOINT, End Site or '}}' in joint {nodes[stack[-1]].name}")
        head = words[0].upper()
        if head == "JOINT" and len(words) >= 2:
            open_joint(" ".join(words[1:]), stack[-1])
        elif head == "END" and len(words) == 2 and words[1].upper() == "SITE":
            _, brace = lines.next("'{'")
            if brace != ["{"]:
                raise lines.error("expected '{' after End Site")
            end = _offset(lines, f"the End Site of {nodes[stack[-1]].name}")
            _, close = lines.next("'}'")
            if close != ["}"]:
                raise lines.error("expected '}' after the End Site's OFFSET")
            node = nodes[stack[-1]]
            nodes[stack[-1]] = BvhNode(node.name, node.parent, node.offset, node.channels, end, node.column)
        elif words == ["}"]:
            stack.pop()
        else:
            found = " ".join(words)[:40]
            raise lines.error(
                f"expected JOINT, End Site or '}}' in joint {nodes[stack[-1]].name}, found {found!r}", line
            )
    line, words = lines.next("MOTION")
    if words[0].upper() != "MOTION":
        raise lines.error("expected 'MOTION' after the hierarchy", line)
    line, words = lines.next("Frames:")
    if len(words) != 2 or words[0].lower() != "frames:" or not _COUNT.fullmatch(words[1]):
        raise lines.error("expected 'Frames: n'", line)
    n_frames = int(words[1])
    line, words = lines.next("Frame Time:")
    if len(words) != 3 or [w.lower() for w in words[:2]] != ["frame", "time:"]:
        raise lines.error("expected 'Frame Time: seconds'", line)
    frame_time = _numbers(lines, line, words[2:], "Frame Time")[0]
    if not frame_time > 0:
        raise lines.error(f"Frame Time must be > 0 [s], got {words[2]}", line)
    rows: list[list[float]] = []
    while len(rows) < n_frames:
        line, words = lines.next(f"frame {len(rows)} of {n_frames}")
        if len(words) != column:
            raise lines.error(f"frame {len(rows)} has {len(words)} values; the hierarchy has {column}", line)
        rows.append(_numbers(lines, line, words, f"frame {len(rows)}"))
    if not rows:
        raise lines.error("the file has no frames (Frames: 0)")
    return BvhFile(Path(path), tuple(nodes), np.array(rows, dtype=np.float64), frame_time)


def read_bvh_file(path: str | Path) -> BvhFile:
    """Read and parse a BVH file.

    Raises:
        BvhFormatError: it cannot be read or is malformed.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise BvhFormatError(path, None, f"cannot read the file: {err.strerror or err}") from err
    return parse_bvh_text(text, path)
