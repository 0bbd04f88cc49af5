"""Import a BVH file with Blender's own importer and dump the armature it makes as JSON.

Run inside Blender (``tests/test_bvh.py`` does, when ``blender`` is on PATH):

    blender -b --factory-startup --python-exit-code 1 --python scripts/check_bvh_blender.py -- \\
        motion.bvh out.json [--scale 0.01] [--frames 0 3 7]

The JSON holds Blender's version, the scene's frame rate after the import, every bone's name and
parent, and for each requested BVH frame (0-based) the world positions of every pose bone's head
and tail, evaluated with ``scene.frame_set``. The importer puts BVH frame ``i`` on Blender frame
``1 + i``.

The import uses the importer's defaults for the axes (``axis_forward="-Z"``, ``axis_up="Y"``): they
map BVH (X, Y, Z) to Blender (X, -Z, Y), so a BVH written by ``retarget.export.write_bvh`` (X left,
Y up, Z forward) lands in Blender's world with the avatar facing -Y, i.e. in MuJoCo's world frame.
``--scale`` is the importer's ``global_scale`` (0.01 turns a centimetre file into metres).

Debian's Blender 3.4 opens the file with mode ``"rU"``, which its Python 3.11 rejects; while the
importer runs, ``builtins.open`` is wrapped to drop the ``U``.
"""

from __future__ import annotations

import argparse
import builtins
import json
import sys

import bpy  # only inside Blender


def _parse_args() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="check_bvh_blender.py", description=__doc__.splitlines()[0])
    parser.add_argument("bvh", help="the .bvh file to import")
    parser.add_argument("json_out", help="where to write the JSON dump")
    parser.add_argument("--scale", type=float, default=0.01, help="the importer's global_scale")
    parser.add_argument("--frames", type=int, nargs="*", default=[0], help="BVH frames to dump (0-based)")
    return parser.parse_args(argv)


def _import_bvh(path: str, scale: float) -> None:
    real_open = builtins.open

    def open_without_u(file, mode="r", *args, **kwargs):
        if isinstance(mode, str) and "U" in mode:
            mode = mode.replace("U", "") or "r"
        return real_open(file, mode, *args, **kwargs)

    builtins.open = open_without_u
    try:
        result = bpy.ops.import_anim.bvh(
            filepath=path,
            target="ARMATURE",
            global_scale=scale,
            rotate_mode="NATIVE",
            axis_forward="-Z",
            axis_up="Y",
            frame_start=1,
            use_fps_scale=False,
            update_scene_fps=True,
            update_scene_duration=True,
        )
    finally:
        builtins.open = real_open
    if result != {"FINISHED"}:
        raise RuntimeError(f"Blender's BVH importer returned {result} for {path}")


def main() -> None:
    args = _parse_args()
    for obj in list(bpy.data.objects):  # --factory-startup's cube, camera and light
        bpy.data.objects.remove(obj, do_unlink=True)
    _import_bvh(args.bvh, args.scale)
    armatures = [obj for obj in bpy.context.scene.objects if obj.type == "ARMATURE"]
    if len(armatures) != 1:
        raise RuntimeError(f"expected one armature after the import, found {len(armatures)}")
    arm = armatures[0]
    scene = bpy.context.scene
    bones = [{"name": b.name, "parent": b.parent.name if b.parent else None} for b in arm.data.bones]
    frames = []
    for frame in args.frames:
        scene.frame_set(1 + frame)
        world = arm.matrix_world
        frames.append(
            {
                "frame": frame,
                "heads": {pb.name: list(world @ pb.head) for pb in arm.pose.bones},
                "tails": {pb.name: list(world @ pb.tail) for pb in arm.pose.bones},
            }
        )
    dump = {
        "blender_version": bpy.app.version_string,
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_end": scene.frame_end,
        "bones": bones,
        "frames": frames,
    }
    with open(args.json_out, "w", encoding="utf-8") as f:
        json.dump(dump, f, indent=1)


main()
