"""A map proposed for an unknown model from its joint and body names: ``retarget avatar check``.

The model is compiled as it is; its up and forward axes are read off its geometry (the head above
the hips, the left shoulder left of the right one). Body names are split into words and matched
against the words of each part (left/right: ``l``/``r``/``left``/``right`` as a prefix, a suffix or
a word; shoulder/humerus/upper arm, elbow/radius/forearm, wrist/hand, clavicle/collar, neck, head,
pelvis/hips, thigh, shin, foot). Per side the arm chain is every hinge from the upper-arm body down
to the hand body; the hand is a site on the hand body when it has one, else the body itself. Head
and neck hinges are sorted by their axes into turn (up), nick (left-right) and roll (forward). What
the proposal could not find is listed; the map is then loaded, and a failure says why (a name the
heuristics got wrong, an arm without enough freedom, an ambiguous mirror).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.atomic import write_text_atomic
from retarget.avatar.avatar_map import AXES, SIDES, ArmMap, AvatarMap, HeadMap
from retarget.avatar.kinematics import ancestors, subtree_bodies
from retarget.avatar.loading import HEAD_AXES, HEAD_AXIS_COS, _one_line, load_avatar_model, world_rotation
from retarget.exceptions import AvatarError, RetargetError

#: Words of each part, matched against the words of body names.
PART_WORDS = {
    "clavicle": ("clavicle", "collar", "sternoclavicular", "scapula"),
    "upper_arm": ("humerus", "upperarm", "shoulder", "shldr", "uparm", "arm"),
    "lower_arm": ("radius", "ulna", "forearm", "lowerarm", "elbow", "lowarm"),
    "hand": ("hand", "wrist", "palm"),
    "head": ("head", "skull", "cranium"),
    "neck": ("neck",),
    "upper_leg": ("femur", "thigh", "upleg", "upperleg"),
    "lower_leg": ("tibia", "shin", "knee", "lowerleg", "leg"),
    "foot": ("foot", "ankle"),
}
#: Words that name a side.
SIDE_WORDS = {"left": ("l", "left", "lft"), "right": ("r", "right", "rgt")}
_PARTS_FOR_SIDE_PREFIX = tuple(w for words in PART_WORDS.values() for w in words)


def name_words(name: str) -> list[str]:
    """Lower-case words of a name, split at non-letters and case changes.

    ``LeftForeArm`` -> left, fore, arm.
    """
    name = name.rsplit(":", 1)[-1]
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    words = [w.lower() for w in re.split(r"[^A-Za-z]+", spaced) if w]
    out = []
    for word in words:  # a glued side letter: lhumerus -> l, humerus
        if len(word) > 1 and word[0] in "lr" and word[1:] in _PARTS_FOR_SIDE_PREFIX:
            out += [word[0], word[1:]]
        else:
            out.append(word)
    # joined compounds: "upperarm" stays one word, "upper arm" becomes "upperarm" too
    joined: list[str] = []
    for word in out:
        if joined and joined[-1] in ("upper", "lower", "fore", "up", "low") and word in ("arm", "leg"):
            joined[-1] = joined[-1] + word
        else:
            joined.append(word)
    return joined


def side_of(name: str) -> str | None:
    """``"left"``, ``"right"`` or ``None`` from a name's words."""
    words = name_words(name)
    found = {side for side, marks in SIDE_WORDS.items() if any(w in marks for w in words)}
    return found.pop() if len(found) == 1 else None


def part_of(name: str) -> str | None:
    """The part a body name names (a key of :data:`PART_WORDS`), the most specific match."""
    words = name_words(name)
    for part in (
        "clavicle",
        "lower_arm",
        "hand",
        "upper_arm",
        "head",
        "neck",
        "upper_leg",
        "lower_leg",
        "foot",
    ):
        if any(w in PART_WORDS[part] for w in words):
            if part == "upper_arm" and "fore" in words:
                return "lower_arm"
            return part
    return None


@dataclass
class Proposal:
    """A proposed map and what was found and not.

    Attributes:
        model_path: the MJCF.
        map: the proposed map (``None`` when too little was found to make one).
        found: one line per part found.
        missing: one line per part not found.
        problem: why the proposed map does not load, or ``None`` when it does.
    """

    model_path: Path
    map: AvatarMap | None
    found: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    problem: str | None = None

    def write(self, path: str | Path) -> Path:
        """Write the proposed map (with what is missing as comments) to ``path``."""
        header = [f"Avatar map proposed by `retarget avatar check` for {self.model_path.name}."]
        header += [f"not found: {line}" for line in self.missing]
        if self.problem:
            header.append(f"check failed: {self.problem}")
        header.append("Check every name below; see retarget.avatar.avatar_map for the format.")
        if self.map is None:
            text = "\n".join(f"# {line}" for line in header) + "\n"
        else:
            text = self.map.to_toml(header="\n".join(header))
        return write_text_atomic(Path(path), text)


def _axis_name(v: npt.NDArray[np.float64]) -> str:
    k = int(np.argmax(np.abs(v)))
    return ("+" if v[k] > 0 else "-") + "xyz"[k]


def propose_map(model_path: str | Path) -> Proposal:
    """Propose a map for ``model_path`` (see the module docstring).

    Raises:
        AvatarError: the model does not compile.
    """
    path = Path(model_path)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, OSError) as err:
        raise AvatarError(f"cannot compile the avatar model {path}: {_one_line(err)}") from err
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    proposal = Proposal(path, None)
    bodies: dict[tuple[str | None, str], list[int]] = {}
    for b in range(1, model.nbody):
        part = part_of(model.body(b).name)
        if part is not None:
            bodies.setdefault((side_of(model.body(b).name), part), []).append(b)

    def first(side: str | None, part: str) -> int | None:
        """The body nearest the root named like ``part`` (the deepest for a hand: wrist, then hand)."""
        found = bodies.get((side, part), [])
        if not found:
            return None
        return found[-1] if part == "hand" else found[0]

    arms: dict[str, ArmMap] = {}
    landmarks: dict[str, dict[str, int]] = {}
    for side in SIDES:
        upper, lower, hand = (first(side, p) for p in ("upper_arm", "lower_arm", "hand"))
        if hand is None and lower is not None:  # a forearm ending in the hand
            hand = lower
        if upper is None or hand is None:
            proposal.missing.append(
                f"the {side} arm (bodies named like {side} upper arm/humerus/shoulder and hand/wrist)"
            )
            continue
        below_upper = set(subtree_bodies(model, upper))
        chain = [b for b in reversed(ancestors(model, hand)) if b in below_upper]
        joints = [
            model.joint(j).name
            for b in chain
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        ]
        sites = [s for s in range(model.nsite) if int(model.site_bodyid[s]) == hand and model.site(s).name]
        arm_kw: dict = (
            {"hand_site": model.site(sites[0]).name} if sites else {"hand_body": model.body(hand).name}
        )
        arms[side] = ArmMap(
            joints=tuple(joints) or ("?",),
            shoulder=model.body(upper).name,
            elbow=model.body(lower).name if lower is not None else None,
            wrist=model.body(hand).name,
            **arm_kw,
        )
        landmarks[side] = {"upper": upper, "hand": hand}
        found_hand = arm_kw.get("hand_site") or f"body {arm_kw['hand_body']}"
        proposal.found.append(
            f"{side} arm: {model.body(upper).name} .. {model.body(hand).name}, joints {joints}, "
            f"hand {found_hand}"
        )
        if lower is None:
            proposal.missing.append(f"the {side} elbow body (forearm/radius/elbow)")
    head = first(None, "head")
    if head is None:
        proposal.missing.append("the head (a body named head/skull)")
    root = next(
        (
            b
            for b in range(1, model.nbody)
            if int(model.body_parentid[b]) == 0 and model.body_geomnum[b] + len(subtree_bodies(model, b)) > 1
        ),
        1,
    )
    up = forward = None
    if head is not None and len(landmarks) == 2:
        up_vec = data.xpos[head] - data.xpos[root]
        left_vec = data.xpos[landmarks["left"]["upper"]] - data.xpos[landmarks["right"]["upper"]]
        up = _axis_name(up_vec)
        forward_vec = np.cross(left_vec, np.eye(3)["xyz".index(up[1])] * (1 if up[0] == "+" else -1))
        forward = _axis_name(forward_vec)
        proposal.found.append(
            f"axes: up {up}, forward {forward} (from the head above the root, left shoulder left)"
        )
    if len(arms) < 2 or head is None:
        proposal.missing.append("too little to make a map: it needs both arms and the head")
        return proposal
    assert up is not None and forward is not None
    if up[1] == forward[1] or up not in AXES:
        proposal.missing.append(
            "the up and forward axes (the head is not above the root, or the shoulders not level)"
        )
        return proposal
    to_world = world_rotation(up, forward)
    neck_top = first(None, "neck") or head
    below_neck_top = set(subtree_bodies(model, neck_top))
    head_bodies = [b for b in ancestors(model, head) if b in below_neck_top]
    roles: dict[str, list[str]] = {"turn": [], "nick": [], "roll": []}
    axes_world = {role: axis for role, (axis, _) in HEAD_AXES.items()}
    sums: dict[str, list[str]] = {"turn": [], "nick": [], "roll": []}
    for b in sorted(head_bodies):
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                continue
            axis = to_world @ data.xaxis[j]
            role = max(axes_world, key=lambda r: abs(float(axis @ axes_world[r])))
            if float(axis @ axes_world[role]) > HEAD_AXIS_COS:  # positive turns left, nods down, leans right
                sums[role].append(model.joint(j).name)
                if b == head:
                    roles[role].append(model.joint(j).name)
    if roles["turn"] and roles["nick"]:
        head_map = HeadMap(
            body=model.body(head).name,
            turn=tuple(roles["turn"]),
            nick=tuple(roles["nick"]),
            roll=tuple(roles["roll"]),
            yaw_sum=tuple(sums["turn"]),
            pitch_sum=tuple(sums["nick"]),
            roll_sum=tuple(sums["roll"]),
        )
        proposal.found.append(
            f"head {model.body(head).name}: turn {roles['turn']}, nick {roles['nick']}, roll {roles['roll']}"
        )
    else:
        head_map = HeadMap(body=model.body(head).name, fap_only=True)
        proposal.missing.append(
            "head joints turning it to its left and nodding it down on "
            f"{model.body(head).name!r}: a FAP-only head"
        )
    bones = {"Hips": model.body(root).name, "Head": model.body(head).name}
    if first(None, "neck") is not None:
        bones["Neck"] = model.body(first(None, "neck")).name  # type: ignore[arg-type]
    for side, prefix in (("left", "Left"), ("right", "Right")):
        for part, bone in (
            ("clavicle", "Shoulder"), ("upper_arm", "UpperArm"), ("lower_arm", "LowerArm"), ("hand", "Hand"),
            ("upper_leg", "UpperLeg"), ("lower_leg", "LowerLeg"), ("foot", "Foot"),
        ):  # fmt: skip
            found = first(side, part)
            if found is not None:
                bones[f"{prefix}{bone}"] = model.body(found).name
    amap = AvatarMap(name=path.stem, arms=arms, head=head_map, bones=bones, up=up, forward=forward)
    proposal.map = amap
    try:
        load_avatar_model(path, amap)
    except RetargetError as err:
        proposal.problem = str(err)
    return proposal
