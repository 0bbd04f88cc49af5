"""One pipeline from tracker observations to avatar poses: gate, smooth, map, IK, head.

Observation (tracking) -> outlier gate and One Euro filter per hand [px] -> reprojection onto the
hand plane and mapping to avatar targets (:mod:`retarget.mapping`) -> IK (:mod:`retarget.ik`) ->
neck joints from the head turn/nick -> an avatar pose per frame. Each stage is timed.

A hand that is not observed is bridged by extrapolation for ``bridge_s``; after that its arm eases
to the rest pose. Nothing here reads video or imports OpenCV: :mod:`retarget.run` feeds frames.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.config import RunConfig
from retarget.filters import GateDecision, OneEuroFilter, OutlierGate
from retarget.ik import HandIK, HandStatus, IKResult
from retarget.mapping import OperatorMapping
from retarget.stats import Reservoir
from tracking.observation import TargetState

logger = logging.getLogger(__name__)

SIDES = ("right", "left")
_USABLE_STATES = frozenset({TargetState.TRACKED, TargetState.OCCLUDED, TargetState.PREDICTED})


@dataclass(frozen=True)
class PoseFrame:
    """The pipeline's output for one frame.

    Attributes:
        index: frame index.
        time_s: timestamp [s].
        qpos: the avatar pose [rad, m].
        targets: per side the avatar-world target pursued (or ``None``).
        hand_status: per side the IK status, or "rest" while easing to rest, "calibrating".
        turn_deg: head turn applied [deg] (after smoothing and limits).
        nick_deg: head nick applied [deg].
    """

    index: int
    time_s: float
    qpos: npt.NDArray[np.float64]
    targets: dict[str, npt.NDArray[np.float64] | None]
    hand_status: dict[str, str]
    turn_deg: float
    nick_deg: float


@dataclass
class StageTimer:
    """Per-stage wall time [ms] per frame, in bounded memory (:class:`retarget.stats.Reservoir`)."""

    samples: dict[str, Reservoir] = field(default_factory=dict)

    def add(self, stage: str, seconds: float) -> None:
        """Record one frame's time of a stage."""
        reservoir = self.samples.get(stage)
        if reservoir is None:
            reservoir = self.samples[stage] = Reservoir()
        reservoir.add(seconds * 1e3)

    def summary(self) -> dict[str, dict[str, float]]:
        """Median and p90 [ms] per stage (exact up to 4096 frames, then from a uniform sample)."""
        return {
            stage: {"median_ms": r.percentile(50), "p90_ms": r.percentile(90)}
            for stage, r in self.samples.items()
            if r.count
        }


class Pipeline:
    """Turns observations into avatar poses, frame by frame.

    Args:
        size: (width, height) of the video [px].
        config: run settings.
        avatar: the avatar (default: the shipped one).
    """

    def __init__(
        self, size: tuple[int, int], *, config: RunConfig | None = None, avatar: Avatar | None = None
    ) -> None:
        self.config = config or RunConfig()
        self.avatar = avatar or load_avatar()
        self.size = size
        self.ik = HandIK(self.avatar)
        self.mapping = OperatorMapping(self.avatar, self.config.camera, self.config.mapping, size)
        sm = self.config.smoothing
        self._gates = {
            s: OutlierGate(max_speed=sm.max_hand_speed_px_s, max_bridge_s=sm.bridge_s) for s in SIDES
        }
        self._filters = {s: OneEuroFilter(min_cutoff_hz=sm.min_cutoff_hz, beta=sm.beta) for s in SIDES}
        self._head_filter = OneEuroFilter(min_cutoff_hz=sm.head_min_cutoff_hz, beta=sm.head_beta)
        self._ready = self.avatar.keyframe("ready")
        # the joints the map gives the head turn and nick (a FAP-only head: its carrier joints)
        self._neck = {role: self.avatar.head_joints(role) for role in ("turn", "nick")}
        # the head turn's and nick's range [deg]: n joints share an angle evenly, so n times the
        # tightest of their ranges
        self._neck_range_deg = {
            role: (
                float(len(joints) * max(np.degrees(j.range[0]) for j in joints)),
                float(len(joints) * min(np.degrees(j.range[1]) for j in joints)),
            )
            for role, joints in self._neck.items()
        }
        self._last_t: float | None = None
        self.timer = StageTimer()

    def process(self, obs) -> PoseFrame:  # noqa: ANN001 - a tracking.Observation
        """One frame: a :class:`tracking.Observation` in, a :class:`PoseFrame` out."""
        t = float(obs.timestamp_s)
        dt = 1.0 / 25.0 if self._last_t is None else max(t - self._last_t, 1e-3)
        self._last_t = t
        t0 = time.perf_counter()
        self.mapping.observe(obs)
        targets: dict[str, npt.NDArray[np.float64] | None] = {}
        status: dict[str, str] = {}
        # a lost head has a NaN face centre and an empty box: hand_target keeps the hand plane
        face_px, head_width = obs.head.skin_centre, obs.head.box.width
        for side in SIDES:
            hand = obs.right_hand if side == "right" else obs.left_hand
            usable = hand.state in _USABLE_STATES and all(math.isfinite(v) for v in hand.point_px)
            point, decision = self._gates[side](np.array(hand.point_px) if usable else None, t)
            if point is None or decision is GateDecision.LOST:
                self._filters[side].reset()
                targets[side] = None
                status[side] = "rest" if self.mapping.calibrated else "calibrating"
                continue
            smooth = self._filters[side](point, t)
            targets[side] = self.mapping.hand_target(smooth, face_px=face_px, head_width_px=head_width)
            status[side] = "calibrating" if targets[side] is None else decision.value
        t1 = time.perf_counter()
        self.timer.add("map_filter", t1 - t0)
        result = self.ik.solve(targets)
        self._ease_free_arms(targets, dt)
        t2 = time.perf_counter()
        self.timer.add("ik", t2 - t1)
        qpos = self.ik.arms.to_full(self.ik.q, result.qpos)
        turn, nick = self._head_angles(obs, t)
        for role, value in (("turn", turn), ("nick", nick)):
            joints = self._neck[role]
            for joint in joints:  # split evenly over the joints that take it
                qpos[joint.qpos_index] = math.radians(value) / len(joints)
        for side in SIDES:
            if targets[side] is not None:
                status[side] = _status_name(result, side, status[side])
        self.timer.add("head", time.perf_counter() - t2)
        return PoseFrame(
            index=int(obs.frame_index),
            time_s=t,
            qpos=qpos,
            targets=targets,
            hand_status=status,
            turn_deg=turn,
            nick_deg=nick,
        )

    def finish_calibration(self) -> None:
        """Fix the calibration with what was seen so far (call at the end of short clips)."""
        self.mapping.force_calibration()

    def _ease_free_arms(self, targets: dict[str, npt.NDArray[np.float64] | None], dt: float) -> None:
        """Arms without a target glide to the ready pose (time constant rest_ease_s / 3)."""
        fraction = 1.0 - math.exp(-3.0 * dt / self.config.smoothing.rest_ease_s)
        q = self.ik.q
        ready = self.ik.arms.from_full(self._ready)
        changed = False
        for side in SIDES:
            if targets[side] is None:
                dofs = self.ik.arms.side_dofs[side]
                q[dofs] += fraction * (ready[dofs] - q[dofs])
                changed = True
        if changed:
            self.ik.configuration.update(q)

    def _head_angles(self, obs, t: float) -> tuple[float, float]:  # noqa: ANN001
        raw = np.array([obs.turn_deg, obs.nick_deg], dtype=np.float64)
        if not np.all(np.isfinite(raw)) or obs.head.state not in _USABLE_STATES:
            raw = np.zeros(2)  # no head: back to centre, smoothly (the filter keeps it continuous)
        turn, nick = self._head_filter(raw, t)
        (turn_lo, turn_hi), (nick_lo, nick_hi) = self._neck_range_deg["turn"], self._neck_range_deg["nick"]
        return float(np.clip(turn, turn_lo, turn_hi)), float(np.clip(nick, nick_lo, nick_hi))


def _status_name(result: IKResult, side: str, gate_status: str) -> str:
    hand = result.hands[side]
    if gate_status == GateDecision.BRIDGED.value:
        return "bridged"
    if hand.status is HandStatus.FREE:
        return "rest"
    return hand.status.value
