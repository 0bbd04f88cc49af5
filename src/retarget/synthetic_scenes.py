"""Randomised scenes of the synthetic operator: other people, rooms, light and framing, with ground truth.

The demo clip (:mod:`retarget.synthetic`) is one light-skinned figure in a blue shirt before a plain
grey wall. A tracker tuned on it, or on a handful of real clips, fails in the next room; these
scenes vary what a skin tracker depends on, one condition at a time:

- skin from very light to very dark;
- skin-coloured walls: beige, peach, wood, red;
- a wooden desk in front of the person, the hands resting on it;
- patterned (stripes, checks) and skin-coloured clothes;
- warm, dim and coloured (green, blue) light;
- face-only framing, where the hands leave the view and come back in.

Each condition draws its exact colours from a seeded random generator within its range, builds the
avatar model with those looks (``mujoco.MjSpec``: materials, procedural textures, a desk geom, the
lights, a close-up camera), and renders the operator clip with :func:`render_synthetic_operator`,
which writes the per-frame ground truth (visible hand centroids and areas, head turn and nick).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, load_avatar
from retarget.keyframes import Keyframe
from retarget.resources import avatar_model_dir
from retarget.synthetic import DEFAULT_SCRIPT, SyntheticClip, render_synthetic_operator
from tracking.observation import TargetState

__all__ = ["CONDITIONS", "SCENE_SCRIPT", "SceneCondition", "build_scene_avatar", "render_scene"]

RGB = tuple[float, float, float]

SKIN_TONES: dict[str, RGB] = {
    "very_light": (0.96, 0.84, 0.77),
    "light": (0.87, 0.68, 0.56),
    "medium": (0.76, 0.55, 0.40),
    "brown": (0.55, 0.36, 0.24),
    "very_dark": (0.30, 0.19, 0.13),
}
"""Skin base colours [linear RGB of the material, 0-1]: Fitzpatrick-like steps from I-II to VI."""


@dataclass(frozen=True)
class SceneCondition:
    """One condition of the scorecard and its ranges (colours jittered by the seed).

    Attributes:
        name: the condition's name.
        skin: key of :data:`SKIN_TONES`.
        wall: ``"plain"``, ``"wood"`` or ``"wallpaper"``.
        wall_rgb: the wall's base colour (its pattern's main colour) [0-1].
        shirt: ``"plain"``, ``"stripes"``, ``"checks"`` or ``"knit"``.
        shirt_rgb: the shirt's base colour; ``None``: the skin's colour (a skin-coloured top).
        desk: a wooden desk in front of the person.
        light_rgb: colour of the key light and the headlight [0-1].
        light_gain: intensity factor of all lights [-].
        camera: ``"operator"`` (the paper's webcam) or ``"face"`` (a close-up at eye level: the
            hands are out of view at rest and come in when raised).
    """

    name: str
    skin: str = "light"
    wall: str = "plain"
    wall_rgb: RGB = (0.82, 0.84, 0.86)
    shirt: str = "plain"
    shirt_rgb: RGB | None = (0.16, 0.30, 0.55)
    desk: bool = False
    light_rgb: RGB = (1.0, 1.0, 1.0)
    light_gain: float = 1.0
    camera: str = "operator"


CONDITIONS: tuple[SceneCondition, ...] = (
    SceneCondition("baseline"),
    SceneCondition("skin_very_light", skin="very_light"),
    SceneCondition("skin_medium", skin="medium"),
    SceneCondition("skin_brown", skin="brown"),
    SceneCondition("skin_very_dark", skin="very_dark"),
    SceneCondition("wall_beige", wall_rgb=(0.86, 0.74, 0.60)),
    SceneCondition("wall_peach", wall_rgb=(0.95, 0.70, 0.58)),
    SceneCondition("wall_wood", wall="wood", wall_rgb=(0.60, 0.40, 0.24)),
    SceneCondition("wall_red", wall_rgb=(0.62, 0.16, 0.13)),
    SceneCondition("desk_wood", desk=True),
    SceneCondition("shirt_stripes", shirt="stripes", shirt_rgb=(0.75, 0.15, 0.15)),
    SceneCondition("shirt_skin_coloured", shirt="knit", shirt_rgb=None),
    SceneCondition("light_warm", light_rgb=(1.0, 0.78, 0.52)),
    SceneCondition("light_dim", light_gain=0.45),
    SceneCondition("light_green", light_rgb=(0.75, 1.0, 0.75)),
    SceneCondition("face_only_hands_enter", camera="face"),
)
"""The scorecard's conditions, one change from the baseline each."""

_WAVE = DEFAULT_SCRIPT[1]
_TURNS = DEFAULT_SCRIPT[4]
_NODS = DEFAULT_SCRIPT[5]
_POINT = DEFAULT_SCRIPT[2]
_REST = ("rest", ((0.0, DEFAULT_SCRIPT[0][1][0][1]), (0.8, DEFAULT_SCRIPT[0][1][0][1])))

SCENE_SCRIPT: tuple[tuple[str, tuple[Keyframe, ...]], ...] = (_REST, _WAVE, _TURNS, _NODS, _POINT, _REST)
"""The scenes' script (9.6 s): rest, wave, head turns, head nods, pointing, rest."""

FACE_CAMERA_POS_M = (0.0, -0.95, 1.95)
FACE_CAMERA_TILT_DEG = 30.0
FACE_CAMERA_FOVY_DEG = 45.0
"""The close-up webcam [m, deg, deg]: the paper's view from above, nearer and narrower, so the head
and shoulders fill it; hands at rest are below the view, a waving hand comes in."""

DESK = {"top_z_m": 1.02, "front_y_m": -0.75, "back_y_m": -0.22, "half_width_m": 0.7, "thickness_m": 0.03}
"""The desk in front of the person [m]: its top just under the hands at rest."""


def _jitter(rgb: RGB, rng: np.random.Generator, amount: float = 0.03) -> RGB:
    out = np.clip(np.asarray(rgb) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return (float(out[0]), float(out[1]), float(out[2]))


def _wood(rgb: RGB, rng: np.random.Generator, size: int = 256) -> npt.NDArray[np.uint8]:
    """A wood-grain texture: stripes of the base colour waving with noise."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    warp = 6.0 * np.sin(x / 23.0 + rng.uniform(0, 6)) + 3.0 * np.sin(x / 7.0 + rng.uniform(0, 6))
    grain = 0.5 + 0.5 * np.sin((y + warp) / 3.1)
    shade = 0.78 + 0.22 * grain + rng.normal(0.0, 0.03, (size, size))
    return _rgb8(np.clip(np.asarray(rgb)[None, None, :] * shade[..., None], 0, 1))


def _stripes(rgb: RGB, other: RGB, size: int = 64, width: int = 8) -> npt.NDArray[np.uint8]:
    rows = (np.arange(size) // width) % 2 == 0
    image = np.where(rows[:, None, None], np.asarray(rgb), np.asarray(other)) * np.ones((1, size, 1))
    return _rgb8(image)


def _knit(rgb: RGB, rng: np.random.Generator, size: int = 128) -> npt.NDArray[np.uint8]:
    """A knitted-looking texture: the base colour with a small cable pattern and noise."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    cable = 0.85 + 0.15 * np.abs(np.sin(x / 2.0 + 0.5 * np.sin(y / 3.0)))
    shade = cable + rng.normal(0.0, 0.04, (size, size))
    return _rgb8(np.clip(np.asarray(rgb)[None, None, :] * shade[..., None], 0, 1))


def _rgb8(image: npt.NDArray[np.float64]) -> npt.NDArray[np.uint8]:
    return np.ascontiguousarray((np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8))


def _texture(spec: mujoco.MjSpec, name: str, image: npt.NDArray[np.uint8]) -> None:
    height, width = image.shape[:2]
    texture = spec.add_texture(
        name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=width, height=height, nchannel=3
    )
    texture.data = image.tobytes()


def _use_texture(material: mujoco.MjsMaterial, texture: str, repeat: tuple[float, float]) -> None:
    textures = list(material.textures)
    textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture
    material.textures = textures
    material.texrepeat = list(repeat)
    material.rgba = [1.0, 1.0, 1.0, 1.0]


def build_scene_avatar(condition: SceneCondition, *, seed: int = 0, avatar: Avatar | None = None) -> Avatar:
    """The avatar with a condition's looks, lights, desk and cameras (same joints, same qpos layout).

    Args:
        condition: the scene condition.
        seed: draws the exact colours within the condition's ranges.
        avatar: the avatar to dress (default: the shipped one).

    Returns:
        An :class:`Avatar` whose model renders the scene (its joints and keyframes are the avatar's).
    """
    avatar = avatar or load_avatar()
    rng = np.random.default_rng(seed)
    spec = mujoco.MjSpec.from_file(str(avatar_model_dir() / "avatar.xml"))
    skin = _jitter(SKIN_TONES[condition.skin], rng)
    spec.material("skin").rgba = [*skin, 1.0]
    wall = _jitter(condition.wall_rgb, rng)
    backdrop = spec.material("backdrop")
    if condition.wall == "wood":
        _texture(spec, "wall_wood", _wood(wall, rng))
        _use_texture(backdrop, "wall_wood", (6, 6))
    else:
        backdrop.rgba = [*wall, 1.0]
    shirt_rgb = skin if condition.shirt_rgb is None else _jitter(condition.shirt_rgb, rng)
    shirt = spec.material("shirt")
    if condition.shirt == "stripes":
        _texture(spec, "shirt_stripes", _stripes(shirt_rgb, (0.92, 0.92, 0.9)))
        _use_texture(shirt, "shirt_stripes", (3, 3))
    elif condition.shirt == "checks":
        texture = spec.add_texture(
            name="shirt_checks",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            width=64,
            height=64,
            rgb1=list(shirt_rgb),
            rgb2=[0.1, 0.1, 0.1],
        )
        _use_texture(shirt, texture.name, (6, 6))
    elif condition.shirt == "knit":
        _texture(spec, "shirt_knit", _knit(shirt_rgb, rng))
        _use_texture(shirt, "shirt_knit", (8, 8))
    else:
        shirt.rgba = [*shirt_rgb, 1.0]
    if condition.desk:
        d = DESK
        _texture(spec, "desk_wood", _wood((0.62, 0.42, 0.26), rng))
        desk_material = spec.add_material(name="desk_wood")
        _use_texture(desk_material, "desk_wood", (3, 3))
        spec.worldbody.add_geom(
            name="desk",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[d["half_width_m"], (d["back_y_m"] - d["front_y_m"]) / 2, d["thickness_m"] / 2],
            pos=[0.0, (d["back_y_m"] + d["front_y_m"]) / 2, d["top_z_m"] - d["thickness_m"] / 2],
            material="desk_wood",
            group=1,
            contype=0,
            conaffinity=0,
        )
    gain = condition.light_gain
    light = np.asarray(_jitter(condition.light_rgb, rng, 0.02)) * gain
    for lamp in spec.worldbody.lights:
        lamp.diffuse = list(np.clip(np.asarray(lamp.diffuse) * light, 0, 1))
    headlight = spec.visual.headlight
    headlight.ambient = list(np.clip(np.asarray(headlight.ambient) * light, 0, 1))
    headlight.diffuse = list(np.clip(np.asarray(headlight.diffuse) * light, 0, 1))
    tilt = np.radians(FACE_CAMERA_TILT_DEG)
    spec.worldbody.add_camera(
        name="face",
        pos=list(FACE_CAMERA_POS_M),
        xyaxes=[1, 0, 0, 0, float(np.sin(tilt)), float(np.cos(tilt))],
        fovy=FACE_CAMERA_FOVY_DEG,
    )
    model = spec.compile()
    if model.nq != avatar.model.nq:  # pragma: no cover - the scene adds no joints
        raise RuntimeError(f"scene model has nq={model.nq}, the avatar {avatar.model.nq}")
    return dataclasses.replace(avatar, model=model)


def render_scene(
    out_dir: str | Path,
    condition: SceneCondition,
    *,
    seed: int = 0,
    fps: float = 25.0,
    size: tuple[int, int] = (640, 480),
    script: Sequence[tuple[str, Sequence[Keyframe]]] = SCENE_SCRIPT,
    progress: Callable[[int, int], None] | None = None,
) -> SyntheticClip:
    """Render one condition's clip and ground truth into ``out_dir`` (see :mod:`retarget.synthetic`)."""
    avatar = build_scene_avatar(condition, seed=seed)
    return render_synthetic_operator(
        out_dir, fps=fps, size=size, camera=condition.camera, script=script, avatar=avatar, progress=progress
    )


MIN_VISIBLE_PX = 150
"""A hand showing at least this many pixels is in view: scored for its point and coverage [px]."""

HIDDEN_PX = 20
"""A hand showing fewer pixels than this is out of view: reporting it TRACKED is a ghost [px]."""


@dataclass(frozen=True)
class SceneScore:
    """One scorecard row.

    Attributes:
        name: the condition.
        frames: frames scored [-].
        hand_median_px: per hand, median distance of the tracked point from the visible hand's
            centroid over the frames it is in view and TRACKED [px].
        coverage: per hand, share of its in-view frames on which it is reported (any state but LOST) [-].
        ghost_frames: per hand, frames on which it is reported TRACKED while out of view [-].
        turn_r: correlation of the tracked turn with the neck's torsion over the head turns [-].
        nick_r: correlation of the tracked nick with the neck's tilt over the head nods [-].
        head_found: share of frames with the person in view on which a head is tracked [-].
    """

    name: str
    frames: int
    hand_median_px: dict[str, float]
    coverage: dict[str, float]
    ghost_frames: dict[str, int]
    turn_r: float
    nick_r: float
    head_found: float


def score_scene(name: str, observations: Sequence, ground_truth: str | Path) -> SceneScore:  # noqa: ANN401
    """Score a tracked scene (:class:`tracking.Observation` per frame) against its ground truth CSV."""
    import csv
    import math

    with Path(ground_truth).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    n = min(len(rows), len(observations))
    rows, observations = rows[:n], list(observations)[:n]

    def cell(row: dict[str, str], key: str) -> float:
        value = row[key]
        return float(value) if value != "" else math.nan

    median, coverage, ghosts = {}, {}, {}
    for side in ("right", "left"):
        errors, in_view, reported, ghost = [], 0, 0, 0
        for row, obs in zip(rows, observations, strict=True):
            area = cell(row, f"{side}_hand_area_px")
            area = 0.0 if math.isnan(area) else area
            hand = obs.hand(side)
            if area >= MIN_VISIBLE_PX:
                in_view += 1
                reported += int(hand.is_known)
                if hand.state is TargetState.TRACKED:
                    gx, gy = cell(row, f"{side}_hand_x"), cell(row, f"{side}_hand_y")
                    errors.append(math.dist(hand.point_px, (gx, gy)))
            elif area < HIDDEN_PX and hand.state is TargetState.TRACKED:
                ghost += 1
        median[side] = float(np.median(errors)) if errors else math.nan
        coverage[side] = reported / in_view if in_view else math.nan
        ghosts[side] = ghost

    def corr(segment: str, truth: str, tracked: str) -> float:
        pick = [i for i, r in enumerate(rows) if r["segment"] == segment]
        if len(pick) < 3:
            return math.nan
        a = np.array([cell(rows[i], truth) for i in pick])
        b = np.array([getattr(observations[i], tracked) for i in pick])
        if np.std(a) == 0 or np.std(b) == 0:
            return 0.0
        return float(np.corrcoef(a, b)[0, 1])

    present = [i for i, r in enumerate(rows) if r["present"] == "1"]
    found = sum(observations[i].found for i in present) / len(present) if present else math.nan
    return SceneScore(
        name,
        n,
        median,
        coverage,
        ghosts,
        corr("head_turns", "turn_deg", "turn_deg"),
        corr("head_nods", "nick_deg", "nick_deg"),
        found,
    )
