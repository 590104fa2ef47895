"""Body regions of a character's vertices: groups of skin bones (region-local models, the
inside test's attribution, the arm-clearance retarget).

A vertex belongs to the region of its dominant skin bone (largest weight). The regions
group the CMU MotionBuilder bones (the names every character here uses, see
:mod:`aomitsuba.character`) into 14 parts that move as a unit and occlude alike: head and
neck, torso (hips, spine, shoulders, hip joints), and per side upper arm, forearm, hand
(with fingers and thumb), thigh, shin, foot (with toes).
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError

#: region name -> CMU bone names (every CMU joint appears exactly once)
BODY_REGIONS: dict[str, tuple[str, ...]] = {
    "head": ("Neck", "Neck1", "Head"),
    "torso": ("Hips", "LowerBack", "Spine", "Spine1", "LeftShoulder", "RightShoulder",
              "LHipJoint", "RHipJoint"),
    "left upper arm": ("LeftArm",), "right upper arm": ("RightArm",),
    "left forearm": ("LeftForeArm",), "right forearm": ("RightForeArm",),
    "left hand": ("LeftHand", "LThumb", "LeftFingerBase", "LeftHandFinger1"),
    "right hand": ("RightHand", "RThumb", "RightFingerBase", "RightHandFinger1"),
    "left thigh": ("LeftUpLeg",), "right thigh": ("RightUpLeg",),
    "left shin": ("LeftLeg",), "right shin": ("RightLeg",),
    "left foot": ("LeftFoot", "LeftToeBase"), "right foot": ("RightFoot", "RightToeBase"),
}


def body_regions(weights: np.ndarray, bone_names) -> np.ndarray:
    """Region index [V] int32 (into ``list(BODY_REGIONS)``) of each vertex's dominant bone.

    Args:
        weights: [V,J] skinning weights; bone_names: [J] the skeleton's bone names.
    """
    w = np.asarray(weights)
    names = list(bone_names)
    if w.ndim != 2 or w.shape[1] != len(names):
        raise AomitsubaError(f"body_regions: weights {w.shape} do not match {len(names)} bones")
    of_bone = {b: i for i, bones in enumerate(BODY_REGIONS.values()) for b in bones}
    dominant = np.unique(w.argmax(axis=1))
    unknown = [names[j] for j in dominant if names[j] not in of_bone]
    if unknown:
        raise AomitsubaError(f"body_regions: bone(s) {', '.join(unknown)} are not CMU bones "
                             "of any body region")
    lookup = np.array([of_bone.get(n, -1) for n in names], np.int32)
    return lookup[w.argmax(axis=1)]
