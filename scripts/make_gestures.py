"""Regenerate the gestures shipped in src/retarget/gestures/ from the keyframes below.

Each gesture is designed on our avatar: keyframes [deg] for a few joints at times [s], eased with a
smooth (cosine) interpolation, starting and ending at the rest pose, written as a standard BAP 3.2
file at 25 fps (and a FAP 2.1 file for the face where the gesture has one).

    .venv/bin/python scripts/make_gestures.py
"""

from __future__ import annotations

from pathlib import Path

from retarget.avatar import load_avatar
from retarget.fba import write_bap, write_fap
from retarget.fba.conversion import poses_to_animations
from retarget.keyframes import sample_keyframes

FPS = 25.0
OUT = Path(__file__).resolve().parents[1] / "src" / "retarget" / "gestures"

# (time [s], {joint: angle [deg] or FAP-joint displacement [FAPU]}) ; unnamed joints stay at rest.
GREETING = [
    (0.0, {}),
    (0.6, {"r_shoulder_flexion": 35, "r_shoulder_abduct": -70, "r_elbow_flexion": 110,
           "r_shoulder_twisting": 30, "r_wrist_pivot": 0, "skullbase_tilt": 6,
           "raise_l_cornerlip": 180, "raise_r_cornerlip": 180}),
    (0.9, {"r_shoulder_flexion": 35, "r_shoulder_abduct": -75, "r_elbow_flexion": 95,
           "r_shoulder_twisting": 45, "skullbase_tilt": -4, "raise_l_cornerlip": 220,
           "raise_r_cornerlip": 220}),
    (1.2, {"r_shoulder_flexion": 35, "r_shoulder_abduct": -70, "r_elbow_flexion": 115,
           "r_shoulder_twisting": 15, "skullbase_tilt": 4, "raise_l_cornerlip": 220,
           "raise_r_cornerlip": 220}),
    (1.5, {"r_shoulder_flexion": 35, "r_shoulder_abduct": -75, "r_elbow_flexion": 95,
           "r_shoulder_twisting": 45, "raise_l_cornerlip": 220, "raise_r_cornerlip": 220}),
    (1.8, {"r_shoulder_flexion": 35, "r_shoulder_abduct": -70, "r_elbow_flexion": 115,
           "r_shoulder_twisting": 15, "raise_l_cornerlip": 200, "raise_r_cornerlip": 200}),
    (2.6, {}),
]  # fmt: skip


_SMILE = {
    "raise_l_cornerlip": 200,
    "raise_r_cornerlip": 200,
    "stretch_l_cornerlip": 80,
    "stretch_r_cornerlip": 80,
}
LEAVE_TAKING = [
    (0.0, {}),
    (0.5, {"skullbase_tilt": 12, "vt6_tilt": 6, **_SMILE}),
    (
        0.9,
        {
            "skullbase_tilt": 2,
            "r_shoulder_flexion": 40,
            "r_shoulder_abduct": -40,
            "r_elbow_flexion": 100,
            "r_shoulder_twisting": 20,
            **_SMILE,
        },
    ),
    (
        1.2,
        {
            "r_shoulder_flexion": 40,
            "r_shoulder_abduct": -45,
            "r_elbow_flexion": 85,
            "r_shoulder_twisting": 45,
            "r_wrist_flexion": -15,
            **_SMILE,
        },
    ),
    (
        1.5,
        {
            "r_shoulder_flexion": 40,
            "r_shoulder_abduct": -40,
            "r_elbow_flexion": 100,
            "r_shoulder_twisting": 15,
            "r_wrist_flexion": 15,
            **_SMILE,
        },
    ),
    (
        1.8,
        {
            "r_shoulder_flexion": 40,
            "r_shoulder_abduct": -45,
            "r_elbow_flexion": 85,
            "r_shoulder_twisting": 45,
            "r_wrist_flexion": -15,
            **_SMILE,
        },
    ),
    (2.6, {}),
]
POINT_LEFT = [
    (0.0, {}),
    (
        0.7,
        {
            "l_shoulder_flexion": 75,
            "l_shoulder_abduct": 40,
            "l_elbow_flexion": 8,
            "l_wrist_pivot": 10,
            "skullbase_torsion": 15,
        },
    ),
    (
        1.6,
        {
            "l_shoulder_flexion": 75,
            "l_shoulder_abduct": 40,
            "l_elbow_flexion": 8,
            "l_wrist_pivot": 10,
            "skullbase_torsion": 15,
        },
    ),
    (2.4, {}),
]
POINT_RIGHT = [
    (
        t,
        {
            k.replace("l_", "r_", 1) if k.startswith("l_") else k: (
                -v if k in ("l_shoulder_abduct", "skullbase_torsion") else v
            )
            for k, v in pose.items()
        },
    )
    for t, pose in POINT_LEFT
]
NOD_YES = (
    [(0.0, {})]
    + [
        (0.25 + 0.5 * k, {"skullbase_tilt": 16 if k % 2 == 0 else -4, "vc4_tilt": 4 if k % 2 == 0 else 0})
        for k in range(5)
    ]
    + [(2.8, {})]
)
SHAKE_NO = (
    [(0.0, {})]
    + [
        (0.25 + 0.45 * k, {"skullbase_torsion": 22 if k % 2 == 0 else -22, "skullbase_tilt": 3})
        for k in range(5)
    ]
    + [(2.7, {})]
)

GESTURES = {
    "greeting": GREETING,
    "leave_taking": LEAVE_TAKING,
    "point_left": POINT_LEFT,
    "point_right": POINT_RIGHT,
    "nod_yes": NOD_YES,
    "shake_no": SHAKE_NO,
}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """Write every gesture (into ``--out``, default the package's gestures folder)."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    out = parser.parse_args(argv).out
    avatar = load_avatar()
    out.mkdir(parents=True, exist_ok=True)
    for name, keys in GESTURES.items():
        poses = sample_keyframes(avatar, keys, fps=FPS)
        bap, fap = poses_to_animations(avatar, poses, fps=FPS, name=name)
        print(write_bap(bap, out / f"{name}.bap", version="3.2"))
        if any(avatar.joint(j).fap is not None for _, pose in keys for j in pose):
            print(write_fap(fap, out / f"{name}.fap"))


if __name__ == "__main__":
    main()
