"""The tests' BVH reader: the hierarchy (names, offsets, channels, End Sites), frames and frame time.

A test oracle, not part of the package: a small parser written independently of the writer in
:mod:`retarget.export.bvh` and of the package's reader of ``--bvh-skeleton`` files
(:mod:`retarget.export.bvh_reader`), so a test can read our files back with
it, and robust to what real BVH files from other tools contain: tabs or spaces, CRLF line ends,
6 channels on every joint (Bandai Namco), a different rotation order per joint (CMU, Second Life),
names with colons (Mixamo's ``mixamorig:Hips``). ``scripts/fuzz_readers.py`` fuzzes it: any
malformed input raises :class:`~retarget.exceptions.BvhFormatError` with the line, quickly and in
memory proportional to the file (the hierarchy is read without recursion, the frames before any
array is sized from ``Frames:``, numbers are ASCII decimals).

Conventions of :meth:`BvhMotion.forward_kinematics`, as Blender's importer reads a file:

- Rotation channels apply in the order listed, each about the joint's axes at rest (intrinsic):
  ``Zrotation Xrotation Yrotation`` is ``R = Rz @ Rx @ Ry``, and a child's position is
  ``p_child = p_parent + R_parent_world @ t_child``.
- Position channels *replace* the OFFSET on the axes they name (Bandai's files repeat each joint's
  OFFSET in its position channels; a root with OFFSET 0 0 0, as most files have, reads the same
  either way).
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from retarget.exceptions import BvhError, BvhFormatError

#: The channel names of the BVH format, as a reader spells them (case is normalised on read).
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_LOWER = {name.lower(): name for name in CHANNEL_NAMES}
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
_COUNT = re.compile(r"[0-9]{1,18}")  # ASCII digits only: str.isdigit() also takes '²', which int() refuses
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


@dataclass(frozen=True, eq=False)
class BvhJoint:
    """One ROOT or JOINT of a BVH hierarchy.

    Attributes:
        name: the joint name as written (may contain ``:``).
        parent: index of the parent joint in :attr:`BvhMotion.joints`, ``None`` for the root.
        offset: (3,) position relative to the parent at rest [file unit].
        channels: channel names in file order, e.g. ``("Zrotation", "Xrotation", "Yrotation")``.
        end_site: (3,) offset of its End Site [file unit], or ``None``.
        channel_start: index of its first channel in a frame row.
    """

    name: str
    parent: int | None
    offset: npt.NDArray[np.float64] = field(repr=False)
    channels: tuple[str, ...]
    end_site: npt.NDArray[np.float64] | None = field(repr=False)
    channel_start: int

    @property
    def rotation_order(self) -> str:
        """The rotation channels' axes in file order, e.g. ``"ZXY"`` (``""`` when none)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))


@dataclass(frozen=True, eq=False)
class BvhMotion:
    """A parsed BVH file.

    Attributes:
        path: the file it was read from.
        joints: every ROOT/JOINT in file order (parents before children).
        frames: (n_frames, n_channels) channel values [file unit, deg], columns in file order.
        frame_time: time between frames [s].
    """

    path: Path
    joints: tuple[BvhJoint, ...]
    frames: npt.NDArray[np.float64] = field(repr=False)
    frame_time: float

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.frames.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second [Hz]."""
        return 1.0 / self.frame_time

    @property
    def names(self) -> tuple[str, ...]:
        """Joint names in file order."""
        return tuple(j.name for j in self.joints)

    def joint(self, name: str) -> BvhJoint:
        """The joint called ``name``.

        Raises:
            BvhError: no such joint; the message lists the file's joints.
        """
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise BvhError(f"no joint {name!r} in {self.path}; joints: {list(self.names)}")

    def channel_values(self, name: str) -> npt.NDArray[np.float64]:
        """(n_frames, n_channels_of_joint) values of joint ``name``'s channels [file unit, deg]."""
        joint = self.joint(name)
        return self.frames[:, joint.channel_start : joint.channel_start + len(joint.channels)].copy()

    def local_transforms(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Each joint's transform relative to its parent, per frame.

        Returns:
            (n_frames, n_joints, 3) translations [file unit] and (n_frames, n_joints, 3, 3)
            rotations (parent from child).
        """
        n = self.n_frames
        translations = np.empty((n, len(self.joints), 3))
        rotations = np.empty((n, len(self.joints), 3, 3))
        for index, joint in enumerate(self.joints):
            t = np.broadcast_to(joint.offset, (n, 3)).copy()
            r = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
            turns = [k for k, channel in enumerate(joint.channels) if channel.endswith("rotation")]
            for k, channel in enumerate(joint.channels):
                if channel.endswith("position"):
                    t[:, _AXIS_INDEX[channel[0]]] = self.frames[:, joint.channel_start + k]
            if turns and n:
                # Upper-case axes: intrinsic, R = R_first @ R_second @ R_third, as the channels apply.
                angles = self.frames[:, [joint.channel_start + k for k in turns]]
                r = Rotation.from_euler(joint.rotation_order, angles, degrees=True).as_matrix()
            translations[:, index] = t
            rotations[:, index] = r
        return translations, rotations

    def forward_kinematics(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """World positions and rotations of every joint, per frame (conventions: module docstring).

        Returns:
            (n_frames, n_joints, 3) positions [file unit, file axes] and (n_frames, n_joints, 3, 3)
            rotations (world from joint).
        """
        translations, local = self.local_transforms()
        positions = np.empty_like(translations)
        rotations = np.empty_like(local)
        for index, joint in enumerate(self.joints):
            if joint.parent is None:
                positions[:, index] = translations[:, index]
                rotations[:, index] = local[:, index]
            else:
                parent_rot = rotations[:, joint.parent]
                positions[:, index] = positions[:, joint.parent] + np.einsum(
                    "nij,nj->ni", parent_rot, translations[:, index]
                )
                rotations[:, index] = parent_rot @ local[:, index]
        return positions, rotations

    def end_site_positions(self) -> dict[str, npt.NDArray[np.float64]]:
        """Joint name -> (n_frames, 3) world position of its End Site [file unit, file axes]."""
        positions, rotations = self.forward_kinematics()
        return {
            joint.name: positions[:, i] + rotations[:, i] @ joint.end_site
            for i, joint in enumerate(self.joints)
            if joint.end_site is not None
        }


class _Lines:
    """The file's non-blank lines as (1-based number, tokens), with a cursor."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.items = [(n, line.split()) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
        self.pos = 0

    def error(self, problem: str, line: int | None = None) -> BvhFormatError:
        if line is None:
            line = self.items[self.pos][0] if self.pos < len(self.items) else self.last_line
        return BvhFormatError(self.path, line, problem)

    @property
    def last_line(self) -> int | None:
        return self.items[-1][0] if self.items else None

    def next(self, expected: str) -> tuple[int, list[str]]:
        if self.pos >= len(self.items):
            raise self.error(f"the file ends where {expected} was expected")
        item = self.items[self.pos]
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        number, tokens = self.next(f"'{word}'")
        if tokens != [word]:
            raise BvhFormatError(self.path, number, f"expected '{word}', found {_shown(tokens)!r}")
        return number


def _floats(lines: _Lines, number: int, tokens: list[str], what: str) -> list[float]:
    if not all(map(_NUMBER.fullmatch, tokens)):
        bad = next(t for t in tokens if not _NUMBER.fullmatch(t))
        raise BvhFormatError(lines.path, number, f"{what}: not a number: {_shorten(bad)!r}")
    values = [float(t) for t in tokens]
    if not all(map(math.isfinite, values)):
        bad = next(t for t, v in zip(tokens, values, strict=True) if not math.isfinite(v))
        raise BvhFormatError(lines.path, number, f"{what}: values must be finite, found {_shorten(bad)!r}")
    return values


def _shorten(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else f"{text[: limit - 10]}...({len(text)} characters)"


def _shown(tokens: list[str]) -> str:
    return _shorten(" ".join(tokens), 80)


def _offset(lines: _Lines, owner: str) -> npt.NDArray[np.float64]:
    number, tokens = lines.next(f"the OFFSET of {owner}")
    if tokens[0].upper() != "OFFSET" or len(tokens) != 4:
        raise BvhFormatError(
            lines.path, number, f"expected 'OFFSET x y z' for {owner}, found {_shown(tokens)!r}"
        )
    return np.array(_floats(lines, number, tokens[1:], f"OFFSET of {owner}"))


def _channels(lines: _Lines, owner: str) -> tuple[str, ...]:
    number, tokens = lines.next(f"the CHANNELS of {owner}")
    if tokens[0].upper() != "CHANNELS" or len(tokens) < 2 or not _COUNT.fullmatch(tokens[1]):
        raise BvhFormatError(
            lines.path, number, f"expected 'CHANNELS n name...' for {owner}, found {_shown(tokens)!r}"
        )
    count, names = int(tokens[1]), tokens[2:]
    if count != len(names):
        raise BvhFormatError(lines.path, number, f"CHANNELS of {owner} says {count} but names {len(names)}")
    channels = []
    for name in names:
        canonical = _CHANNEL_BY_LOWER.get(name.lower())
        if canonical is None:
            raise BvhFormatError(
                lines.path,
                number,
                f"unknown channel {_shorten(name)!r} of {owner}; channels: {list(CHANNEL_NAMES)}",
            )
        if canonical in channels:
            raise BvhFormatError(lines.path, number, f"channel {canonical} of {owner} is listed twice")
        channels.append(canonical)
    return tuple(channels)


def _parse_hierarchy(lines: _Lines, root: str) -> tuple[list[BvhJoint], int]:
    """Parse the ROOT's block (from its '{') and every joint in it; the joints and the channel count.

    A loop over a stack of open joints, not a recursion: any nesting depth reads.
    """
    joints: list[BvhJoint] = []
    end_sites: dict[int, npt.NDArray[np.float64]] = {}
    open_joints: list[int] = []  # indices in ``joints``, innermost last
    n_channels = 0

    def open_joint(name: str, parent: int | None) -> None:
        nonlocal n_channels
        lines.expect("{")
        offset = _offset(lines, name)
        channels = _channels(lines, name)
        joints.append(BvhJoint(name, parent, offset, channels, None, n_channels))
        n_channels += len(channels)
        open_joints.append(len(joints) - 1)

    open_joint(root, None)
    while open_joints:
        index = open_joints[-1]
        name = joints[index].name
        number, tokens = lines.next(f"'}}' closing joint {name}")
        keyword = tokens[0].upper()
        if tokens == ["}"]:
            open_joints.pop()
        elif keyword == "JOINT":
            if len(tokens) < 2:
                raise BvhFormatError(lines.path, number, "JOINT without a name")
            open_joint(" ".join(tokens[1:]), index)
        elif keyword == "END" and len(tokens) >= 2 and tokens[1].upper() == "SITE":
            if index in end_sites:
                raise BvhFormatError(lines.path, number, f"joint {name} has a second End Site")
            lines.expect("{")
            end_sites[index] = _offset(lines, f"the End Site of {name}")
            lines.expect("}")
        else:
            raise BvhFormatError(
                lines.path,
                number,
                f"expected JOINT, End Site or '}}' in joint {name}, found {_shown(tokens)!r}",
            )
    for index, end_site in end_sites.items():
        j = joints[index]
        joints[index] = BvhJoint(j.name, j.parent, j.offset, j.channels, end_site, j.channel_start)
    return joints, n_channels


def _motion_header(lines: _Lines) -> tuple[int, float]:
    lines.expect("MOTION")
    number, tokens = lines.next("'Frames: n'")
    if len(tokens) != 2 or tokens[0].lower() != "frames:" or not _COUNT.fullmatch(tokens[1]):
        raise BvhFormatError(
            lines.path, number, f"expected 'Frames: n' (n: up to 18 digits 0-9), found {_shown(tokens)!r}"
        )
    n_frames = int(tokens[1])
    number, tokens = lines.next("'Frame Time: seconds'")
    if len(tokens) != 3 or [t.lower() for t in tokens[:2]] != ["frame", "time:"]:
        raise BvhFormatError(lines.path, number, f"expected 'Frame Time: seconds', found {_shown(tokens)!r}")
    frame_time = _floats(lines, number, tokens[2:], "Frame Time")[0]
    if frame_time <= 0.0:
        raise BvhFormatError(lines.path, number, f"Frame Time must be > 0 s, found {tokens[2]}")
    return n_frames, frame_time


def parse_bvh(text: str, path: str | Path = "<string>") -> BvhMotion:
    """Parse BVH text (``path`` names it in error messages).

    Raises:
        BvhFormatError: the text is not a BVH file; the message gives the line and the problem.
    """
    lines = _Lines(Path(path), text)
    if not lines.items:
        raise BvhFormatError(lines.path, None, "the file is empty; a BVH file starts with HIERARCHY")
    lines.expect("HIERARCHY")
    number, tokens = lines.next("'ROOT name'")
    if tokens[0].upper() != "ROOT" or len(tokens) < 2:
        raise BvhFormatError(lines.path, number, f"expected 'ROOT name', found {_shown(tokens)!r}")
    joints, n_channels = _parse_hierarchy(lines, " ".join(tokens[1:]))
    duplicates = sorted(name for name, count in Counter(j.name for j in joints).items() if count > 1)
    if duplicates:
        raise BvhFormatError(lines.path, None, f"joint names must be unique; repeated: {duplicates[:10]}")
    n_frames, frame_time = _motion_header(lines)
    rows = []  # the frames present, so that memory follows the file, not the 'Frames:' count
    for i in range(n_frames):
        number, tokens = lines.next(f"frame {i} of {n_frames} (the header announces {n_frames})")
        if len(tokens) != n_channels:
            raise BvhFormatError(
                lines.path,
                number,
                f"frame {i} has {len(tokens)} values; the hierarchy has {n_channels} channels",
            )
        rows.append(_floats(lines, number, tokens, f"frame {i}"))
    if lines.pos < len(lines.items):
        number, _ = lines.items[lines.pos]
        extra = len(lines.items) - lines.pos
        raise BvhFormatError(
            lines.path, number, f"{extra} line(s) after the {n_frames} frames the header announces"
        )
    frames = np.array(rows, dtype=np.float64).reshape(n_frames, n_channels)
    frames.setflags(write=False)
    return BvhMotion(path=lines.path, joints=tuple(joints), frames=frames, frame_time=frame_time)


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a ``.bvh`` file.

    Raises:
        BvhFormatError: the file cannot be read or is not valid BVH (with the file and line).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise BvhFormatError(path, None, f"cannot read the file: {err.strerror or err}") from err
    return parse_bvh(text, path)
