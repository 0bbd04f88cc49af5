"""The avatar map: the shipped avatar is the first map, exactly; the TOML format and its errors."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import mujoco
import numpy as np
import pytest

from retarget import cli
from retarget.avatar import (
    BONES,
    AvatarMap,
    load_avatar,
    load_avatar_model,
    load_map,
    shipped_map,
    shipped_map_for,
)
from retarget.exceptions import ConfigError
from retarget.resources import avatar_model_dir, load_toml, tomllib

SHIPPED_XML = avatar_model_dir() / "avatar.xml"
SHIPPED_MAP = avatar_model_dir() / "maps" / "avatar.toml"


def _mjb(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def _legacy_part(name: str) -> str | None:
    """The body parts as the mixer named them before the map (joint-name prefixes)."""
    for prefixes, part in ((("r_",), "right_arm"), (("l_",), "left_arm"), (("vc4_", "skullbase_"), "head")):
        if name.startswith(prefixes):
            return part
    return "torso" if name.startswith(("vl3_", "vt6_")) else None


def test_the_shipped_map_file_is_the_shipped_map_and_repeats_avatar_toml():
    assert load_map(SHIPPED_MAP) == shipped_map()
    design = {j["name"]: j for j in load_toml(avatar_model_dir() / "avatar.toml")["joint"]}
    ids = {j.name: j for j in shipped_map().joints}
    assert set(ids) == set(design)
    for name, entry in design.items():
        assert ids[name].bap == entry.get("bap") and ids[name].fap == entry.get("fap"), name
        assert ids[name].bap_sum == tuple(entry.get("bap_sum", ())), name
    assert shipped_map_for(SHIPPED_XML) == SHIPPED_MAP


def test_an_explicit_map_describes_the_shipped_avatar_exactly():
    shipped = load_avatar()
    mapped = load_avatar_model(SHIPPED_XML, SHIPPED_MAP)
    assert mapped is not shipped and mapped.source == SHIPPED_XML.resolve()
    assert _mjb(mapped.model) == _mjb(shipped.model)  # the compiled model, byte for byte
    assert mapped.joints == shipped.joints
    assert mapped.keyframes.keys() == shipped.keyframes.keys()
    for name, qpos in shipped.keyframes.items():
        np.testing.assert_array_equal(mapped.keyframes[name], qpos)
    assert mapped.fapu == shipped.fapu and mapped.height_m == shipped.height_m
    assert mapped.size_ratio == 1.0 and dict(mapped.mirror_signs) == dict(shipped.mirror_signs)
    assert _mjb(mapped.new_spec().compile()) == _mjb(shipped.new_spec().compile())


def test_body_parts_come_from_the_map_as_the_joint_prefixes_gave_them():
    avatar = load_avatar()
    assert {j.name: j.part for j in avatar.joints} == {j.name: _legacy_part(j.name) for j in avatar.joints}
    assert {j.name: j.side for j in avatar.joints if j.side} == {
        j.name: {"r_": "right", "l_": "left"}[j.name[:2]] for j in avatar.joints if j.name[:2] in ("r_", "l_")
    }


def _outputs(folder) -> dict[str, str]:
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            if path.name == "summary.json":  # timings differ from run to run
                summary = json.loads(data)
                for key in ("stages", "source"):
                    summary.pop(key)
                summary["physics"] = {k: v for k, v in summary["physics"].items() if "ms" not in k}
                data = json.dumps(summary, sort_keys=True).encode()
            out[str(path.relative_to(folder))] = hashlib.sha256(data).hexdigest()
    return out


@pytest.mark.shared
def test_outputs_are_bit_identical_with_and_without_the_explicit_map(shared_data, tmp_path, capsys):
    explicit = ["--avatar", str(SHIPPED_XML), "--avatar-map", str(SHIPPED_MAP)]
    clip = str(shared_data / "video" / "SOUP.mp4")
    for name, extra in (("plain", []), ("explicit", explicit)):
        assert cli.main(["run", clip, "--out", str(tmp_path / name / "run"), *extra]) == 0
        out = str(tmp_path / name / "greeting.mp4")
        assert cli.main(["gesture", "greeting", "--out", out, *extra]) == 0
    capsys.readouterr()
    plain, mapped = _outputs(tmp_path / "plain"), _outputs(tmp_path / "explicit")
    assert len(plain) == 9 and plain == mapped


def test_maps_round_trip_through_toml():
    paths = sorted((avatar_model_dir() / "maps").glob("*.toml"))
    assert {p.name for p in paths} >= {"avatar.toml", "humanoid.toml", "humanoid_CMU_V2020.toml"}
    for path in paths:
        amap = load_map(path)
        assert AvatarMap.from_dict(tomllib.loads(amap.to_toml()), where="round trip") == amap, path.name


def _shipped_dict() -> dict:
    return tomllib.loads(SHIPPED_MAP.read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda d: d["model"].update(colour="red"),
            r"unknown key\(s\) \['colour'\] in .* \[model\]; valid keys",
        ),
        (lambda d: d["arm"].pop("left"), r"has no \[arm.left\]"),
        (lambda d: d["bones"].update(LeftWing="l_upperarm"), r"unknown bone\(s\) \['LeftWing'\]"),
        (lambda d: d["model"].update(up="+w"), r"up = '\+w' is not an axis; axes: \['\+x'"),
        (lambda d: d["model"].update(forward="+z"), r"up \(\+z\) and forward \(\+z\) must be different axes"),
        (lambda d: d["head"].update(fap_only=True), r"a FAP-only head .* takes no turn, nick or roll joints"),
        (lambda d: d["head"].pop("nick"), r"needs the joints that take the head turn and nick"),
        (lambda d: d["joint"][0].update(bap=400), r"joint 'vl3_tilt': bap ids must be 1-296; got \[400\]"),
        (lambda d: d["arm"]["right"].update(hand_body="r_hand"), r"exactly one of hand_site and hand_body"),
        (lambda d: d["arm"]["right"].update(joints=[]), r"needs the joints the IK may move"),
        (
            lambda d: d["pose"].update(ready={"r_elbow_flexion": "bent"}),
            r"must be a finite number; got 'bent'",
        ),
    ],
)
def test_malformed_maps_say_what_is_wrong(edit, message):
    data = _shipped_dict()
    data.setdefault("pose", {})
    edit(data)
    with pytest.raises(ConfigError, match=message):
        AvatarMap.from_dict(data, where="map.toml")


def test_bones_are_unity_humanbodybones_in_parent_order():
    assert BONES[0] == "Hips" and BONES.index("LeftUpperArm") < BONES.index("LeftLowerArm") < BONES.index(
        "LeftHand"
    )
    assert set(shipped_map().bones) <= set(BONES)
    with pytest.raises(ConfigError, match="unknown side 'middle'"):
        shipped_map().arm("middle")
    with pytest.raises(dataclasses.FrozenInstanceError):  # a map is a value: shared, never edited
        shipped_map().name = "x"  # type: ignore[misc]
