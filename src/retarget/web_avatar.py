"""The avatar as data for the browser client: ``/avatar.json``, generated from the compiled model.

The page at ``http://HOST:PORT/`` draws nothing by hand: it builds its scene from this document,
so any avatar :func:`retarget.avatar.load_avatar` returns renders without new JavaScript. Every
number comes from the compiled MuJoCo model (bodies, joints, geoms, materials, cameras, lights:
a ``fromto`` capsule arrives as MuJoCo resolved it, a position, a quaternion and two sizes) and
from the avatar's BAP/FAP map (:class:`retarget.fba.conversion.FbaMap`), so the page turns
decoded parameters into the joint angles ``retarget play`` and ``retarget receive`` compute.

Document (``"format": "retarget-avatar"``, ``"version": 1``; lengths [m], angles [rad],
quaternions ``wxyz`` as in MuJoCo, colours linear RGBA 0-1)::

    name, height_m, nq, qpos0 (nq), rest_qpos (nq)
    fba       {packet_format, num_baps, num_faps}: what the map's ids index
    bodies    [{name, parent, pos, quat, joints: [joint index]}]; body 0 is the world
    joints    [{name, type: hinge|slide, body, qpos, pos, axis, range}] (pos/axis in the body frame)
    geoms     [{name, body, type: plane|sphere|capsule|ellipsoid|cylinder|box|mesh|..., size (3),
               pos, quat, rgba, specular, shininess, group}] (MuJoCo's size semantics per type)
    cameras   [{name, body, pos, quat, fovy_deg}] (looking along -z of their frame, y up)
    lights    [{body, pos, dir, diffuse, ambient, directional, cutoff_deg}]
    headlight {ambient, diffuse}; clip {znear, zfar} [m]
    map       {bap_unit_rad, bap: [{joint, qpos, ids}], fap: [{joint, qpos, ids, scale}],
               head: [{joint, qpos, fap}], neck_baps: [id]}

Map semantics (those of :func:`retarget.fba.conversion.animation_to_poses`): a ``bap`` entry's
joint is the sum of its masked ids times ``bap_unit_rad``, set only when one of them is masked; a
``fap`` entry's joint is its first masked id times ``scale`` [m or rad per FAP unit] (a ``bap``
entry of another model's joint may carry ``scale`` and ``offset``: the joint is then ``offset +``
that sum ``/ scale``; the browser client of this version reads neither); a ``head``
entry sets its joint from its FAP times ``bap_unit_rad`` only in frames whose BAPs animate none of
``neck_baps``. A parameter not sent keeps its value; the shown pose is clipped to ``range``.
"""

from __future__ import annotations

import json
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import Avatar, JointSpec
from retarget.avatar.model import JOINT_KINDS
from retarget.exceptions import AvatarError
from retarget.fba.conversion import fba_map
from retarget.fba.fapu import AU_RAD
from retarget.fba.tables import NUM_BAPS, NUM_FAPS

__all__ = ["FORMAT", "FORMAT_VERSION", "avatar_scene", "avatar_scene_json"]

#: The document's ``format`` field.
FORMAT = "retarget-avatar"
#: The document's ``version`` field; the page refuses others with a clear status.
FORMAT_VERSION = 1
#: The FBA packet format the map's ids are meant for (:data:`retarget.net.codec.VERSION`).
PACKET_FORMAT = 3

_GEOM_TYPES = {
    int(value): name.removeprefix("mjGEOM_").lower()
    for name, value in mujoco.mjtGeom.__members__.items()
    if name != "mjNGEOMTYPES"
}


def _floats(values: npt.ArrayLike) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


def _name(model: mujoco.MjModel, kind: mujoco.mjtObj, index: int) -> str:
    return mujoco.mj_id2name(model, kind, index) or ""


def _is_directional(model: mujoco.MjModel, index: int) -> bool:
    if hasattr(model, "light_type"):  # MuJoCo >= 3.3: mjLIGHT_SPOT, DIRECTIONAL, POINT, IMAGE
        return int(model.light_type[index]) == int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    return bool(model.light_directional[index])  # pragma: no cover - older MuJoCo


def avatar_scene(avatar: Avatar) -> dict[str, Any]:
    """The avatar document the browser client builds its scene from (see the module docstring).

    Args:
        avatar: the loaded avatar.

    Returns:
        A JSON-serialisable dict.
    """
    model = avatar.model
    fmap = fba_map(avatar)
    obj = mujoco.mjtObj
    bodies = [
        {
            "name": _name(model, obj.mjOBJ_BODY, b),
            "parent": int(model.body_parentid[b]) if b else -1,
            "pos": _floats(model.body_pos[b]),
            "quat": _floats(model.body_quat[b]),
            "joints": list(
                range(int(model.body_jntadr[b]), int(model.body_jntadr[b] + model.body_jntnum[b]))
            ),
        }
        for b in range(model.nbody)
    ]
    lower, upper = avatar.lower_upper()  # the limits the FBA import clips to
    joints = []
    for j in range(model.njnt):
        kind = JOINT_KINDS.get(int(model.jnt_type[j]))
        if kind is None:  # a free or ball joint: the page would need quaternion qpos
            raise AvatarError(
                f"joint {_name(model, obj.mjOBJ_JOINT, j)!r} is a "
                f"{mujoco.mjtJoint(int(model.jnt_type[j])).name} joint; the browser client moves "
                "hinge and slide joints only"
            )
        qpos = int(model.jnt_qposadr[j])
        joints.append(
            {
                "name": _name(model, obj.mjOBJ_JOINT, j),
                "type": kind,
                "body": int(model.jnt_bodyid[j]),
                "qpos": qpos,
                "pos": _floats(model.jnt_pos[j]),
                "axis": _floats(model.jnt_axis[j]),
                "range": [float(lower[qpos]), float(upper[qpos])],
            }
        )
    geoms = []
    for g in range(model.ngeom):
        mat = int(model.geom_matid[g])
        geoms.append(
            {
                "name": _name(model, obj.mjOBJ_GEOM, g),
                "body": int(model.geom_bodyid[g]),
                "type": _GEOM_TYPES.get(int(model.geom_type[g]), "unknown"),
                "size": _floats(model.geom_size[g]),
                "pos": _floats(model.geom_pos[g]),
                "quat": _floats(model.geom_quat[g]),
                "rgba": _floats(model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]),
                "specular": float(model.mat_specular[mat]) if mat >= 0 else 0.5,
                "shininess": float(model.mat_shininess[mat]) if mat >= 0 else 0.5,
                "group": int(model.geom_group[g]),
            }
        )
    cameras = [
        {
            "name": _name(model, obj.mjOBJ_CAMERA, c),
            "body": int(model.cam_bodyid[c]),
            "pos": _floats(model.cam_pos[c]),
            "quat": _floats(model.cam_quat[c]),
            "fovy_deg": float(model.cam_fovy[c]),
        }
        for c in range(model.ncam)
    ]
    lights = [
        {
            "body": int(model.light_bodyid[i]),
            "pos": _floats(model.light_pos[i]),
            "dir": _floats(model.light_dir[i]),
            "diffuse": _floats(model.light_diffuse[i]),
            "ambient": _floats(model.light_ambient[i]),
            "directional": _is_directional(model, i),
            "cutoff_deg": float(model.light_cutoff[i]),
        }
        for i in range(model.nlight)
    ]
    extent = float(model.stat.extent)
    neck = sorted(
        {i for joints_ in fmap.head_joints.values() for j in joints_ for i in (j.bap, *j.bap_sum) if i}
    )
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "name": bytes(model.names).split(b"\0", 1)[0].decode() or "avatar",
        "height_m": float(avatar.height_m),
        "nq": int(model.nq),
        "qpos0": _floats(model.qpos0),
        "rest_qpos": _floats(avatar.rest_qpos),
        "fba": {"packet_format": PACKET_FORMAT, "num_baps": NUM_BAPS, "num_faps": NUM_FAPS},
        "bodies": bodies,
        "joints": joints,
        "geoms": geoms,
        "cameras": cameras,
        "lights": lights,
        "headlight": {
            "ambient": _floats(model.vis.headlight.ambient),
            "diffuse": _floats(model.vis.headlight.diffuse),
        },
        "clip": {"znear": float(model.vis.map.znear) * extent, "zfar": float(model.vis.map.zfar) * extent},
        "map": {
            "bap_unit_rad": AU_RAD,
            "bap": [_bap_entry(j) for j in fmap.bap_joints if j.bap],
            "fap": [
                {
                    "joint": fj.joint.name,
                    "qpos": fj.joint.qpos_index,
                    "ids": [int(fj.joint.fap or 0), *map(int, fj.joint.fap_fallback)],
                    "scale": float(fj.scale),
                }
                for fj in fmap.fap_joints
            ],
            "head": [
                {"joint": j.name, "qpos": j.qpos_index, "fap": int(j.fap_alt)}
                for j in avatar.joints
                if j.fap_alt
            ],
            "neck_baps": [int(i) for i in neck],
        },
    }


def _bap_entry(joint: JointSpec) -> dict[str, Any]:
    """A joint's BAP map entry; ``scale`` and ``offset`` only where they are not 1 and 0."""
    entry: dict[str, Any] = {
        "joint": joint.name,
        "qpos": joint.qpos_index,
        "ids": [int(joint.bap or 0), *map(int, joint.bap_sum)],
    }
    if joint.bap_scale != 1.0 or joint.bap_offset != 0.0:
        entry["scale"] = float(joint.bap_scale)
        entry["offset"] = float(joint.bap_offset)
    return entry


def avatar_scene_json(avatar: Avatar) -> bytes:
    """:func:`avatar_scene` as compact UTF-8 JSON (what the server sends at ``/avatar.json``)."""
    return json.dumps(avatar_scene(avatar), separators=(",", ":"), allow_nan=False).encode()
