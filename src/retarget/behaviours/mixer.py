"""Layering live motion, gestures, idle behaviour, expressions and visemes into one pose.

Priority per body part (arms, head, torso): **live tracking over a triggered gesture over idle**.
Each layer has a weight per part that ramps between 0 and 1 over ``blend_s`` (never jumps), and
the part's pose is composed from the bottom up::

    idle/rest -> blended towards the gesture by its weight -> blended towards live by its weight

The face combines instead of overriding: expression FAPs (FAP 2 mix) plus viseme mouth FAPs are
added, the upper eyelids take the larger of the expression's closure and the idle blink.
A gesture only takes over the joints its file animates. Switching any layer on or off therefore
moves every joint continuously; the tests bound the joint speed across every switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from retarget.avatar import PARTS, Avatar
from retarget.behaviours.expressions import expression_faps
from retarget.behaviours.gestures import Gesture
from retarget.behaviours.idle import IdleBehaviour, IdleSettings
from retarget.fba.conversion import fba_map
from retarget.fba.tables import NUM_FAPS, fap_by_name


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class _Triggered:
    gesture: Gesture
    start_s: float


@dataclass
class BehaviourMixer:
    """Composes the layers frame by frame.

    Args:
        avatar: the avatar.
        idle: idle settings (seed included).
        blend_s: ramp time of every layer switch [s].
    """

    avatar: Avatar
    idle: IdleSettings = field(default_factory=IdleSettings)
    blend_s: float = 0.5

    def __post_init__(self) -> None:
        self._idle = IdleBehaviour(self.idle)
        self._rest = self.avatar.keyframe("ready")
        self._parts = {p: self.avatar.part_mask(p) for p in PARTS}
        self._face = ~np.any(list(self._parts.values()), axis=0)  # no part: the face rig (and legs)
        self._live_w = dict.fromkeys(PARTS, 0.0)
        self._gestures: list[_Triggered] = []
        self._expression_target = np.zeros(NUM_FAPS)
        self._expression_from = np.zeros(NUM_FAPS)  # the face an expression change ramps from
        self._expression_since = -math.inf
        self._last_t: float | None = None
        self._fmap = fba_map(self.avatar)
        # Face FAPs the mixer sets every frame; head rotation (48-50) stays with the head layers.
        self._face_fap_mask = self._fmap.fap_mask.copy()
        self._face_fap_mask[[47, 48, 49]] = False
        # idle head motion goes to the joints the map gives the head turn, nick and roll
        self._head = {
            axis: [j.qpos_index for j in self.avatar.head_joints(role)]
            for axis, role in (("torsion", "turn"), ("tilt", "nick"), ("roll", "roll"))
        }
        self._eyelids = [fap_by_name(n).id - 1 for n in ("close_t_l_eyelid", "close_t_r_eyelid")]

    # -- control --------------------------------------------------------------------------------

    def trigger(self, gesture: Gesture, at_s: float) -> None:
        """Play ``gesture`` from time ``at_s`` [s] (on demand: pass the current time)."""
        self._gestures.append(_Triggered(gesture, at_s))

    def set_expression(self, select1: int, intensity1: int, select2: int = 0, intensity2: int = 0) -> None:
        """The FAP 2 expression mix from now on (0-6 codes, 0-63 intensities); ramps in."""
        target = expression_faps(select1, intensity1, select2, intensity2)  # validates
        now = 0.0 if self._last_t is None else self._last_t
        self._expression_from = self._expression_shown(now)  # mid-ramp too: no jump
        self._expression_target = target
        self._expression_since = now

    def _expression_shown(self, t_s: float) -> npt.NDArray[np.float64]:
        ramp = _smoothstep((t_s - self._expression_since) / self.blend_s)
        return self._expression_from + ramp * (self._expression_target - self._expression_from)

    # -- composing ------------------------------------------------------------------------------

    def _gesture_layer(self, t_s: float) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The active gestures' pose and per-joint weight at ``t_s``."""
        pose = self._rest.copy()
        weight = np.zeros(len(pose))
        for item in self._gestures:
            local = t_s - item.start_s
            g = item.gesture
            if local < 0 or local > g.duration_s:
                continue
            env = min(_smoothstep(local / self.blend_s), _smoothstep((g.duration_s - local) / self.blend_s))
            mask = g.animated & ~self._face
            pose[mask] = g.sample(local)[mask]
            weight[mask] = np.maximum(weight[mask], env)
        return pose, weight

    def mix(
        self,
        t_s: float,
        *,
        live_qpos: npt.ArrayLike | None = None,
        live_parts: set[str] | frozenset[str] = frozenset(),
        viseme_faps: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.float64]:
        """The avatar pose at ``t_s`` [s].

        Args:
            t_s: time [s], increasing from call to call.
            live_qpos: the live (tracked) pose, if any.
            live_parts: which parts the live pose really drives this frame (of :data:`PARTS`).
            viseme_faps: (68,) mouth FAPs from speech this frame, added to the expression.
        """
        first = self._last_t is None
        dt = 0.04 if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        step = dt / self.blend_s if self.blend_s > 0 else 1.0
        for part in PARTS:
            target = 1.0 if (live_qpos is not None and part in live_parts) else 0.0
            w = self._live_w[part]
            if first:  # nothing shown yet: start where the live motion is
                self._live_w[part] = target
            else:
                self._live_w[part] = min(w + step, target) if target > w else max(w - step, target)
        # Bottom layer: rest with idle head motion.
        q = self._rest.copy()
        turn, nick, roll = self._idle.head_deg(t_s)
        for axis, value in (("torsion", turn), ("tilt", nick), ("roll", roll)):
            index = self._head[axis]
            if len(index):  # a model may have no joint about an axis (the suite humanoid: no head joints)
                q[index] = math.radians(value) / len(index)
        gesture_pose, gesture_w = self._gesture_layer(t_s)
        q = q + gesture_w * (gesture_pose - q)
        if live_qpos is not None:
            live = np.asarray(live_qpos, dtype=np.float64)
            for part in PARTS:
                w = _smoothstep(self._live_w[part])
                mask = self._parts[part]
                q[mask] = q[mask] + w * (live[mask] - q[mask])
        self._apply_face(q, t_s, viseme_faps)
        np.clip(q, self._fmap.lower, self._fmap.upper, out=q)
        return q

    def _apply_face(self, q: npt.NDArray[np.float64], t_s: float, viseme_faps) -> None:  # noqa: ANN001
        faps = self._expression_shown(t_s)
        if viseme_faps is not None:
            faps = faps + np.asarray(viseme_faps, dtype=np.float64)
        blink = self._idle.eyelid_closure(t_s)
        for index in self._eyelids:
            faps[index] = max(faps[index], blink)
        self._fmap.apply_faps(faps, self._face_fap_mask, q, neck_from_baps=True)
