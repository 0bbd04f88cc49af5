"""Benchmark: IK ms per frame over a 10 s, 25 fps two-hand trajectory, and render ms per frame.

Runs on one core (the process is pinned to CPU 0) and prints a table. Baselines in the same run:
IK on the full 47-DOF avatar (every joint free, the same mink tasks and limits) against the
project's arms-only IK model, and MuJoCo's default render quality (shadows, 4x MSAA) against the
project's CPU settings.

    .venv/bin/python scripts/bench_ik.py
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {0})

import time  # noqa: E402

import mink  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from retarget.avatar import HAND_POINT_SITES, load_avatar  # noqa: E402
from retarget.ik import HandIK  # noqa: E402
from retarget.ik.model import ARM_GEOMS, BODY_GEOMS  # noqa: E402
from retarget.render import AvatarRenderer, RenderSettings  # noqa: E402

FPS = 25
SECONDS = 10


def trajectory(ik: HandIK) -> dict[str, np.ndarray]:
    """Both hands moving in front of the body: waving, reaching, crossing the midline."""
    t = np.arange(FPS * SECONDS) / FPS
    out = {}
    for side, sign in (("right", -1.0), ("left", 1.0)):
        s = ik.shoulder_position(side)
        out[side] = np.stack(
            [
                s[0] - sign * (0.12 + 0.12 * np.sin(1.1 * t + sign)),
                s[1] - 0.32 - 0.08 * np.cos(0.7 * t),
                s[2] - 0.3 + 0.28 * np.sin(0.9 * t + 0.5 * sign),
            ],
            axis=1,
        )
    return out


def time_ik(solve, targets: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame time [ms] and worst hand error [mm] of ``solve(targets) -> error [m]``."""
    times, errors = [], []
    for k in range(len(targets["right"])):
        t0 = time.perf_counter()
        error = solve({side: targets[side][k] for side in targets})
        times.append(time.perf_counter() - t0)
        errors.append(error)
    return np.array(times) * 1e3, np.array(errors) * 1e3


def ours(ik: HandIK):
    """The project's solver as a ``solve(targets) -> error [m]`` function."""
    return lambda targets: max(h.error_m for h in ik.solve(targets).hands.values())


class FullModelIK:
    """The baseline: the same mink problem on the full avatar (spine, neck and face free)."""

    def __init__(self, avatar, reference: HandIK) -> None:
        model = avatar.model
        self.configuration = mink.Configuration(model, avatar.keyframe("ready"))
        self.tasks = [
            mink.FrameTask(
                frame_name=HAND_POINT_SITES[s],
                frame_type="site",
                position_cost=1.0,
                orientation_cost=0.0,
                lm_damping=1e-6,
            )
            for s in ("right", "left")
        ]
        posture = mink.PostureTask(model=model, cost=reference.settings.posture_cost)
        posture.set_target(avatar.keyframe("ready"))
        arm = [f"{p}_{g}" for p in "rl" for g in ARM_GEOMS]  # the same pairs as HandIK
        body = list(BODY_GEOMS)
        self.limits = [
            mink.ConfigurationLimit(model=model),
            mink.VelocityLimit(
                model=model, velocities={model.joint(i).name: 12.0 for i in range(model.njnt)}
            ),
            mink.CollisionAvoidanceLimit(
                model=model,
                geom_pairs=[(arm, body)],
                minimum_distance_from_collisions=0.01,
                collision_detection_distance=0.06,
            ),
        ]
        self.all_tasks = [*self.tasks, posture]
        self.settings = reference.settings

    def solve(self, targets) -> float:
        """One frame; returns the worst hand error [m]."""
        for task, side in zip(self.tasks, ("right", "left"), strict=True):
            task.set_target(mink.SE3.from_translation(targets[side]))
        for _ in range(self.settings.max_iterations):
            v = mink.solve_ik(
                configuration=self.configuration,
                tasks=self.all_tasks,
                dt=self.settings.frame_dt_s,
                solver="daqp",
                damping=self.settings.damping,
                limits=self.limits,
            )
            self.configuration.integrate_inplace(v, self.settings.frame_dt_s)
        data = self.configuration.data
        model = self.configuration.model
        return max(
            float(np.linalg.norm(data.site_xpos[model.site(HAND_POINT_SITES[s]).id] - targets[s]))
            for s in ("right", "left")
        )


def time_render(avatar, *, default_quality: bool, n: int = 100) -> np.ndarray:
    model = avatar.model
    if default_quality:
        model = mujoco.MjModel.from_xml_string(
            avatar_model_xml()
            .read_text()
            .replace('shadowsize="0" offsamples="0"', 'shadowsize="4096" offsamples="4"')
        )
    data = mujoco.MjData(model)
    data.qpos[:] = avatar.keyframe("ready")
    mujoco.mj_kinematics(model, data)
    settings = RenderSettings(640, 480, shadows=default_quality, reflections=default_quality)
    times = []
    with AvatarRenderer(model, settings) as renderer:
        renderer.render(data, "front")
        for _ in range(n):
            t0 = time.perf_counter()
            renderer.render(data, "front")
            times.append(time.perf_counter() - t0)
    return np.array(times) * 1e3


def avatar_model_xml():
    from retarget.resources import avatar_model_dir

    return avatar_model_dir() / "avatar.xml"


def main() -> None:
    avatar = load_avatar()
    ik = HandIK(avatar)
    targets = trajectory(ik)
    time_ik(ours(ik), targets)  # warm-up (imports, caches)
    ik.reset()
    mine, mine_err = time_ik(ours(ik), targets)
    base, base_err = time_ik(FullModelIK(avatar, ik).solve, targets)
    render = time_render(avatar, default_quality=False)
    render_default = time_render(avatar, default_quality=True, n=30)
    rows = [
        (
            "IK, arms-only model (ours)",
            mine,
            f"{np.median(mine_err):.2f} / {np.percentile(mine_err, 90):.2f}",
        ),
        (
            "IK, full 47-DOF model (baseline)",
            base,
            f"{np.median(base_err):.2f} / {np.percentile(base_err, 90):.2f}",
        ),
        ("render 640x480, CPU settings (ours)", render, ""),
        ("render 640x480, shadows+4xMSAA (baseline)", render_default, ""),
    ]
    print(
        f"{SECONDS} s at {FPS} fps = {FPS * SECONDS} frames, two hands, one core, {time.strftime('%Y-%m-%d')}"
    )
    print(f"{'stage':44s} {'median ms':>10s} {'p90 ms':>8s}  {'hand error mm (median / p90)'}")
    for name, t, extra in rows:
        print(f"{name:44s} {np.median(t):10.3f} {np.percentile(t, 90):8.3f}  {extra}")
    print(f"IK speed-up over the full model: {np.median(base) / np.median(mine):.2f}x (median)")
    print(f"render speed-up over default quality: {np.median(render_default) / np.median(render):.2f}x")
    print("targets: IK <= 0.5 ms/frame, render <= 20 ms/frame")


if __name__ == "__main__":
    main()
