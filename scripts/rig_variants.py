#!/usr/bin/env python
"""A canonical (CMU-named) character written as a glTF file of another rig naming: the test
characters for rig recognition (``tests/test_character_humanoid.py``, ``scripts/own_character.py``).

    python scripts/rig_variants.py --character makehuman --naming mixamo [--apose | --bind] --out mh-mixamo.glb

Namings (:data:`RENAMES`): each canonical joint gets the name that rig style gives the bone that
plays it. A palm bone that the style does not have is folded into the hand (:data:`MERGE`:
its skin goes to the hand, the fingers hang from the hand, as in Mixamo's rigs); other bones the
style lacks (Mixamo's hip joints) get a name in its style that recognition maps to the nearest
thing it has or leaves to follow its parent, as such a rig's helper would. Each naming also adds the end bones and helpers its files carry
(:data:`EXTRA`). ``mixamo`` is written in centimetres under a 0.01 armature scale, as Mixamo's
files are. ``--apose``: the rest pose written is the character's T-pose with each upper arm turned 45
degrees down about the forward axis (an A-pose made from the T-pose file, so the two variants
differ by their rest arms only); ``--bind``: the character's own bind pose (its mesh exactly;
MakeHuman's is an A-pose).

:data:`DIFFERS` lists, per naming, the canonical joints whose bone it does not play one to one
(a motion that holds them still poses the variant exactly as the original).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _sided(table: dict) -> dict:
    out = {}
    for stem, (left, right) in table.items():
        out[f"Left{stem}" if stem not in ("HipJoint", "Thumb") else f"L{stem}"] = left
        out[f"Right{stem}" if stem not in ("HipJoint", "Thumb") else f"R{stem}"] = right
    return out


def _mixamo(p="mixamorig:"):
    s = {k: (f"{p}Left{v}", f"{p}Right{v}") for k, v in (
        ("UpLeg", "UpLeg"), ("Leg", "Leg"), ("Foot", "Foot"), ("ToeBase", "ToeBase"),
        ("Shoulder", "Shoulder"), ("Arm", "Arm"), ("ForeArm", "ForeArm"), ("Hand", "Hand"),
        ("HandFinger1", "HandMiddle1"), ("Thumb", "HandThumb1"),
        ("HipJoint", "HipJoint"))}
    return {"Hips": f"{p}Hips", "LowerBack": f"{p}Spine", "Spine": f"{p}Spine1", "Spine1": f"{p}Spine2",
            "Neck": f"{p}Neck", "Neck1": f"{p}Neck1", "Head": f"{p}Head", **_sided(s)}


def _unreal():
    s = {k: (f"{v}_l", f"{v}_r") for k, v in (
        ("UpLeg", "thigh"), ("Leg", "calf"), ("Foot", "foot"), ("ToeBase", "ball"), ("Shoulder", "clavicle"),
        ("Arm", "upperarm"), ("ForeArm", "lowerarm"), ("Hand", "hand"), ("FingerBase", "middle_metacarpal"),
        ("HandFinger1", "middle_01"), ("Thumb", "thumb_01"), ("HipJoint", "hip"))}
    return {"Hips": "pelvis", "LowerBack": "spine_01", "Spine": "spine_02", "Spine1": "spine_03",
            "Neck": "neck_01", "Neck1": "neck_02", "Head": "head", **_sided(s)}


def _vrm():
    s = {k: (f"J_Bip_L_{v}", f"J_Bip_R_{v}") for k, v in (
        ("UpLeg", "UpperLeg"), ("Leg", "LowerLeg"), ("Foot", "Foot"), ("ToeBase", "ToeBase"),
        ("Shoulder", "Shoulder"), ("Arm", "UpperArm"), ("ForeArm", "LowerArm"), ("Hand", "Hand"),
        ("HandFinger1", "Middle1"), ("Thumb", "Thumb1"))}
    s["HipJoint"] = ("J_Adj_L_Hip", "J_Adj_R_Hip")
    return {"Hips": "J_Bip_C_Hips", "LowerBack": "J_Bip_C_Spine", "Spine": "J_Bip_C_Chest",
            "Spine1": "J_Bip_C_UpperChest", "Neck": "J_Bip_C_Neck", "Neck1": "J_Adj_C_Neck",
            "Head": "J_Bip_C_Head", **_sided(s)}


def _cc():
    s = {k: (f"CC_Base_L_{v}", f"CC_Base_R_{v}") for k, v in (
        ("UpLeg", "Thigh"), ("Leg", "Calf"), ("Foot", "Foot"), ("ToeBase", "ToeBase"), ("Shoulder", "Clavicle"),
        ("Arm", "Upperarm"), ("ForeArm", "Forearm"), ("Hand", "Hand"),
        ("HandFinger1", "Mid1"), ("Thumb", "Thumb1"), ("HipJoint", "Pelvis"))}
    return {"Hips": "CC_Base_Hip", "LowerBack": "CC_Base_Waist", "Spine": "CC_Base_Spine01",
            "Spine1": "CC_Base_Spine02", "Neck": "CC_Base_NeckTwist01", "Neck1": "CC_Base_NeckTwist02",
            "Head": "CC_Base_Head", **_sided(s)}


def _blender():
    s = {k: (f"{v}.L", f"{v}.R") for k, v in (
        ("UpLeg", "UpperLeg"), ("Leg", "LowerLeg"), ("Foot", "Foot"), ("ToeBase", "Toe"), ("Shoulder", "Shoulder"),
        ("Arm", "UpperArm"), ("ForeArm", "LowerArm"), ("Hand", "Hand"),
        ("HandFinger1", "Middle1"), ("Thumb", "Thumb1"), ("HipJoint", "Pelvis"))}
    return {"Hips": "Hips", "LowerBack": "Spine", "Spine": "Chest", "Spine1": "UpperChest",
            "Neck": "Neck", "Neck1": "Neck.001", "Head": "Head", **_sided(s)}


#: naming -> {canonical joint: bone name}
RENAMES = {"mixamo": _mixamo(), "mixamo-unprefixed": _mixamo(""), "unreal": _unreal(), "vrm": _vrm(),
           "character-creator": _cc(), "blender": _blender()}
#: naming -> the canonical joints its rig does not play one to one
DIFFERS = {"mixamo": ("LeftFingerBase", "RightFingerBase"),
           "mixamo-unprefixed": ("LeftFingerBase", "RightFingerBase"),
           "unreal": ("LHipJoint", "RHipJoint", "LeftFingerBase", "RightFingerBase"),
           "vrm": ("LHipJoint", "RHipJoint", "Neck1", "LeftFingerBase", "RightFingerBase"),
           "character-creator": ("LHipJoint", "RHipJoint", "LeftFingerBase", "RightFingerBase"),
           "blender": ("LHipJoint", "RHipJoint", "LeftFingerBase", "RightFingerBase")}
#: naming -> the canonical bones its rig has none of: folded into their parent (the palm into
#: the hand: these rigs' fingers hang from the hand bone)
MERGE = {n: ("LeftFingerBase", "RightFingerBase") for n in ("mixamo", "mixamo-unprefixed", "vrm",
                                                            "character-creator", "blender")}
#: naming -> [(name, parent joint, offset m)]: end bones and helpers with no skin
EXTRA = {"mixamo": [("mixamorig:HeadTop_End", "Head", (0.0, 0.0, 0.2)),
                    ("mixamorig:LeftToe_End", "LeftToeBase", (0.0, -0.05, 0.0)),
                    ("mixamorig:RightToe_End", "RightToeBase", (0.0, -0.05, 0.0))],
         "mixamo-unprefixed": [("HeadTop_End", "Head", (0.0, 0.0, 0.2))],
         "unreal": [("upperarm_twist_01_l", "LeftArm", (0.05, 0.0, 0.0)),
                    ("upperarm_twist_01_r", "RightArm", (-0.05, 0.0, 0.0)),
                    ("ik_hand_root", "Hips", (0.0, 0.0, -0.9))],
         "vrm": [("J_Adj_L_FaceEye", "Head", (0.03, -0.08, 0.05)), ("J_Adj_R_FaceEye", "Head", (-0.03, -0.08, 0.05)),
                 ("J_Sec_Hair1_01", "Head", (0.0, 0.05, 0.1))],
         "character-creator": [("CC_Base_L_UpperarmTwist01", "LeftArm", (0.05, 0.0, 0.0)),
                               ("CC_Base_R_UpperarmTwist01", "RightArm", (-0.05, 0.0, 0.0))],
         "blender": [("Head_end", "Head", (0.0, 0.0, 0.2)),
                     ("IK_Foot.L", "Hips", (0.1, 0.0, -0.9)), ("IK_Foot.R", "Hips", (-0.1, 0.0, -0.9))]}
UNIT_SCALE = {"mixamo": 0.01}


def apose(character) -> np.ndarray:
    """[J,3,3] rig-local rotations of an A-pose: the character's T-pose with each upper arm turned
    45 degrees down about the forward axis (-Y)."""
    from aomitsuba.character.skeleton import axis_angle_matrix
    pose = np.array(character.tpose, np.float64)
    sk = character.skeleton
    for name, sign in (("LeftArm", 1.0), ("RightArm", -1.0)):
        j = sk.index(name)
        q = axis_angle_matrix(np.array([0.0, 1.0, 0.0]), sign * np.radians(45.0))
        pose[j] = sk.rest_rotations[j].T @ q @ sk.rest_rotations[j] @ pose[j]
    return pose


def hold_still(motion, joints):
    """``motion`` with ``joints`` (those it has) held at their zero pose: how a variant is
    compared with the original where it does not play :data:`DIFFERS` one to one."""
    import dataclasses
    rot = np.array(motion.rotations)
    for j in joints:
        if j in motion.joints:
            rot[:, motion.joints.index(j)] = np.eye(3)
    return dataclasses.replace(motion, rotations=rot)


def variant_glb(character, naming: str, a_pose: bool = False, bind: bool = False) -> bytes:
    """The ``.glb`` of a canonical ``character`` under ``naming`` (see the module docstring):
    rest pose its T-pose, :func:`apose` (``a_pose``) or its own bind pose (``bind``)."""
    from aomitsuba.export.rig import rig_glb_bytes
    names = {b: RENAMES[naming].get(b, b) for b in character.skeleton.names}
    extra = [(n, p, o) for n, p, o in EXTRA[naming] if p in character.skeleton.names]
    if a_pose and bind:
        raise ValueError("a_pose or bind, not both")
    pose = None if bind else (apose(character) if a_pose else character.tpose)
    merge = [b for b in MERGE.get(naming, ()) if b in character.skeleton.names]
    return rig_glb_bytes(character, names, pose, UNIT_SCALE.get(naming, 1.0), extra, merge)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--character", default="makehuman")
    ap.add_argument("--naming", choices=sorted(RENAMES), required=True)
    rest = ap.add_mutually_exclusive_group()
    rest.add_argument("--apose", action="store_true")
    rest.add_argument("--bind", action="store_true")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    from aomitsuba.atomic import write_bytes
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    try:
        write_bytes(a.out, variant_glb(load_character(a.character), a.naming, a.apose, a.bind))
    except AomitsubaError as e:
        print(f"rig_variants: {e}", file=sys.stderr)
        return 1
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
