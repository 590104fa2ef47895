"""Body regions of a character's vertices: groups of skin bones (region-local models, the
inside test's attribution, the arm-clearance retarget).

A vertex belongs to the region of its dominant skin bone (largest weight). The regions
group the canonical joints (CMU MotionBuilder names, which any recognised rig's bones play:
:mod:`aomitsuba.character.humanoid`) into 14 parts that move as a unit and occlude alike: head
and neck, torso (hips, spine, shoulders, hip joints), and per side upper arm, forearm, hand
(with fingers and thumb), thigh, shin, foot (with toes).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..errors import AomitsubaError

#: region name -> canonical joints (every canonical joint appears exactly once)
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


def bone_regions(character) -> np.ndarray:
    """Region index [J] int32 (into ``list(BODY_REGIONS)``) of each bone of ``character``.

    A bone's region is its canonical joint's (``character.humanoid``, recognised from names or
    topology, or the character's ``joint_map``); a bone that plays none (fingers, twist
    helpers, end bones) takes its nearest mapped ancestor's, else its nearest mapped
    descendant's (a root above the hips: torso). A rig with no mapped bone at all is one
    region, "torso" (the body-part models then see the whole skin as one part)."""
    skel = character.skeleton
    parents = np.asarray(skel.parents)
    of_joint = {b: i for i, bones in enumerate(BODY_REGIONS.values()) for b in bones}
    canon = character.humanoid.joint_map
    out = np.array([of_joint.get(canon.get(n), -1) for n in skel.names], np.int32)
    if (out < 0).all():
        return np.full(len(out), list(BODY_REGIONS).index("torso"), np.int32)
    mapped = out.copy()
    for j in range(len(out)):              # parents come first: ancestors are resolved
        if out[j] < 0 and parents[j] >= 0:
            out[j] = out[parents[j]]
    for j in np.flatnonzero(out < 0):      # above every mapped bone: the nearest one below
        out[j] = _nearest_below(j, parents, mapped)
    out[out < 0] = list(BODY_REGIONS).index("torso")
    return out


def _nearest_below(j: int, parents: np.ndarray, mapped: np.ndarray) -> int:
    """The region of the first mapped bone below bone ``j``, breadth first (-1: none)."""
    queue = deque(np.flatnonzero(parents == j))
    while queue:
        c = queue.popleft()
        if mapped[c] >= 0:
            return int(mapped[c])
        queue.extend(np.flatnonzero(parents == c))
    return -1


def body_regions(character) -> np.ndarray:
    """Region index [V] int32 (into ``list(BODY_REGIONS)``) of each vertex: its dominant
    bone's (:func:`bone_regions`)."""
    w = np.asarray(character.weights)
    if w.ndim != 2 or w.shape[1] != len(character.skeleton.names):
        raise AomitsubaError(f"body_regions: weights {w.shape} do not match "
                             f"{len(character.skeleton.names)} bones")
    return bone_regions(character)[w.argmax(axis=1)]
