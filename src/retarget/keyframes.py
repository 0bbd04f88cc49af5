"""Joint-space keyframe animation: poses at times, eased in between (cosine interpolation).

Used to design the shipped gestures and the synthetic operator's motion. A keyframe names joint
values in the units a designer thinks in: degrees for hinges, FAPU of the joint's FAP for the face
rig's slide joints. Unnamed joints take the base pose (default: rest).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar
from retarget.exceptions import RetargetError
from retarget.fba.tables import FAPS

Keyframe = tuple[float, Mapping[str, float]]


def keyframe_qpos(
    avatar: Avatar, values: Mapping[str, float], *, base: npt.ArrayLike | None = None
) -> npt.NDArray[np.float64]:
    """The qpos of one keyframe: {joint: degrees (hinge) or FAPU (slide)} over ``base``."""
    q = avatar.rest_qpos if base is None else np.array(base, dtype=np.float64)
    for name, value in values.items():
        joint = avatar.joint(name)
        if joint.kind == "hinge":
            q[joint.qpos_index] = np.radians(value)
        else:
            if joint.fap is None or avatar.fapu is None:
                raise RetargetError(f"slide joint {name}: no FAP (or no FAPU on the avatar) gives its unit")
            q[joint.qpos_index] = value * avatar.fapu.unit(FAPS[joint.fap - 1].units)
    return q


def sample_keyframes(
    avatar: Avatar,
    keys: Sequence[Keyframe],
    *,
    fps: float,
    base: npt.ArrayLike | None = None,
    check_limits: bool = True,
) -> npt.NDArray[np.float64]:
    """Poses sampled at ``fps`` from the first to the last keyframe time.

    Args:
        avatar: the avatar.
        keys: (time [s], values) in increasing time.
        fps: sampling rate [Hz].
        base: pose for joints a keyframe does not name (default: rest).
        check_limits: raise if a keyframe leaves the joint limits.

    Returns:
        (n_frames, nq) poses.
    """
    if len(keys) < 2:
        raise RetargetError("a keyframe animation needs at least two keyframes")
    times = np.array([t for t, _ in keys], dtype=np.float64)
    if np.any(np.diff(times) <= 0):
        raise RetargetError(f"keyframe times must increase; got {times.tolist()}")
    key_q = np.array([keyframe_qpos(avatar, values, base=base) for _, values in keys])
    if check_limits:
        lo, hi = avatar.lower_upper()
        bad = np.flatnonzero(np.any((key_q < lo - 1e-9) | (key_q > hi + 1e-9), axis=1))
        if bad.size:
            k = int(bad[0])
            joints = [
                j.name
                for j in avatar.joints
                if not lo[j.qpos_index] <= key_q[k, j.qpos_index] <= hi[j.qpos_index]
            ]
            raise RetargetError(f"keyframe at {times[k]:g} s leaves the joint limits of {joints}")
    # Whole frames: the last frame falls on or just after the last keyframe, which it shows.
    n_frames = int(np.ceil((times[-1] - times[0]) * fps - 1e-9)) + 1
    t = times[0] + np.arange(n_frames) / fps
    index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    u = np.clip((t - times[index]) / (times[index + 1] - times[index]), 0.0, 1.0)
    w = (0.5 - 0.5 * np.cos(np.pi * u))[:, None]
    return (1.0 - w) * key_q[index] + w * key_q[index + 1]
