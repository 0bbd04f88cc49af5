"""From the tracker's image points to avatar hand targets (paper section 5).

The operator frame W of the camera model: origin at the operator's face centre, X to the image's
right (the operator's left, in a frontal view), Y down, Z horizontal away from the camera. The
camera sits ``above_head_m + head_top_to_face_m`` over the origin and ``distance_m`` in front of
it, tilted down by ``tilt_down_deg``: a rotation about X only and a shift in y and z, exactly the
paper's simplified camera (equation 5).

A hand pixel is reprojected onto the vertical plane ``plane_depth_m`` from the camera (equation 4
with known Z_w); the face pixel onto the face plane Z = 0. A hand near the face in the image (the
paper's hand touching the face) is at the face's depth, not on the hand plane: within
``face_near_heads`` head widths of the face centre it is reprojected ``face_touch_m`` in front of
the face plane, beyond ``face_far_heads`` onto the hand plane, and in between at a depth moving
linearly from one to the other (no jump as the hand comes off the face). The avatar target is

    target = avatar_face + scale * A (hand_W - face_W)

with A mapping W's axes to the avatar's world (X -> +x its left, Y -> -z, Z -> +y backwards),
``face_W`` the operator's face centre and ``avatar_face`` the avatar's, both fixed after the first
``calibration_s`` of tracking. Right and left are the person's: the operator's right hand drives
the avatar's right hand. ``scale`` is the avatar's head height over the operator's, unless the
config fixes it: the width of the avatar's face skin (seen from its operator camera) over the
operator's head box width reprojected onto the face plane.

Any other avatar (``--avatar MODEL.xml``) is driven the same way from its own face centre, with the
scale measured against the shipped avatar's face (a person's head says how big the person is, not
how big a cartoon head is) times the avatar's :attr:`~retarget.avatar.Avatar.size_ratio`, its arm
length over the shipped avatar's: a hand at the end of the operator's reach lands at the end of
the avatar's.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.avatar.kinematics import body_geoms
from retarget.camera import SimplifiedCamera, reproject_to_plane
from retarget.config import CameraConfig, MappingConfig
from retarget.exceptions import AvatarError
from tracking.observation import TargetState

logger = logging.getLogger(__name__)


#: W axes (X right/operator's left, Y down, Z away from the camera) -> avatar world (x left, y back, z up).
W_TO_AVATAR = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def operator_camera(config: CameraConfig, width: int, height: int) -> SimplifiedCamera:
    """The paper's simplified camera for an image size, in the operator frame W.

    Pixel coordinates passed to it are relative to the principal point (the image centre).
    """
    f = config.focal_length_px(height)
    tilt = math.radians(config.tilt_down_deg)
    # Camera centre in W: above the face (negative Y, Y points down), in front (negative Z).
    centre = np.array([0.0, -(config.above_head_m + config.head_top_to_face_m), -config.distance_m])
    # World -> camera rotation: the camera looks along +Z tilted down (towards +Y) by `tilt`.
    c, s = math.cos(tilt), math.sin(tilt)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    t = -R @ centre
    return SimplifiedCamera(a_u=f, a_v=f, tilt_rad=tilt, t_y=float(t[1]), t_z=float(t[2]))


@functools.lru_cache(maxsize=4)
def _face_skin(avatar: Avatar) -> tuple[float, float, float, float, float]:
    """Mean of the face-skin points the operator camera sees [m], their apparent height and width [m]."""
    model = avatar.model
    data = avatar.new_data()
    mujoco.mj_camlight(model, data)
    cam = model.camera("operator").id
    axes = data.cam_xmat[cam].reshape(3, 3)  # columns: right, up, back
    origin = data.cam_xpos[cam].copy()
    face = set(face_geom_ids(avatar))
    aim = face_aim_point(avatar, data) - origin
    aim /= np.linalg.norm(aim)
    # Rays over a cone around the face; keep the hits on skin of the face.
    hits = []
    geomid = np.zeros(1, dtype=np.int32)
    spread = np.radians(8.0)
    for a in np.linspace(-spread, spread, 61):
        for b in np.linspace(-spread, spread, 61):
            ray = aim + a * axes[:, 0] + b * axes[:, 1]
            ray /= np.linalg.norm(ray)
            dist = mujoco.mj_ray(model, data, origin, ray, None, 1, -1, geomid)
            if dist > 0 and int(geomid[0]) in face:
                hits.append(origin + dist * ray)
    if not hits:
        raise AvatarError("cannot see the avatar's face from its operator camera")
    points = np.array(hits)
    centre = points.mean(axis=0)
    # Apparent height, measured as the operator's is: the face's extent in the image (1st to 99th
    # percentile of the rows it covers), carried back onto the vertical plane through its centre.
    right, up = axes[:, 0], axes[:, 1]
    forward = -axes[:, 2]
    rel = points - origin
    depth = rel @ forward
    rows = (rel @ up) / depth  # image-plane coordinates (tan of the angles off the axis)
    cols = (rel @ right) / depth
    c_row = float((centre - origin) @ up / ((centre - origin) @ forward))
    c_col = float((centre - origin) @ right / ((centre - origin) @ forward))

    def on_plane(col: float, row: float) -> npt.NDArray[np.float64]:
        ray = forward + row * up + col * right
        return origin + ray * (centre[1] - origin[1]) / ray[1]

    top, bottom = (on_plane(c_col, float(np.percentile(rows, q))) for q in (99, 1))
    left, right_end = (on_plane(float(np.percentile(cols, q)), c_row) for q in (1, 99))
    height = float(np.linalg.norm(top - bottom))
    width = float(np.linalg.norm(right_end - left))
    return float(centre[0]), float(centre[1]), float(centre[2]), height, width


def face_geom_ids(avatar: Avatar) -> list[int]:
    """The geoms a skin tracker sees as the avatar's face: the map's, else its head body's."""
    model = avatar.model
    names = avatar.map.head.face_geoms
    if names:
        return [model.geom(g).id for g in names]
    return body_geoms(model, [avatar.body_id(avatar.map.head.body)])


def face_aim_point(avatar: Avatar, data: mujoco.MjData) -> npt.NDArray[np.float64]:
    """Where the face measurement aims [m].

    Between the map's aim sites (the eyes), else the face geoms' centre.
    """
    sites = avatar.map.head.aim_sites
    if sites:
        return np.mean([avatar.site_position(data, s) for s in sites], axis=0)
    return np.mean(data.geom_xpos[face_geom_ids(avatar)], axis=0)


def avatar_face_centre(avatar: Avatar) -> npt.NDArray[np.float64]:
    """The avatar's face centre at rest [m], as a skin tracker sees it from the operator camera.

    The mean of the face-skin surface points the operator camera sees (a grid of rays cast with
    ``mj_ray``), matching the tracker's face centre (the mean of the face's skin pixels).
    """
    return np.array(_face_skin(avatar)[:3])


def _skin_centre(head) -> tuple[float, float]:  # noqa: ANN001 - a tracking.HeadObservation
    """The head's face-skin centre: what :func:`avatar_face_centre` is the avatar's counterpart of.

    The tracker's ``face_center_px`` is the face detector's centre in its adaptive modes (nearer the
    nose); the calibration compares like with like.
    """
    return getattr(head, "skin_centre", head.face_center_px)


def avatar_face_width(avatar: Avatar) -> float:
    """Apparent width of the avatar's face skin, ears included [m] (see :func:`avatar_face_height`)."""
    return _face_skin(avatar)[4]


def avatar_face_height(avatar: Avatar) -> float:
    """Apparent height of the avatar's face skin [m].

    Its extent in the operator camera's image carried onto the vertical plane through the face
    centre, as the operator's head box is.
    """
    return _face_skin(avatar)[3]


@dataclass
class OperatorMapping:
    """Maps tracked pixels to avatar targets; calibrates itself from the first frames.

    Args:
        avatar: the avatar driven.
        camera: the camera set-up.
        mapping: scale and calibration options.
        size: (width, height) of the video [px].
    """

    avatar: Avatar
    camera: CameraConfig
    mapping: MappingConfig
    size: tuple[int, int]
    _face_samples: list[npt.NDArray[np.float64]] = field(default_factory=list, init=False)
    _head_widths: list[float] = field(default_factory=list, init=False)
    _calibrated_at: float | None = field(default=None, init=False)
    face_w: npt.NDArray[np.float64] | None = field(default=None, init=False)
    scale: float = field(default=1.0, init=False)

    def __post_init__(self) -> None:
        width, height = self.size
        self._cam = operator_camera(self.camera, width, height)
        self._P = self._cam.P
        self._centre = np.array([(width - 1) / 2, (height - 1) / 2])
        self.avatar_face = avatar_face_centre(self.avatar)
        # A person's head width is compared with a person's face: the shipped avatar's.
        reference = self.avatar if self.avatar.source is None else load_avatar()
        self._avatar_face_m = avatar_face_width(reference)
        self._hand_plane_z = self.camera.plane_depth_m - self.camera.distance_m  # < 0: nearer
        self._t0: float | None = None

    @property
    def calibrated(self) -> bool:
        """True once the reference point and scale are fixed."""
        return self.face_w is not None

    def to_plane(self, uv: npt.ArrayLike, *, z: float | None = None) -> npt.NDArray[np.float64]:
        """W point [m] of a pixel on the plane Z = ``z`` (default: the hand plane; 0: the body's)."""
        centred = np.asarray(uv, dtype=np.float64) - self._centre
        return reproject_to_plane(self._P, centred, plane_z_w=self._hand_plane_z if z is None else z)

    def observe(self, obs) -> None:  # noqa: ANN001 - a tracking.Observation
        """Feed one frame's head (if the tracker has one) to the calibration."""
        head = obs.head
        if head.state is not TargetState.LOST:
            self.observe_head(_skin_centre(head), float(head.box.x1 - head.box.x0), float(obs.timestamp_s))

    def observe_head(self, face_px: npt.ArrayLike, head_width_px: float, t_s: float) -> None:
        """Feed a tracked face centre and head-box width [px] while calibrating.

        The width, not the height, sets the scale: a head box often runs down the neck.
        """
        if self.calibrated:
            return
        if self._t0 is None:
            self._t0 = t_s
        if np.all(np.isfinite(face_px)) and head_width_px > 0:
            left = self.to_plane(np.asarray(face_px) - [head_width_px / 2, 0.0], z=0.0)
            right = self.to_plane(np.asarray(face_px) + [head_width_px / 2, 0.0], z=0.0)
            self._face_samples.append(self.to_plane(face_px, z=0.0))
            self._head_widths.append(float(np.linalg.norm(right - left)))
        if t_s - self._t0 >= self.mapping.calibration_s and self._face_samples:
            self._finish_calibration()

    def _finish_calibration(self) -> None:
        self.face_w = np.median(np.array(self._face_samples), axis=0)
        if self.mapping.scale > 0:
            self.scale = self.mapping.scale
        else:
            operator_head = float(np.median(self._head_widths))
            person = float(np.clip(self._avatar_face_m / max(operator_head, 1e-3), 0.5, 2.0))
            self.scale = person * self.avatar.size_ratio
        logger.info(
            "calibrated: face at W %s m, scale %.3f (from %d frames)",
            np.round(self.face_w, 3),
            self.scale,
            len(self._face_samples),
        )

    def force_calibration(self) -> None:
        """End calibration now with what was seen (e.g. a short clip)."""
        if not self.calibrated and self._face_samples:
            self._finish_calibration()

    def adopt_calibration(self, other: OperatorMapping) -> None:
        """Take the reference point and scale another mapping calibrated (e.g. a first pass)."""
        if other.face_w is None:
            return
        self.face_w = other.face_w.copy()
        self.scale = other.scale

    def hand_depth(
        self, hand_px: npt.ArrayLike, face_px: npt.ArrayLike | None, head_width_px: float
    ) -> float:
        """W depth Z [m] to reproject a hand pixel at: the hand plane, or nearer the face's."""
        m = self.mapping
        if face_px is None or m.face_far_heads <= 0.0 or not head_width_px > 0.0:
            return self._hand_plane_z
        offset = np.asarray(hand_px, dtype=np.float64) - np.asarray(face_px, dtype=np.float64)
        distance = math.hypot(float(offset[0]), float(offset[1])) / head_width_px
        if not math.isfinite(distance):
            return self._hand_plane_z
        at_face = min(max((m.face_far_heads - distance) / (m.face_far_heads - m.face_near_heads), 0.0), 1.0)
        return (1.0 - at_face) * self._hand_plane_z + at_face * -m.face_touch_m

    def hand_target(
        self,
        hand_px: npt.ArrayLike,
        *,
        face_px: npt.ArrayLike | None = None,
        head_width_px: float = 0.0,
    ) -> npt.NDArray[np.float64] | None:
        """Avatar world target [m] for a tracked hand pixel; ``None`` before calibration.

        Args:
            hand_px: the hand point [px].
            face_px: this frame's face centre [px], if the head is tracked (see :meth:`hand_depth`).
            head_width_px: this frame's head-box width [px].
        """
        if self.face_w is None:
            return None
        hand_w = self.to_plane(hand_px, z=self.hand_depth(hand_px, face_px, head_width_px))
        return self.avatar_face + self.scale * (W_TO_AVATAR @ (hand_w - self.face_w))
