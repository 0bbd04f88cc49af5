"""A synthetic operator with ground truth: the avatar, filmed by the paper's webcam, doing a script.

The avatar is a person-like figure for the tracker: skin-coloured face, forearms and hands, a blue
shirt, dark trousers and a plain light background, seen by the ``operator`` camera (0.4 m above the
head, looking down 30 degrees). It performs a known motion (waving, pointing, a hand to the face,
head turns and nods, crossing hands, leaving the view and coming back) and every frame's ground
truth is recorded: 2D hand and head points [px] from the camera's projection matrix, 3D hand
positions [m], head turn and nick [deg], and whether the person is in view.

Used by the tracker's tests, the pipeline's tests and ``retarget demo``.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.atomic import write_text_atomic
from retarget.avatar import FACE_SKIN_GEOMS, HAND_GEOMS, HAND_POINT_SITES, Avatar, load_avatar
from retarget.camera import Intrinsics, camera_from_pose
from retarget.config import CameraConfig
from retarget.keyframes import Keyframe, sample_keyframes
from retarget.render import AvatarRenderer, Mp4Writer, RenderSettings

logger = logging.getLogger(__name__)

GROUND_TRUTH_HEADER = (
    "frame",
    "time_s",
    "present",
    "head_x",
    "head_y",
    "right_hand_x",
    "right_hand_y",
    "left_hand_x",
    "left_hand_y",
    "turn_deg",
    "nick_deg",
    "right_hand_wx",
    "right_hand_wy",
    "right_hand_wz",
    "left_hand_wx",
    "left_hand_wy",
    "left_hand_wz",
    "right_hand_area_px",
    "left_hand_area_px",
    "segment",
)
"""Ground-truth columns. Image points [px] (x right, y down, pixel centres at integers as in
OpenCV): ``head_*`` = centroid of the visible face skin (head, lower face, nose, chin);
``*_hand_x/y`` = centroid of the visible hand (palm, fingers, thumb), what a skin tracker's hand
centre of gravity measures; ``*_hand_w*`` = the hand-centre site in the MuJoCo world [m] (the IK
target); ``*_area_px`` = visible hand pixels (0: hidden); ``turn_deg``/``nick_deg`` = the neck's
torsion/tilt (vc4 + skullbase) [deg], turn > 0 to the person's left, nick > 0 down."""


_WAVE: dict[str, float] = {"r_shoulder_flexion": 35, "r_shoulder_abduct": -70, "r_elbow_flexion": 110}
# A seated operator's rest: forearms forward over the desk, hands in front of the belly.
_R_READY: dict[str, float] = {"r_shoulder_flexion": 15, "r_shoulder_abduct": -12, "r_elbow_flexion": 65}
_L_READY: dict[str, float] = {"l_shoulder_flexion": 15, "l_shoulder_abduct": 12, "l_elbow_flexion": 65}
_READY = {**_R_READY, **_L_READY}


def _pose(*parts: dict[str, float], **values: float) -> dict[str, float]:
    """The ready pose overridden by ``parts`` then ``values`` (later wins)."""
    out: dict[str, float] = dict(_READY)
    for part in parts:
        out.update(part)
    out.update(values)
    return out


#: The default script: (start time [s], segment name, keyframes relative to the start).
DEFAULT_SCRIPT: tuple[tuple[str, tuple[Keyframe, ...]], ...] = (
    ("rest", ((0.0, _pose()), (1.0, _pose()))),
    (
        "wave",
        (
            (0.0, _pose()),
            (0.6, _pose(_WAVE, r_shoulder_twisting=30)),
            (0.9, _pose(_WAVE, r_shoulder_twisting=50, r_elbow_flexion=95)),
            (1.2, _pose(_WAVE, r_shoulder_twisting=15)),
            (1.5, _pose(_WAVE, r_shoulder_twisting=50, r_elbow_flexion=95)),
            (1.8, _pose(_WAVE, r_shoulder_twisting=15)),
            (2.4, _pose()),
        ),
    ),
    (
        "point_left",
        (
            (0.0, _pose()),
            (0.7, _pose(l_shoulder_flexion=70, l_shoulder_abduct=45, l_elbow_flexion=10)),
            (1.3, _pose(l_shoulder_flexion=70, l_shoulder_abduct=45, l_elbow_flexion=10)),
            (2.0, _pose()),
        ),
    ),
    (
        "hand_to_face",
        (
            (0.0, _pose()),
            (0.8, _pose(r_shoulder_flexion=60, r_shoulder_abduct=-10, r_shoulder_twisting=-40,
                        r_elbow_flexion=140)),
            (1.5, _pose(r_shoulder_flexion=60, r_shoulder_abduct=-10, r_shoulder_twisting=-40,
                        r_elbow_flexion=140)),
            (2.3, _pose()),
        ),
    ),
    (
        "head_turns",
        (
            (0.0, _pose()),
            (0.6, _pose(skullbase_torsion=25)),
            (1.4, _pose(skullbase_torsion=-25)),
            (2.0, _pose()),
        ),
    ),
    (
        "head_nods",
        (
            (0.0, _pose()),
            (0.4, _pose(skullbase_tilt=15)),
            (0.8, _pose(skullbase_tilt=-10)),
            (1.2, _pose(skullbase_tilt=15)),
            (1.6, _pose()),
        ),
    ),
    (
        "hands_cross",
        (
            (0.0, _pose()),
            (0.8, _pose(r_shoulder_flexion=45, r_shoulder_twisting=-45, r_elbow_flexion=80,
                        l_shoulder_flexion=45, l_shoulder_twisting=45, l_elbow_flexion=80)),
            (1.2, _pose(r_shoulder_flexion=45, r_shoulder_twisting=-45, r_elbow_flexion=80,
                        l_shoulder_flexion=45, l_shoulder_twisting=45, l_elbow_flexion=80)),
            (2.0, _pose()),
        ),
    ),
    ("away", ((0.0, _pose()), (1.2, _pose()))),
    ("rest", ((0.0, _pose()), (1.2, _pose()))),
)  # fmt: skip


@dataclass(frozen=True)
class SyntheticClip:
    """What :func:`render_synthetic_operator` wrote.

    Attributes:
        video: the MP4 [H.264].
        ground_truth: the CSV (header :data:`GROUND_TRUTH_HEADER`; person's right and left).
        fps: frame rate [Hz].
        frames: frame count.
        size: (width, height) [px].
    """

    video: Path
    ground_truth: Path
    fps: float
    frames: int
    size: tuple[int, int]


def script_poses(
    avatar: Avatar, *, fps: float, script: Sequence[tuple[str, Sequence[Keyframe]]] = DEFAULT_SCRIPT
) -> tuple[npt.NDArray[np.float64], list[str]]:
    """(n, nq) poses of a script and each frame's segment name."""
    poses, names = [], []
    for name, keys in script:
        segment = sample_keyframes(avatar, keys, fps=fps)[:-1]  # the next segment starts there
        poses.append(segment)
        names += [name] * len(segment)
    return np.concatenate(poses), names


def operator_projection(
    avatar: Avatar, data: mujoco.MjData, *, camera: str, width: int, height: int
) -> npt.NDArray[np.float64]:
    """The (3, 4) projection matrix of a MuJoCo camera in world coordinates [m -> px]."""
    model = avatar.model
    cam = model.camera(camera).id
    mujoco.mj_camlight(model, data)
    axes_mj = data.cam_xmat[cam].reshape(3, 3)  # columns: right, up, back
    axes_cv = np.column_stack([axes_mj[:, 0], -axes_mj[:, 1], -axes_mj[:, 2]])  # right, down, fwd
    intrinsics = Intrinsics.from_fovy(float(model.cam_fovy[cam]), width, height)
    return camera_from_pose(intrinsics, data.cam_xpos[cam], axes_cv)


def synthetic_camera_config(avatar: Avatar | None = None, *, camera: str = "operator") -> CameraConfig:
    """The camera set-up of the synthetic clip, as a user would measure it for ``retarget run``.

    Camera height above the head, tilt and field of view come from the MJCF camera; the distances
    from the camera to the face centre and to the hands at the script's rest pose.
    """
    from retarget.mapping import avatar_face_centre

    avatar = avatar or load_avatar()
    model = avatar.model
    poses, _ = script_poses(avatar, fps=5.0, script=DEFAULT_SCRIPT[:1])
    data = avatar.new_data(poses[0])
    mujoco.mj_camlight(model, data)
    cam = model.camera(camera).id
    position = data.cam_xpos[cam]
    view = -data.cam_xmat[cam].reshape(3, 3)[:, 2]
    face = avatar_face_centre(avatar)
    hands_y = np.mean([avatar.site_position(data, s)[1] for s in HAND_POINT_SITES.values()])
    return CameraConfig(
        above_head_m=float(position[2] - avatar.height_m),
        tilt_down_deg=float(np.degrees(np.arcsin(-view[2]))),
        fovy_deg=float(model.cam_fovy[cam]),
        distance_m=float(face[1] - position[1]),
        head_top_to_face_m=float(avatar.height_m - face[2]),
        plane_depth_m=float(hands_y - position[1]),
    )


def _centroid(mask: npt.NDArray[np.bool_]) -> tuple[tuple[float, float], int]:
    """Centroid (x, y) [px] of a mask's pixels (NaN when empty) and their count."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return (float("nan"), float("nan")), 0
    return (float(xs.mean()), float(ys.mean())), int(len(xs))


def _fmt_px(value: float) -> str:
    return "" if np.isnan(value) else f"{value:.3f}"


def _neck_angles_deg(avatar: Avatar, qpos: npt.NDArray[np.float64]) -> tuple[float, float]:
    """Head turn and nick relative to the torso [deg]: the neck's torsion and tilt summed."""
    turn = sum(qpos[avatar.joint(f"{j}_torsion").qpos_index] for j in ("vc4", "skullbase"))
    nick = sum(qpos[avatar.joint(f"{j}_tilt").qpos_index] for j in ("vc4", "skullbase"))
    return float(np.degrees(turn)), float(np.degrees(nick))


def _write_rows(path: Path, rows: list[list[object]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(GROUND_TRUTH_HEADER)
    writer.writerows(rows)
    write_text_atomic(path, buffer.getvalue())


def render_synthetic_operator(
    out_dir: str | Path,
    *,
    fps: float = 25.0,
    size: tuple[int, int] = (640, 480),
    camera: str = "operator",
    script: Sequence[tuple[str, Sequence[Keyframe]]] = DEFAULT_SCRIPT,
    avatar: Avatar | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SyntheticClip:
    """Render the synthetic operator clip and its ground truth into ``out_dir``.

    Writes ``operator.mp4`` and ``ground_truth.csv``. In segments named ``away`` the person is not
    in view (its geoms are hidden; only the background is drawn).
    """
    avatar = avatar or load_avatar()
    out = Path(out_dir)
    width, height = size
    poses, segments = script_poses(avatar, fps=fps, script=script)
    data = mujoco.MjData(avatar.model)
    hidden = mujoco.MjvOption()
    hidden.geomgroup[0] = 0  # the avatar's geoms; the backdrop is in group 1
    rows: list[list[object]] = []
    model = avatar.model
    hand_ids = {side: np.array([model.geom(f"{side}_{g}").id for g in HAND_GEOMS]) for side in ("r", "l")}
    face_ids = np.array([model.geom(g).id for g in FACE_SKIN_GEOMS])
    with AvatarRenderer(avatar.model, RenderSettings(width=width, height=height)) as renderer:
        with Mp4Writer(out / "operator.mp4", fps=fps, size=size) as writer:
            for k, (qpos, segment) in enumerate(zip(poses, segments, strict=True)):
                data.qpos[:] = qpos
                mujoco.mj_kinematics(avatar.model, data)
                present = segment != "away"
                frame = renderer.render(data, camera, option=None if present else hidden)
                writer.write(frame)
                cells: list[object] = [k, f"{k / fps:.6f}", int(present)]
                if present:
                    ids = renderer.render_geom_ids(data, camera)
                    face = _centroid(np.isin(ids, face_ids))[0]
                    (r_uv, r_area), (l_uv, l_area) = (_centroid(np.isin(ids, hand_ids[s])) for s in "rl")
                    hands_w = [avatar.site_position(data, HAND_POINT_SITES[s]) for s in ("right", "left")]
                    turn, nick = _neck_angles_deg(avatar, qpos)
                    cells += [_fmt_px(v) for v in (*face, *r_uv, *l_uv)] + [f"{turn:.4f}", f"{nick:.4f}"]
                    cells += [f"{v:.5f}" for v in np.concatenate(hands_w)] + [r_area, l_area]
                else:
                    cells += [""] * 14 + [0, 0]
                rows.append([*cells, segment])
                if progress is not None:
                    progress(k + 1, len(poses))
    _write_rows(out / "ground_truth.csv", rows)
    return SyntheticClip(
        video=out / "operator.mp4",
        ground_truth=out / "ground_truth.csv",
        fps=fps,
        frames=len(poses),
        size=size,
    )
