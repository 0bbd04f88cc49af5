"""Settings of ``retarget run``: camera set-up, operator-to-avatar mapping, smoothing, physics, scene.

Frozen dataclasses with defaults that work for the paper's set-up, loadable from TOML::

    [camera]                   # the paper's webcam (defaults)
    above_head_m = 0.4         # camera height above the top of the operator's head
    tilt_down_deg = 30         # looking down
    fovy_deg = 60              # vertical field of view (or focal_px)
    distance_m = 1.2           # horizontal camera -> operator's face
    head_top_to_face_m = 0.14  # top of the head down to the face centre (adult: ~0.14)
    plane_depth_m = 0.9        # horizontal camera -> the plane the hands move in

    [mapping]
    scale = 0                  # operator -> avatar length ratio; 0 = calibrate from the head
    calibration_s = 1.0        # seconds of tracking used for calibration
    face_near_heads = 1.2      # a hand this close to the face centre (in head widths) is at
    face_far_heads = 2.4       #   the face's depth; beyond face_far_heads on the hand plane
    face_touch_m = 0.12        # a hand at the face: its centre this far in front of the face plane

    [smoothing]
    min_cutoff_hz = 0.5        # One Euro filter on hand points
    beta = 0.01
    head_min_cutoff_hz = 1.0   # One Euro filter on head angles
    head_beta = 0.02
    max_hand_speed_px_s = 2500 # outlier gate
    bridge_s = 0.3             # gaps bridged by extrapolation; longer ones ease to rest
    rest_ease_s = 0.8          # time to ease a lost arm to the rest pose

    [physics]                  # the simulated avatar (retarget.physics); see PhysicsConfig
    enabled = true             # false: today's kinematic avatar (the IK pose is written as it is)
    max_timestep_s = 0.002     # the physics step: the frame period over the fewest substeps within this
    bandwidth_hz = 5.0         # servo natural frequency; gains kp = I w^2, kv = 2 zeta I w
    damping_ratio = 1.0        # zeta
    feedforward = "bias"       # or "inverse_dynamics", "gravity", "none"
    release_s = 0.5            # a lost arm's gains ramp down over this ...
    regain_s = 0.3             # ... and up again when it is tracked again
    relaxed_damping_time_s = 0.1  # a relaxed arm's damping: I / this
    max_speed_rad_s = 8.0      # reference speeds beyond this are followed at this

    [scene]
    desk = false               # a desk in front of the avatar; hands rest on it
    desk_height_m = 1.0        # its top above the floor (the avatar's hips are at 0.93 m)
    desk_distance_m = 0.2      # its near edge in front of the avatar's vertical axis

Unknown keys and wrong types are errors that name the file, the section and the valid keys.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from retarget.exceptions import ConfigError
from retarget.resources import load_toml
from tracking.exceptions import ConfigError as TrackingConfigError

if TYPE_CHECKING:
    from tracking.config import TrackerConfig


@dataclass(frozen=True)
class CameraConfig:
    """Where the operator's camera is and how it sees (see the module docstring for units)."""

    above_head_m: float = 0.4
    tilt_down_deg: float = 30.0
    fovy_deg: float = 60.0
    focal_px: float = 0.0
    distance_m: float = 1.2
    head_top_to_face_m: float = 0.14
    plane_depth_m: float = 0.9

    def __post_init__(self) -> None:
        _require(self, "above_head_m", -2.0 < self.above_head_m < 5.0)
        _require(self, "tilt_down_deg", -80.0 < self.tilt_down_deg < 80.0)
        _require(self, "fovy_deg", 0.0 < self.fovy_deg < 170.0)
        _require(self, "focal_px", self.focal_px >= 0.0)
        _require(self, "distance_m", self.distance_m > 0.1)
        _require(self, "head_top_to_face_m", 0.0 <= self.head_top_to_face_m < 0.4)
        _require(self, "plane_depth_m", 0.1 < self.plane_depth_m <= self.distance_m)

    def focal_length_px(self, height_px: int) -> float:
        """Focal length [px] for an image ``height_px`` high (``focal_px`` wins when set)."""
        if self.focal_px > 0:
            return self.focal_px
        return 0.5 * height_px / math.tan(math.radians(self.fovy_deg) / 2)


@dataclass(frozen=True)
class MappingConfig:
    """Operator-to-avatar mapping.

    Attributes:
        scale: avatar length / operator length; 0 calibrates it from the operator's head size.
        calibration_s: tracking time used to calibrate the scale and the reference point [s].
        face_near_heads: a hand point within this image distance of the face centre, in head-box
            widths, is taken to touch the face: it is reprojected at the face's depth, not onto
            the hand plane.
        face_far_heads: beyond this distance [head widths] the hand plane alone counts; between
            the two the depth moves linearly from one to the other. 0 turns the face depth off.
        face_touch_m: how far in front of the face plane the centre of a hand touching the face
            is [m]: half a hand's thickness, the face's relief and the IK's collision margin. At
            0.05 the targets of a signer's hand in front of the face (SOUP.mp4) lay in the avatar's
            head, where re-seeding the IK made its arm jump by up to 2.9 rad a frame; 0.12 keeps
            it converged.
    """

    scale: float = 0.0
    calibration_s: float = 1.0
    face_near_heads: float = 1.2
    face_far_heads: float = 2.4
    face_touch_m: float = 0.12

    def __post_init__(self) -> None:
        _require(self, "scale", self.scale == 0.0 or 0.2 <= self.scale <= 5.0)
        _require(self, "calibration_s", 0.0 < self.calibration_s <= 30.0)
        _require(self, "face_near_heads", 0.0 <= self.face_near_heads <= 10.0)
        _require(
            self, "face_far_heads", self.face_far_heads == 0.0 or self.face_far_heads > self.face_near_heads
        )
        _require(self, "face_touch_m", 0.0 <= self.face_touch_m <= 0.5)


@dataclass(frozen=True)
class SmoothingConfig:
    """Filters between the tracker and the IK (units in the module docstring)."""

    min_cutoff_hz: float = 0.5
    beta: float = 0.01
    head_min_cutoff_hz: float = 1.0
    head_beta: float = 0.02
    max_hand_speed_px_s: float = 2500.0
    bridge_s: float = 0.3
    rest_ease_s: float = 0.8

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "head_min_cutoff_hz", "max_hand_speed_px_s", "rest_ease_s"):
            _require(self, name, getattr(self, name) > 0)
        for name in ("beta", "head_beta", "bridge_s"):
            _require(self, name, getattr(self, name) >= 0)


class Feedforward(enum.Enum):
    """The feed-forward torque of the physics servos: inverse dynamics (``mj_rne``) on the reference."""

    #: gravity, Coriolis and joint damping at the reference's pose and velocity (inverse dynamics
    #: without the acceleration term): the servo supplies the inertial force, which smooths.
    BIAS = "bias"
    #: all of inverse dynamics, M times the reference's acceleration included: tracks closest and
    #: passes the reference's jerk on.
    INVERSE_DYNAMICS = "inverse_dynamics"
    #: gravity alone at the reference pose.
    GRAVITY = "gravity"
    #: PD alone: the arms sag by tau_g / kp.
    NONE = "none"


@dataclass(frozen=True)
class PhysicsConfig:
    """The simulated avatar that follows the IK reference (:mod:`retarget.physics`).

    Attributes:
        enabled: simulate; off gives the kinematic avatar (the reference pose is written as it is).
        max_timestep_s: the physics timestep is the frame period divided by the fewest substeps that
            keep it within this [s] (25 fps: 20 substeps of 2 ms).
        bandwidth_hz: natural frequency of every servo [Hz]: kp = I (2 pi f)^2, kv = 2 zeta I (2 pi f),
            I the joint's effective inertia in the current pose.
        damping_ratio: zeta of the servos.
        feedforward: the servos' feed-forward torque (see :class:`Feedforward`).
        release_s: on tracking loss an arm's servo gains and feed-forward ramp to zero over this [s].
        regain_s: and back to full over this when the arm is driven again [s].
        relaxed_damping_time_s: a relaxed arm's servo damping is I / this [s]: it settles under
            gravity instead of swinging.
        max_speed_rad_s: the reference velocity a servo follows is capped at this [rad/s] (and its
            acceleration at the actuation rule's peak acceleration, ``avatar.toml``): a jump between
            two frames is followed as fast as the body moves, not in one frame.
    """

    enabled: bool = True
    max_timestep_s: float = 0.002
    bandwidth_hz: float = 5.0
    damping_ratio: float = 1.0
    feedforward: Feedforward = Feedforward.BIAS
    release_s: float = 0.5
    regain_s: float = 0.3
    relaxed_damping_time_s: float = 0.1
    max_speed_rad_s: float = 8.0

    def __post_init__(self) -> None:
        _require(self, "max_speed_rad_s", 0.5 <= self.max_speed_rad_s <= 100.0)
        _require(self, "max_timestep_s", 1e-4 <= self.max_timestep_s <= 0.01)
        _require(self, "bandwidth_hz", 0.1 <= self.bandwidth_hz <= 50.0)
        _require(self, "damping_ratio", 0.05 <= self.damping_ratio <= 5.0)
        _require(self, "release_s", 0.0 <= self.release_s <= 10.0)
        _require(self, "regain_s", 0.0 <= self.regain_s <= 10.0)
        _require(self, "relaxed_damping_time_s", 0.005 <= self.relaxed_damping_time_s <= 10.0)
        if not isinstance(self.feedforward, Feedforward):
            raise ConfigError(
                f"[PhysicsConfig] feedforward = {self.feedforward!r}; valid: {[f.value for f in Feedforward]}"
            )


@dataclass(frozen=True)
class SceneConfig:
    """What surrounds the simulated avatar (physics only; world axes: x left, y back, z up).

    Attributes:
        desk: a desk in front of the avatar: the hands and arms rest on it and cannot pass through.
        desk_height_m: height of its top surface above the floor [m].
        desk_distance_m: its near edge's distance in front of the avatar's vertical axis [m].
    """

    desk: bool = False
    desk_height_m: float = 1.0
    desk_distance_m: float = 0.2

    def __post_init__(self) -> None:
        _require(self, "desk_height_m", 0.3 <= self.desk_height_m <= 1.6)
        _require(self, "desk_distance_m", 0.05 <= self.desk_distance_m <= 1.5)


@dataclass(frozen=True)
class RunConfig:
    """Everything ``retarget run`` can be told in a config file.

    The tracker's sections (``[skin]``, ``[face]``, ``[skin_model]``, ``[scene_motion]``,
    ``[blobs]``, ``[init]``, ``[motion]``, ``[features]``, ``[head_motion]``; see
    :class:`tracking.TrackerConfig`) may stand in the same file; they make :attr:`tracker`. Without a
    ``[head_motion]`` section the nick cue follows ``[camera] tilt_down_deg``.
    """

    camera: CameraConfig = field(default_factory=CameraConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    tracker: TrackerConfig | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> RunConfig:
        """Load a config file; missing keys keep their defaults.

        Raises:
            ConfigError: malformed TOML, an unknown section or key, or a value of the wrong type or
                out of range; the message names the file.
        """
        from tracking.config import TrackerConfig  # the tracker's settings (and OpenCV) only here
        from tracking.head_motion import HeadMotionConfig

        data = load_toml(Path(path))
        sections = {f.name for f in dataclasses.fields(cls)} - {"tracker"}
        tracker_sections = {f.name for f in dataclasses.fields(TrackerConfig)}
        unknown = sorted(set(data) - sections - tracker_sections)
        if unknown:
            raise ConfigError(
                f"{path}: unknown section(s) {unknown}; valid: {sorted(sections | tracker_sections)}"
            )
        built: dict[str, Any] = {}
        tracking = {name: value for name, value in data.items() if name in tracker_sections}
        for name, section_cls in (
            ("camera", CameraConfig),
            ("mapping", MappingConfig),
            ("smoothing", SmoothingConfig),
            ("physics", PhysicsConfig),
            ("scene", SceneConfig),
        ):
            built[name] = _section(path, name, section_cls, data.get(name, {}))
        if tracking:
            try:
                tracker = TrackerConfig.from_mapping(tracking)
            except TrackingConfigError as err:
                raise ConfigError(f"{path}: {err}") from err
            if "head_motion" not in tracking:  # the nick cue for this file's camera
                head = HeadMotionConfig().for_camera(built["camera"].tilt_down_deg)
                tracker = dataclasses.replace(tracker, head_motion=head)
            built["tracker"] = tracker
        return cls(**built)


def _section(path: str | Path, name: str, section_cls: type, values: Any) -> Any:
    if not isinstance(values, dict):
        raise ConfigError(f"{path}: [{name}] must be a table of keys")
    valid = {f.name: f for f in dataclasses.fields(section_cls)}
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown} in [{name}]; valid: {sorted(valid)}")
    built: dict[str, Any] = {}
    for key, value in values.items():
        default = valid[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{path}: [{name}] {key} must be true or false; got {value!r}")
            built[key] = value
        elif isinstance(default, enum.Enum):
            choices = [member.value for member in type(default)]
            if value not in choices:
                raise ConfigError(f"{path}: [{name}] {key} must be one of {choices}; got {value!r}")
            built[key] = type(default)(value)
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: [{name}] {key} must be a number; got {value!r}")
        else:
            built[key] = float(value)
    try:
        return section_cls(**built)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err


def _require(obj: object, name: str, ok: bool) -> None:
    if not ok:
        raise ConfigError(f"[{type(obj).__name__}] {name} = {getattr(obj, name)!r} is out of range")
