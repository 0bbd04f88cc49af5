"""Joint-name conventions of common BVH skeletons, as humanoid bones (Unity's HumanBodyBones names).

A skeleton given with ``--bvh-skeleton`` is matched against each convention (names compared without
case, after dropping a namespace such as Mixamo's ``mixamorig:``); the convention that finds the
most bones, the arms and the hips among them, wins. A user map (``--bvh-skeleton-map MAP.toml``)
names the joints itself::

    [bones]
    Hips = "pelvis"
    LeftUpperArm = "upperarm_l"
    ...
    [skeleton]
    reference = "zero"   # or "first-frame": the pose the skeleton's rest directions come from

Bones the avatar has and the skeleton lacks are left out; joints of the skeleton that are no bone
(fingers, twist joints, a second neck) keep their reference rotation relative to their parent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from retarget.avatar.avatar_map import BONES
from retarget.exceptions import ConfigError

#: The bones a skeleton needs: the hips and both arms.
REQUIRED_BONES = (
    "Hips",
    "LeftUpperArm",
    "LeftLowerArm",
    "LeftHand",
    "RightUpperArm",
    "RightLowerArm",
    "RightHand",
)


def _sided(
    common: Mapping[str, Sequence[str]], sided: Mapping[str, Sequence[str]]
) -> dict[str, tuple[str, ...]]:
    """A convention from its unsided bones and its left-side names (``{side}``: ``Left``/``Right`` ...)."""
    out = {bone: tuple(names) for bone, names in common.items()}
    for bone, names in sided.items():
        for side in ("Left", "Right"):
            out[f"{side}{bone}"] = tuple(
                n.format(Side=side, side=side.lower(), S=side[0], s=side[0].lower()) for n in names
            )
    return out


#: Convention name -> bone -> candidate joint names (compared without case and namespace).
CONVENTIONS: dict[str, dict[str, tuple[str, ...]]] = {
    "Mixamo": _sided(
        {"Hips": ["Hips"], "Spine": ["Spine"], "Chest": ["Spine1"], "UpperChest": ["Spine2"],
         "Neck": ["Neck"], "Head": ["Head"]},
        {"Eye": ["{Side}Eye"], "Shoulder": ["{Side}Shoulder"], "UpperArm": ["{Side}Arm"],
         "LowerArm": ["{Side}ForeArm"], "Hand": ["{Side}Hand"], "UpperLeg": ["{Side}UpLeg"],
         "LowerLeg": ["{Side}Leg"], "Foot": ["{Side}Foot"], "Toes": ["{Side}ToeBase"]},
    ),
    "CMU": _sided(
        {"Hips": ["Hips"], "Spine": ["LowerBack"], "Chest": ["Spine"], "UpperChest": ["Spine1"],
         "Neck": ["Neck"], "Head": ["Head"]},
        {"Shoulder": ["{Side}Shoulder"], "UpperArm": ["{Side}Arm"], "LowerArm": ["{Side}ForeArm"],
         "Hand": ["{Side}Hand"], "UpperLeg": ["{Side}UpLeg"], "LowerLeg": ["{Side}Leg"],
         "Foot": ["{Side}Foot"], "Toes": ["{Side}ToeBase"]},
    ),
    "Biovision": _sided(
        {"Hips": ["Hips"], "Spine": ["Chest"], "Chest": ["Chest2"], "UpperChest": ["Chest3"],
         "Neck": ["Neck"], "Head": ["Head"]},
        {"Shoulder": ["{Side}Collar"], "UpperArm": ["{Side}Shoulder", "{Side}UpArm"],
         "LowerArm": ["{Side}Elbow", "{Side}LowArm"], "Hand": ["{Side}Wrist", "{Side}Hand"],
         "UpperLeg": ["{Side}Hip", "{Side}UpLeg"], "LowerLeg": ["{Side}Knee", "{Side}LowLeg"],
         "Foot": ["{Side}Ankle", "{Side}Foot"], "Toes": ["{Side}Toe"]},
    ),
    "Bandai Namco": _sided(
        {"Hips": ["Hips"], "Spine": ["Spine"], "Chest": ["Chest"], "Neck": ["Neck"], "Head": ["Head"]},
        {"Shoulder": ["Shoulder_{S}"], "UpperArm": ["UpperArm_{S}"], "LowerArm": ["LowerArm_{S}"],
         "Hand": ["Hand_{S}"], "UpperLeg": ["UpperLeg_{S}"], "LowerLeg": ["LowerLeg_{S}"],
         "Foot": ["Foot_{S}"], "Toes": ["Toes_{S}"]},
    ),
    # Second Life's BVH names (hip, abdomen, lShldr ...; DAZ/Poser use them too) and its mesh names.
    "Second Life": _sided(
        {"Hips": ["hip", "mPelvis"], "Spine": ["abdomen", "mTorso"], "Chest": ["chest", "mChest"],
         "Neck": ["neck", "mNeck"], "Head": ["head", "mHead"]},
        {"Eye": ["{side}Eye", "mEye{Side}"], "Shoulder": ["{s}Collar", "mCollar{Side}"],
         "UpperArm": ["{s}Shldr", "mShoulder{Side}"], "LowerArm": ["{s}ForeArm", "mElbow{Side}"],
         "Hand": ["{s}Hand", "mWrist{Side}"], "UpperLeg": ["{s}Thigh", "mHip{Side}"],
         "LowerLeg": ["{s}Shin", "mKnee{Side}"], "Foot": ["{s}Foot", "mAnkle{Side}"],
         "Toes": ["{s}Toe", "mToe{Side}"]},
    ),
}  # fmt: skip


def bare(name: str) -> str:
    """A joint name without its namespace (``mixamorig:LeftArm`` -> ``leftarm``), lower case."""
    return name.rsplit(":", 1)[-1].lower()


def match_convention(names: Sequence[str], convention: Mapping[str, Sequence[str]]) -> dict[str, str]:
    """Bone -> joint name of ``names`` for one convention (the bones it finds)."""
    by_bare: dict[str, str] = {}
    for name in names:
        by_bare.setdefault(bare(name), name)
    out = {}
    for bone, candidates in convention.items():
        for candidate in candidates:
            if candidate.lower() in by_bare:
                out[bone] = by_bare[candidate.lower()]
                break
    return out


def recognise(names: Sequence[str]) -> tuple[str, dict[str, str]]:
    """The convention that names these joints, and its bone -> joint map.

    Raises:
        ConfigError: no convention finds the hips and both arms; the message lists the conventions.
    """
    best: tuple[int, str, dict[str, str]] | None = None
    for convention, table in CONVENTIONS.items():
        found = match_convention(names, table)
        if all(bone in found for bone in REQUIRED_BONES) and (best is None or len(found) > best[0]):
            best = (len(found), convention, found)
    if best is None:
        raise ConfigError(
            f"the BVH skeleton's joint names are not recognised as {list(CONVENTIONS)} (the hips and both "
            f"arms: {list(REQUIRED_BONES)}); joints: {list(names)[:60]}; give a name map with "
            '--bvh-skeleton-map MAP.toml ([bones] LeftUpperArm = "..." ...)'
        )
    return best[1], best[2]


def read_name_map(path: str | Path, names: Sequence[str]) -> tuple[dict[str, str], str | None]:
    """A user's bone -> joint map (and its ``[skeleton] reference``), checked against ``names``.

    Raises:
        ConfigError: the file is malformed, names an unknown bone, or a joint the skeleton lacks.
    """
    from retarget.resources import load_toml

    path = Path(path)
    data = load_toml(path)
    unknown = sorted(set(data) - {"bones", "skeleton"})
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {unknown}; tables: ['bones', 'skeleton']")
    bones = data.get("bones", {})
    if not isinstance(bones, Mapping) or not all(isinstance(v, str) for v in bones.values()):
        raise ConfigError(f"{path}: [bones] must map bone names to joint names")
    bad = sorted(set(bones) - set(BONES))
    if bad:
        raise ConfigError(f"{path}: unknown bone(s) {bad}; bones: {list(BONES)}")
    missing = sorted(v for v in bones.values() if v not in names)
    if missing:
        raise ConfigError(
            f"{path}: joint(s) {missing} are not in the BVH skeleton; joints: {list(names)[:60]}"
        )
    lacking = [bone for bone in REQUIRED_BONES if bone not in bones]
    if lacking:
        raise ConfigError(f"{path}: [bones] lacks {lacking}; a skeleton needs {list(REQUIRED_BONES)}")
    skeleton = data.get("skeleton", {})
    if not isinstance(skeleton, Mapping) or sorted(set(skeleton) - {"reference"}):
        raise ConfigError(f'{path}: [skeleton] takes reference = "zero" or "first-frame" only')
    reference = skeleton.get("reference")
    if reference not in (None, "zero", "first-frame"):
        raise ConfigError(f'{path}: [skeleton] reference must be "zero" or "first-frame"; got {reference!r}')
    return dict(bones), reference
