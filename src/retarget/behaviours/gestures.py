"""The gesture library: predefined motions stored as standard ``.bap`` (and ``.fap``) files.

Shipped gestures (``src/retarget/gestures/``, made on our avatar by ``scripts/make_gestures.py``):
greeting (opening a call), leave_taking, point_left, point_right, nod_yes, shake_no. Users add their
own ``.bap`` files, the real EPFL/VREng files included. A gesture only takes over the joints its
file animates; the mixer (:mod:`retarget.behaviours.mixer`) blends it in and out of live motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar
from retarget.exceptions import RetargetError
from retarget.fba import read_fba
from retarget.fba.conversion import animation_to_poses, fba_map


class GestureError(RetargetError):
    """An unknown gesture name or an unusable gesture file."""


def builtin_gestures() -> dict[str, list[Path]]:
    """Shipped gestures: name -> its files (``.bap`` and, where it has a face part, ``.fap``)."""
    folder = Path(str(resources.files("retarget") / "gestures"))
    out: dict[str, list[Path]] = {}
    for path in sorted(folder.glob("*.bap")) + sorted(folder.glob("*.fap")):
        out.setdefault(path.stem, []).append(path)
    return out


@dataclass(frozen=True, eq=False)
class Gesture:
    """A gesture as avatar poses.

    Attributes:
        name: the gesture's name (the file stem for user files).
        fps: frame rate of its file [Hz].
        poses: (n, nq) avatar poses [rad, m].
        animated: (nq,) True for the joints the gesture drives.
        files: the files it was read from.
    """

    name: str
    fps: float
    poses: npt.NDArray[np.float64] = field(repr=False)
    animated: npt.NDArray[np.bool_] = field(repr=False)
    files: tuple[Path, ...] = ()

    @property
    def duration_s(self) -> float:
        """Length [s]."""
        return (len(self.poses) - 1) / self.fps

    def sample(self, t_s: float) -> npt.NDArray[np.float64]:
        """The pose at ``t_s`` seconds into the gesture (held at the ends), linearly interpolated."""
        x = float(np.clip(t_s * self.fps, 0.0, len(self.poses) - 1))
        k = int(np.floor(x))
        if k >= len(self.poses) - 1:
            return self.poses[-1].copy()
        u = x - k
        return (1.0 - u) * self.poses[k] + u * self.poses[k + 1]


def load_gesture(name_or_path: str | Path, *, avatar: Avatar, source_unit: str | None = None) -> Gesture:
    """A shipped gesture by name, or a user's ``.bap`` file (with an optional ``.fap`` beside it).

    Args:
        name_or_path: a shipped name (see :func:`builtin_gestures`) or a path to a ``.bap`` file.
        avatar: the avatar the gesture will play on.
        source_unit: for VREng's degree-scaled BAP files, ``"deg*555.6"``.

    Raises:
        GestureError: unknown name, or a file with no joint our avatar has.
    """
    shipped = builtin_gestures()
    if str(name_or_path) in shipped:
        name, files = str(name_or_path), shipped[str(name_or_path)]
    else:
        path = Path(name_or_path)
        if path.suffix.lower() not in (".bap", ".fap") or not path.is_file():
            raise GestureError(
                f"unknown gesture {str(name_or_path)!r}; shipped gestures: {sorted(shipped)} "
                "(or give the path of a .bap file)"
            )
        name = path.stem
        files = [path] + [p for p in (path.with_suffix(".fap"),) if p.is_file() and path.suffix == ".bap"]
    bap = fap = None
    for path in files:
        anim = read_fba(path, source_unit=source_unit if path.suffix.lower() == ".bap" else None)
        if anim.kind == "bap":
            bap = anim
        else:
            fap = anim
    poses, _ = animation_to_poses(avatar, bap=bap, fap=fap)
    animated = _animated_joints(avatar, bap, fap)
    if not animated.any():
        raise GestureError(f"gesture {name!r} animates no joint of the avatar ({[str(f) for f in files]})")
    fps = (bap or fap).fps  # type: ignore[union-attr]
    return Gesture(name=name, fps=fps, poses=poses, animated=animated, files=tuple(files))


def _animated_joints(avatar: Avatar, bap, fap) -> npt.NDArray[np.bool_]:  # noqa: ANN001
    """Which joints a BAP/FAP pair drives (a parameter masked in any frame)."""
    out = np.zeros(avatar.model.nq, dtype=bool)
    bap_any = bap.mask.any(axis=0) if bap is not None else np.zeros(296, bool)
    fap_any = fap.mask.any(axis=0) if fap is not None else np.zeros(68, bool)
    for joint in avatar.joints:
        ids_b = [i for i in (joint.bap, *joint.bap_sum) if i]
        ids_f = [i for i in (joint.fap, *joint.fap_fallback, joint.fap_alt) if i]
        if any(bap_any[i - 1] for i in ids_b) or any(fap_any[i - 1] for i in ids_f):
            out[joint.qpos_index] = True
    if avatar.source is not None:
        # An arm without BAP ids follows the shipped avatar's hand through the IK
        # (animation_to_poses): it is animated where the shipped avatar's arm is.
        from retarget.avatar import load_avatar

        shipped = load_avatar()
        shipped_animated = _animated_joints(shipped, bap, fap)
        for side in ("right", "left"):
            joints = avatar.arm_joints(side)
            if any(j.bap is None for j in joints) and any(
                shipped_animated[j.qpos_index] for j in shipped.arm_joints(side)
            ):
                out[[j.qpos_index for j in joints]] = True
    _ = fba_map(avatar)  # the map is cached for the player that follows
    return out
