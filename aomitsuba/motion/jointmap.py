"""The canonical joint set (CMU MotionBuilder names, :mod:`aomitsuba.character.humanoid`) and the
joint maps of motion sources (BVH files).

Motions name their joints after the 31 bones of MakeHuman's ``cmu_mb`` rig, which are the
joint names of the CMU MotionBuilder-style BVH conversions, except that the BVH's
``LeftHandIndex1``/``RightHandIndex1`` are the rig's ``LeftHandFinger1``/``RightHandFinger1``.
Canonical rotations compose down :data:`CMU_PARENTS`, whatever character they drive.

A joint map is a JSON or TOML file with one flat table ``{bvh_name: canonical_name}``.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..bounded import read_text
from ..character.rig_names import CHARACTER_CREATOR_MAP, CMU_JOINTS, CMU_PARENTS
from ..errors import file_error

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

# The joint each canonical bone points to (head -> tail), where a joint has several children:
# the one that continues the chain, as in the rigs (MakeHuman's Spine1 ends at the Neck, a
# hand at its finger base). The root has no single bone direction (its children diverge).
_BONE_CHILD_OF_FORK = {"Spine1": "Neck", "LeftHand": "LeftFingerBase",
                       "RightHand": "RightFingerBase"}
BONE_CHILD: dict[str, str | None] = {
    n: (None if p < 0 else _BONE_CHILD_OF_FORK.get(n, next(
        (c for c, q in zip(CMU_JOINTS, CMU_PARENTS) if q == CMU_JOINTS.index(n)), None)))
    for n, p in zip(CMU_JOINTS, CMU_PARENTS)}

# The limb segments whose zero-pose direction is a matter of posture (CMU files splay the
# legs ~20 deg; arms may droop), so retargeting points them along the source's bones. Other
# bones' zero-pose directions differ between skeletons by where their joints are placed
# (hip joints, clavicles, neck, feet, fingers), and matching those distorts the skin.
LIMB_BONES = tuple(f"{side}{bone}" for side in ("Left", "Right")
                   for bone in ("UpLeg", "Leg", "Arm", "ForeArm"))

# BVH names that differ from the canonical (rig) names.
BVH_RENAMES = {"LeftHandIndex1": "LeftHandFinger1", "RightHandIndex1": "RightHandFinger1"}

__all__ = ["CMU_JOINTS", "CMU_PARENTS", "CHARACTER_CREATOR_MAP", "BONE_CHILD", "LIMB_BONES",
           "BVH_RENAMES", "NAMINGS", "naming_of", "default_joint_map", "load_joint_map",
           "check_joint_map", "ancestor_in"]

NAMINGS = ("cmu-motionbuilder", "character-creator")


def naming_of(bvh_names) -> str:
    """The built-in naming scheme of a BVH's joints: "character-creator" when it has
    ``CC_Base_Hip``, else "cmu-motionbuilder" (see :data:`NAMINGS`)."""
    return "character-creator" if "CC_Base_Hip" in bvh_names else "cmu-motionbuilder"


def default_joint_map(bvh_names) -> dict[str, str]:
    """{bvh_name: canonical_name} for the BVH joints that the built-in map of their naming
    scheme (:func:`naming_of`) knows: CMU MotionBuilder or Character Creator names."""
    bvh_names = tuple(bvh_names)
    if naming_of(bvh_names) == "character-creator":
        return {n: CHARACTER_CREATOR_MAP[n] for n in bvh_names if n in CHARACTER_CREATOR_MAP}
    out = {}
    for name in bvh_names:
        target = BVH_RENAMES.get(name, name)
        if target in CMU_JOINTS:
            out[name] = target
    return out


def load_joint_map(path) -> dict[str, str]:
    """Read a joint map file (``.json`` or ``.toml``): a flat table ``{bvh_name: canonical_name}``.

    Raises AomitsubaError naming the file for unreadable files, non-string entries, targets
    that are not canonical joints, and two BVH joints mapped onto one target.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml") and path.exists():
        raise file_error(path, "joint map must be a .json or .toml file")
    text = read_text(path, "joint map file")   # a FIFO or device is refused, never read
    try:
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except json.JSONDecodeError as e:
        raise file_error(path, f"invalid JSON: {e.msg}", e.lineno) from None
    except tomllib.TOMLDecodeError as e:
        raise file_error(path, f"invalid TOML: {e}") from None
    except RecursionError:
        raise file_error(path, f"invalid {suffix[1:].upper()}: nested too deeply") from None
    return check_joint_map(data, path)


def check_joint_map(data, where) -> dict[str, str]:
    """Validate a {bvh_name: canonical_name} mapping; errors name ``where`` (a file or a label)."""
    if not isinstance(data, dict):
        raise file_error(where, "joint map must be a table {bvh_name: rig_name}")
    seen: dict[str, str] = {}
    for src, dst in data.items():
        if not isinstance(dst, str):
            raise file_error(where, f"joint map entry {src!r} must map to a joint name, got {dst!r}")
        if dst not in CMU_JOINTS:
            raise file_error(where, f"joint map target {dst!r} (for {src!r}) is not a rig joint; "
                                    f"expected one of {', '.join(CMU_JOINTS)}")
        if dst in seen:
            raise file_error(where, f"joints {seen[dst]!r} and {src!r} both map onto {dst!r}")
        seen[dst] = src
    return dict(data)


def ancestor_in(parents, j: int, keep) -> int:
    """The nearest proper ancestor of joint ``j`` (in ``parents``) for which ``keep`` holds, or -1."""
    p = parents[j]
    while p >= 0 and not keep(p):
        p = parents[p]
    return p


