"""Avatar poses <-> MPEG-4 BAP and FAP frames, driven by the avatar map's joint ids.

The ids come from the avatar's map (the shipped avatar's from ``avatar.toml``). BAP rotations are
integers in 1e-5 rad (value = round(angle_rad * 1e5)); a joint of another model may carry its BAP
with a scale and an offset (value = round(bap_scale * (angle - bap_offset) * 1e5): a joint turning
against the BAP's axis, a T-pose shoulder). Face joints carry FAPs: a slide joint moves by
FAP * FAPU [m]; a hinge with a ``lever_site`` (the jaw) turns by the displacement of that site
divided by its distance from the hinge; an angular FAP (eyeballs) is 1e-5 rad. Head rotation FAPs
48-50 are the sum of the map's neck and head joints (the shipped avatar: vc4 + skullbase) on export
and go to the joints that carry them as ``fap_alt`` (skullbase) on import when the file animates
no neck BAP. A model without a face to measure has no FAPU: it may carry angular FAPs only.

On import, angles beyond the avatar's joint limits are clipped and counted (real files carry poses
our avatar cannot take, e.g. VREng's 360-degree sweeps).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import SIDES, Avatar, JointSpec
from retarget.exceptions import FbaError
from retarget.fba.fapu import AU_RAD
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import FAPS, NUM_BAPS, NUM_FAPS

logger = logging.getLogger(__name__)

#: Head rotation FAPs and the joint suffix they sum over on export.
_HEAD_FAPS = {48: "tilt", 49: "torsion", 50: "roll"}


@dataclass(frozen=True)
class _FapJoint:
    """How one face joint's qpos relates to its FAP: qpos = fap_value * scale."""

    joint: JointSpec
    scale: float  # [m per FAP unit] for slides, [rad per FAP unit] for hinges


@dataclass(frozen=True)
class ClipReport:
    """How many joint values an import had to clip to the avatar's limits.

    Attributes:
        clipped: joint name -> number of frames clipped.
        frames: frames converted.
    """

    clipped: dict[str, int]
    frames: int

    @property
    def total(self) -> int:
        """Clipped joint values over all frames."""
        return sum(self.clipped.values())


class FbaMap:
    """The avatar's BAP and FAP mapping, precomputed for fast per-frame conversion.

    Args:
        avatar: the loaded avatar.
    """

    def __init__(self, avatar: Avatar) -> None:
        self.avatar = avatar
        self.bap_joints = tuple(j for j in avatar.joints if j.bap is not None)
        self.fap_joints = tuple(self._fap_joint(j) for j in avatar.joints if j.fap is not None)
        self.head_joints = {
            fap: tuple(sorted(avatar.head_sum_joints(fap), key=lambda j: j.qpos_index)) for fap in _HEAD_FAPS
        }
        # BAPs of the neck and head joints: a frame animating one drives the neck from the BAPs
        self.neck_bap_ids = tuple(
            sorted(
                {i for joints in self.head_joints.values() for j in joints for i in (j.bap, *j.bap_sum) if i}
            )
        )
        self.lower, self.upper = avatar.lower_upper()
        self.bap_mask = np.zeros(NUM_BAPS, dtype=bool)
        self.bap_mask[[j.bap - 1 for j in self.bap_joints]] = True  # type: ignore[operator]
        self.fap_mask = np.zeros(NUM_FAPS, dtype=bool)
        self.fap_mask[[fj.joint.fap - 1 for fj in self.fap_joints]] = True  # type: ignore[operator]
        self.fap_mask[[fap - 1 for fap in _HEAD_FAPS]] = True
        # Per joint (ids as plain ints): its BAP, qpos index, the BAPs its value comes from on
        # import, and BAP = scale * (angle - offset) (1 and 0 for most joints).
        self._bap_export = [
            (int(j.bap) - 1, j.qpos_index, j.bap_scale, j.bap_offset) for j in self.bap_joints if j.bap
        ]
        self._bap_sources = [
            (j.qpos_index, (int(j.bap), *j.bap_sum), j.bap_scale, j.bap_offset)
            for j in self.bap_joints
            if j.bap
        ]
        self._fap_sources = [
            (fj.joint.qpos_index, (int(fj.joint.fap or 0), *fj.joint.fap_fallback), fj.scale)
            for fj in self.fap_joints
        ]
        self._head_sources = [(j.qpos_index, int(j.fap_alt)) for j in avatar.joints if j.fap_alt]

    def _fap_joint(self, joint: JointSpec) -> _FapJoint:
        spec = FAPS[joint.fap - 1]  # type: ignore[operator]
        if spec.units == "AU":
            if joint.kind != "hinge":
                raise FbaError(f"{joint.name} carries angular FAP {spec.name} but is a slide joint")
            return _FapJoint(joint, AU_RAD)
        if self.avatar.fapu is None:
            raise FbaError(
                f"{joint.name} carries displacement FAP {spec.name} [{spec.units}], but "
                f"{self.avatar.model_file} has no face to measure FAP units on; remove that id from the map"
            )
        unit_m = self.avatar.fapu.unit(spec.units)
        if joint.kind == "slide":
            return _FapJoint(joint, unit_m)
        if joint.lever_site is None:
            raise FbaError(
                f"hinge {joint.name} carries displacement FAP {spec.name} [{spec.units}] but has no "
                "lever_site in avatar.toml to turn the displacement into an angle"
            )
        return _FapJoint(joint, unit_m / self._lever_m(joint))

    def _lever_m(self, joint: JointSpec) -> float:
        model = self.avatar.model
        data = self.avatar.new_data()
        jnt_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint.name)
        site = self.avatar.site_position(data, joint.lever_site)  # type: ignore[arg-type]
        lever = float(np.linalg.norm(site - data.xanchor[jnt_id]))
        if lever < 1e-3:
            raise FbaError(f"lever site of {joint.name} lies on its hinge")
        return lever

    # -- export ---------------------------------------------------------------------------------

    def pose_to_baps(self, qpos: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(296,) BAP values [1e-5 rad] of a pose; :attr:`bap_mask` says which are set."""
        q = np.asarray(qpos, dtype=np.float64)
        values = np.zeros(NUM_BAPS, dtype=np.int64)
        for bap, index, scale, offset in self._bap_export:
            values[bap] = round(scale * (q[index] - offset) / AU_RAD)
        return values

    def pose_to_faps(self, qpos: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(68,) FAP values [FAPU, AU] of a pose; :attr:`fap_mask` says which are set."""
        q = np.asarray(qpos, dtype=np.float64)
        values = np.zeros(NUM_FAPS, dtype=np.int64)
        for fj in self.fap_joints:
            values[fj.joint.fap - 1] = round(q[fj.joint.qpos_index] / fj.scale)  # type: ignore[operator]
        for fap, joints in self.head_joints.items():
            values[fap - 1] = round(sum(q[j.qpos_index] for j in joints) / AU_RAD)
        return values

    # -- import ---------------------------------------------------------------------------------

    def apply_baps(self, values: npt.ArrayLike, mask: npt.ArrayLike, qpos: npt.NDArray[np.float64]) -> None:
        """Set the joints of ``qpos`` (in place) from one frame of BAPs [1e-5 rad].

        A joint is set when its BAP or one of its ``bap_sum`` BAPs is masked; the masked ones add.
        """
        v = np.asarray(values, dtype=np.float64)
        m = np.asarray(mask, dtype=bool)
        for qpos_index, ids, scale, offset in self._bap_sources:
            present = [i for i in ids if m[i - 1]]
            if present:
                qpos[qpos_index] = offset + sum(v[i - 1] for i in present) * AU_RAD / scale

    def apply_faps(
        self,
        values: npt.ArrayLike,
        mask: npt.ArrayLike,
        qpos: npt.NDArray[np.float64],
        *,
        neck_from_baps: bool = False,
    ) -> None:
        """Set the face joints (and, unless the BAPs drive the neck, the head) from FAPs."""
        v = np.asarray(values, dtype=np.float64)
        m = np.asarray(mask, dtype=bool)
        for qpos_index, ids, scale in self._fap_sources:
            source = next((i for i in ids if m[i - 1]), None)  # own FAP first, then fallbacks
            if source is not None:
                qpos[qpos_index] = v[source - 1] * scale
        if not neck_from_baps:
            for qpos_index, fap in self._head_sources:
                if m[fap - 1]:
                    qpos[qpos_index] = v[fap - 1] * AU_RAD

    def clip(self, qpos: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """Clip ``qpos`` to the joint limits in place; returns which entries were clipped."""
        out = (qpos < self.lower) | (qpos > self.upper)
        np.clip(qpos, self.lower, self.upper, out=qpos)
        return out


@functools.lru_cache(maxsize=4)
def fba_map(avatar: Avatar) -> FbaMap:
    """The (cached) :class:`FbaMap` of an avatar."""
    return FbaMap(avatar)


class FbaPoser:
    """Avatar poses from FBA frames, one frame at a time (a stream, or a file frame by frame).

    A parameter not sent keeps its value, as an MPEG-4 decoder does; the first frame starts from
    the rest pose. Each pose shown is clipped to the joint limits, and the clipped values counted.
    On a mapped avatar whose arms carry no BAP ids, those arms follow the shipped avatar's hands
    through the IK (:class:`_ArmsByHands`): in a file and in a stream alike.

    Args:
        avatar: the avatar.
    """

    def __init__(self, avatar: Avatar) -> None:
        self.avatar = avatar
        self._map = fba_map(avatar)
        self._q = avatar.rest_qpos
        self._clipped = np.zeros(avatar.model.nq, dtype=np.int64)
        self.frames = 0
        self._neck_bap_index = np.array([i - 1 for i in self._map.neck_bap_ids], dtype=np.intp)
        by_hands = [side for side in SIDES if any(j.bap is None for j in avatar.arm_joints(side))]
        self._arms = _ArmsByHands(avatar, by_hands) if by_hands else None  # never the shipped avatar

    def pose(
        self,
        *,
        bap_values: npt.ArrayLike | None = None,
        bap_mask: npt.ArrayLike | None = None,
        fap_values: npt.ArrayLike | None = None,
        fap_mask: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.float64]:
        """The pose after one more frame (BAPs and/or FAPs with their masks) [rad, m]; a new array.

        The head FAPs 48-50 move the neck unless the frame's BAPs animate it.
        """
        neck_from_baps = False
        if bap_values is not None and bap_mask is not None:
            self._map.apply_baps(bap_values, bap_mask, self._q)
            neck_from_baps = bool(np.asarray(bap_mask, dtype=bool)[self._neck_bap_index].any())
        if fap_values is not None and fap_mask is not None:
            self._map.apply_faps(fap_values, fap_mask, self._q, neck_from_baps=neck_from_baps)
        shown = self._q.copy()
        self._clipped += self._map.clip(shown)
        if self._arms is not None:
            self._arms.pose(
                shown, bap_values=bap_values, bap_mask=bap_mask, fap_values=fap_values, fap_mask=fap_mask
            )
        self.frames += 1
        return shown

    def report(self) -> ClipReport:
        """The joint values clipped to the avatar's limits so far."""
        return ClipReport(
            clipped={self.avatar.joints[i].name: int(c) for i, c in enumerate(self._clipped) if c},
            frames=self.frames,
        )


def animation_to_poses(
    avatar: Avatar,
    *,
    bap: FbaAnimation | None = None,
    fap: FbaAnimation | None = None,
) -> tuple[npt.NDArray[np.float64], ClipReport]:
    """Turn a BAP and/or FAP animation into avatar poses (:class:`FbaPoser` over every frame).

    Each frame starts from the previous one (a parameter not sent keeps its value, as an MPEG-4
    decoder does), the first from the rest pose. With both files, the longer sets the frame count
    and the shorter holds its last frame.

    A mapped avatar (another model) whose map gives some arm's IK joints no BAP ids follows the
    shipped avatar's hand instead (:class:`FbaPoser` does, frame by frame: :class:`_ArmsByHands`).

    Returns:
        (n_frames, nq) poses [rad, m] and a report of the values clipped to joint limits.
    """
    check_animations(bap, fap)
    n = max(a.values.shape[0] for a in (bap, fap) if a is not None)
    poses = np.empty((n, avatar.model.nq))
    poser = FbaPoser(avatar)
    for k, frame in enumerate(animation_frames(bap, fap)):
        poses[k] = poser.pose(**frame)
    report = poser.report()
    if report.total:
        logger.info("clipped %d joint values to the avatar's limits: %s", report.total, report.clipped)
    return poses, report


def check_animations(bap: FbaAnimation | None, fap: FbaAnimation | None) -> None:
    """Refuse no animation, or a BAP animation given as the FAP one (or the reverse).

    Raises:
        FbaError: what was given and expected.
    """
    if bap is None and fap is None:
        raise FbaError("animation_to_poses needs a BAP or a FAP animation")
    for anim, kind in ((bap, "bap"), (fap, "fap")):
        if anim is not None and anim.kind != kind:
            raise FbaError(f"expected a {kind.upper()} animation, got a {anim.kind.upper()} one")


def animation_frames(bap: FbaAnimation | None, fap: FbaAnimation | None) -> Iterator[dict[str, Any]]:
    """The frames of a BAP and/or FAP animation as :meth:`FbaPoser.pose` keywords.

    With both, the longer sets the frame count and the shorter holds its last frame.
    """
    check_animations(bap, fap)
    n = max(a.values.shape[0] for a in (bap, fap) if a is not None)
    for k in range(n):
        frame: dict[str, Any] = {}
        if bap is not None:
            kb = min(k, bap.values.shape[0] - 1)
            frame.update(bap_values=bap.values[kb], bap_mask=bap.mask[kb])
        if fap is not None:
            kf = min(k, fap.values.shape[0] - 1)
            frame.update(fap_values=fap.values[kf], fap_mask=fap.mask[kf])
        yield frame


class _ArmsByHands:
    """The arms of a mapped avatar put where the shipped avatar's hands are, frame by frame.

    For arms whose IK joints carry no BAP ids (another model's shoulders): the same FBA frame is
    played on the shipped avatar; its hand position relative to its shoulder, times the avatar's
    :attr:`~retarget.avatar.Avatar.size_ratio`, from the avatar's shoulder, is that hand's IK
    target (warm-started from frame to frame, ``iterations`` QP steps each).

    Args:
        avatar: the mapped avatar.
        sides: the arms to pose.
        iterations: IK iterations per frame.
    """

    def __init__(self, avatar: Avatar, sides: list[str], *, iterations: int = 12) -> None:
        from retarget.avatar import load_avatar
        from retarget.ik import HandIK

        self.avatar = avatar
        self.sides = tuple(sides)
        self.iterations = iterations
        self.shipped = load_avatar()
        self._shipped_poser = FbaPoser(self.shipped)
        self._ik = HandIK(avatar)
        rest = avatar.new_data()
        self._shoulders = {side: avatar.shoulder_position(rest, side) for side in self.sides}
        self._index = {side: [j.qpos_index for j in avatar.arm_joints(side)] for side in self.sides}
        self._data = mujoco.MjData(self.shipped.model)
        # the shipped avatar's hand sites and shoulder bodies, looked up once (pose() runs per frame)
        shipped = self.shipped
        self._shipped_ids = {
            side: (
                shipped.model.site(shipped.hand_site(side)).id,
                shipped.body_id(shipped.map.arm(side).shoulder),
            )
            for side in self.sides
        }

    def pose(self, qpos: npt.NDArray[np.float64], **frame: Any) -> None:
        """Set the arms of ``qpos`` (the avatar's pose of this frame) in place from the FBA ``frame``."""
        data = self._data
        data.qpos[:] = self._shipped_poser.pose(**frame)
        mujoco.mj_kinematics(self.shipped.model, data)
        ratio = self.avatar.size_ratio
        targets = {
            side: self._shoulders[side] + ratio * (data.site_xpos[site] - data.xpos[shoulder])
            for side, (site, shoulder) in self._shipped_ids.items()
        }
        result = self._ik.solve(targets, max_iterations=self.iterations)
        for side in self.sides:
            qpos[self._index[side]] = result.qpos[self._index[side]]


def poses_to_animations(
    avatar: Avatar, poses: npt.ArrayLike, *, fps: float, name: str = "retarget"
) -> tuple[FbaAnimation, FbaAnimation]:
    """Turn (n_frames, nq) avatar poses into a BAP and a FAP animation (every carried param masked)."""
    q = np.asarray(poses, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != avatar.model.nq:
        raise FbaError(f"poses must be (n_frames, {avatar.model.nq}); got {q.shape}")
    fmap = fba_map(avatar)
    bap_values = (
        np.stack([fmap.pose_to_baps(row) for row in q]) if len(q) else np.zeros((0, NUM_BAPS), np.int64)
    )
    fap_values = (
        np.stack([fmap.pose_to_faps(row) for row in q]) if len(q) else np.zeros((0, NUM_FAPS), np.int64)
    )
    bap = FbaAnimation(
        kind="bap",
        version="3.2",
        name=name,
        fps=fps,
        values=bap_values,
        mask=np.tile(fmap.bap_mask, (len(q), 1)),
    )
    fap = FbaAnimation(
        kind="fap",
        version="2.1",
        name=name,
        fps=fps,
        values=fap_values,
        mask=np.tile(fmap.fap_mask, (len(q), 1)),
    )
    return bap, fap
