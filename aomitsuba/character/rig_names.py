"""Bone names: the canonical joints and how the namings of the wild name them.

The canonical joints are the 31 bones of MakeHuman's ``cmu_mb`` rig (CMU MotionBuilder names,
:data:`CMU_JOINTS`, composed down :data:`CMU_PARENTS`). :func:`by_name` maps bones to them from
names alone: exact canonical names (MakeHuman, the procedural character), Character Creator
(``CC_Base_*``, :data:`CHARACTER_CREATOR_MAP`), else a token matcher for the namings of the
wild: Mixamo (``mixamorig:LeftUpLeg``, any ``prefix:`` or none), the Unreal mannequin
(``pelvis``, ``spine_01``, ``thigh_l``), VRM / VRoid (``J_Bip_L_UpperLeg``), Blender-style sides
(``UpperArm.L``, ``thigh.L``, ``DEF-upper_arm.L``): a name is split into tokens (camel case,
digits, ``._-: ``), a side token (``L``, ``Left``, ``l``, ...) is taken out, and the rest is
looked up in :data:`SYNONYMS`; what maps to nothing gets its reason (:data:`IGNORE_WHY`). Trunk
names (spine, chest, neck) only say "trunk": :mod:`.humanoid` places them on the chain.
"""

from __future__ import annotations

import re

# Depth-first order of the CMU MotionBuilder hierarchy; every parent precedes its children.
_HIERARCHY = (
    ("Hips", None),
    ("LHipJoint", "Hips"), ("LeftUpLeg", "LHipJoint"), ("LeftLeg", "LeftUpLeg"),
    ("LeftFoot", "LeftLeg"), ("LeftToeBase", "LeftFoot"),
    ("RHipJoint", "Hips"), ("RightUpLeg", "RHipJoint"), ("RightLeg", "RightUpLeg"),
    ("RightFoot", "RightLeg"), ("RightToeBase", "RightFoot"),
    ("LowerBack", "Hips"), ("Spine", "LowerBack"), ("Spine1", "Spine"),
    ("Neck", "Spine1"), ("Neck1", "Neck"), ("Head", "Neck1"),
    ("LeftShoulder", "Spine1"), ("LeftArm", "LeftShoulder"), ("LeftForeArm", "LeftArm"),
    ("LeftHand", "LeftForeArm"), ("LeftFingerBase", "LeftHand"),
    ("LeftHandFinger1", "LeftFingerBase"), ("LThumb", "LeftHand"),
    ("RightShoulder", "Spine1"), ("RightArm", "RightShoulder"), ("RightForeArm", "RightArm"),
    ("RightHand", "RightForeArm"), ("RightFingerBase", "RightHand"),
    ("RightHandFinger1", "RightFingerBase"), ("RThumb", "RightHand"),
)
CMU_JOINTS: tuple[str, ...] = tuple(n for n, _ in _HIERARCHY)
CMU_PARENTS: tuple[int, ...] = tuple(-1 if p is None else CMU_JOINTS.index(p) for _, p in _HIERARCHY)

#: the joints a rig must have for canonical motions to drive its legs and arms
REQUIRED = ("Hips", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg",
            "LeftArm", "LeftForeArm", "RightArm", "RightForeArm")
#: a limb more than this off its T-pose direction (arms lateral, legs down) is brought onto it


def sided(side: str, stem: str) -> str:
    """The canonical name of a sided stem: ``sided("L", "UpLeg")`` -> "LeftUpLeg" (the hip joints
    and thumbs are "LHipJoint", "LThumb")."""
    if stem in ("HipJoint", "Thumb"):
        return f"{side}{stem}"
    return ("Left" if side == "L" else "Right") + stem


# Character Creator / iClone (``CC_Base_*``) main chain. CC_Base_Pelvis (between the hip and
# the thighs) and the twist/share bones are left to follow their parents; the middle finger
# stands for the canonical finger bone (the canonical rig has one bone per hand).
_CC_SIDED = {"Thigh": "UpLeg", "Calf": "Leg", "Foot": "Foot", "ToeBase": "ToeBase",
             "Clavicle": "Shoulder", "Upperarm": "Arm", "Forearm": "ForeArm", "Hand": "Hand",
             "Mid1": "HandFinger1"}
CHARACTER_CREATOR_MAP = {
    "CC_Base_Hip": "Hips", "CC_Base_Waist": "LowerBack", "CC_Base_Spine01": "Spine",
    "CC_Base_Spine02": "Spine1", "CC_Base_NeckTwist01": "Neck", "CC_Base_NeckTwist02": "Neck1",
    "CC_Base_Head": "Head", "CC_Base_L_Thumb1": "LThumb", "CC_Base_R_Thumb1": "RThumb",
    **{f"CC_Base_{s}_{cc}": sided(s, canon) for s in ("L", "R") for cc, canon in _CC_SIDED.items()},
}

#: token string (lower case, side and digits taken out) -> canonical stem; "trunk"/"neck" bones
#: get their joint from the chain (module docstring, step 3)
SYNONYMS = {
    **dict.fromkeys(("hips", "hip", "pelvis"), "Hips"),
    **dict.fromkeys(("spine", "abdomen", "chest", "upperchest", "torso", "waist", "back",
                     "lowerback", "belly", "stomach", "abdomenlower", "abdomenupper", "chestlower",
                     "chestupper"), "trunk"),
    **dict.fromkeys(("neck", "necktwist", "necklower", "neckupper"), "neck"),
    "head": "Head",
    "hipjoint": "HipJoint",
    **dict.fromkeys(("upleg", "upperleg", "thigh", "femur", "legupper", "thighbend"), "UpLeg"),
    **dict.fromkeys(("leg", "lowerleg", "shin", "calf", "knee", "leglower", "crus"), "Leg"),
    **dict.fromkeys(("foot", "ankle"), "Foot"),
    **dict.fromkeys(("toebase", "toe", "toes", "ball"), "ToeBase"),
    **dict.fromkeys(("shoulder", "clavicle", "collar", "collarbone"), "Shoulder"),
    **dict.fromkeys(("arm", "upperarm", "uparm", "humerus", "armupper", "shldr", "shldrbend"), "Arm"),
    **dict.fromkeys(("forearm", "lowerarm", "elbow", "armlower", "forearmbend"), "ForeArm"),
    **dict.fromkeys(("hand", "wrist", "palm"), "Hand"),
    "fingerbase": "FingerBase",
    **dict.fromkeys(("thumb", "handthumb", "fingerthumb", "thumbfinger"), "Thumb"),
    **dict.fromkeys(("middle", "handmiddle", "mid", "middlefinger", "fingermiddle", "handfinger"),
                    "HandFinger1"),
}
_SIDE_TOKENS = {"l": "L", "left": "L", "r": "R", "right": "R"}
_NOISE_TOKENS = {"cc", "base", "j", "bip", "c", "def", "mixamorig", "bip01", "b", "jnt", "joint_",
                 "bn", "drv", "ctrl_"}
#: ignore reason -> the tokens that give it (first match wins, in this order)
IGNORE_WHY = {
    "IK/control": {"ik", "pole", "target", "ctrl", "control", "mch", "org", "ikpole", "poletarget"},
    "twist/helper": {"twist", "share", "roll", "helper", "adj", "corrective", "bend", "sec",
                     "metacarpal", "carpal"},
    "end bone": {"end", "top", "tip", "nub", "headtop", "null"},
    "face": {"eye", "eyes", "jaw", "tongue", "teeth", "brow", "lid", "lip", "cheek", "mouth", "nose",
             "ear", "face", "chin", "eyelid"},
    "finger": {"index", "ring", "pinky", "little", "finger", "digit", "thumb", "middle", "mid"},
    "root": {"root", "armature", "bone", "reference", "master", "world"},
}


def _tokens(name: str) -> list[str]:
    name = name.rsplit(":", 1)[-1]                                   # mixamorig:, mixamorig1:, any:
    name = re.sub(r"^(DEF|ORG|MCH)-", "", name)
    name = re.sub(r"^mixamorig\d*_", "", name)
    parts = re.split(r"[\s._\-|/]+", name)
    out = []
    for p in parts:
        out += re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+", p)
    return [t.lower() for t in out if t]


def parse_name(name: str) -> tuple[str | None, str, int | None]:
    """(side "L"/"R"/None, core token string, trailing number or None) of a bone name:
    ``"mixamorig:LeftHandThumb1"`` -> ("L", "handthumb", 1), ``"thigh_l"`` -> ("L", "thigh", None)."""
    toks = _tokens(name)
    side = None
    for i, t in enumerate(toks):
        if t in _SIDE_TOKENS and (side is None):
            side = _SIDE_TOKENS[t]
            toks = toks[:i] + toks[i + 1:]
            break
    number = None
    words = []
    for t in toks:
        if t.isdigit():
            number = int(t)
        elif t not in _NOISE_TOKENS:
            words.append(t)
    return side, "".join(words), number


def by_name(names) -> tuple[dict, dict, str]:
    """({bone: canonical or "trunk"/"neck"}, {bone: ignore reason}, naming) from names alone."""
    names = list(names)
    # exact canonical names; Mixamo's unprefixed names share most of them but not LowerBack, and
    # its Spine is the canonical LowerBack (the generic path relabels the spine from the chain)
    if all(r in names for r in REQUIRED + ("LowerBack",)) and not naming_of(names) == "mixamo":
        return {n: n for n in names if n in CMU_JOINTS}, {}, "cmu"
    if any(n.startswith("CC_Base_") for n in names):
        cc = {n: CHARACTER_CREATOR_MAP[n] for n in names if n in CHARACTER_CREATOR_MAP}
        if all(r in cc.values() for r in REQUIRED):
            return cc, {}, "character-creator"
    out, why = {}, {}
    for n in names:
        side, core, number = parse_name(n)
        stem = SYNONYMS.get(core)
        sets = set(_tokens(n))
        reason = next((r for r, toks in IGNORE_WHY.items() if sets & toks and r not in ("finger", "root")), None)
        if stem in ("Thumb", "HandFinger1") and number not in (None, 0, 1):
            stem, reason = None, "finger"
        if reason is not None and stem is None:   # a synonym wins: DAZ's lThighBend is the thigh
            why[n] = reason
            continue
        if stem is None:
            why[n] = next((r for r, toks in IGNORE_WHY.items() if sets & toks), "unrecognised")
            continue
        sidedness = stem not in ("Hips", "trunk", "neck", "Head")
        if sidedness and side is None:
            why[n] = "no side"
            continue
        out[n] = sided(side, stem) if sidedness else stem
    return out, why, naming_of(names)


def naming_of(names) -> str:
    text = " ".join(names)
    if "mixamorig" in text or re.search(r"\bLeftHandThumb1\b|\bSpine2\b|HeadTop_End", text):
        return "mixamo"
    if "J_Bip_" in text:
        return "vrm"
    if re.search(r"\bpelvis\b", text) and re.search(r"_l\b", text):
        return "unreal"
    if re.search(r"[._]L\b|[._]l\b", text):
        return "blender"
    return "names"
