"""Pose features for learning: one vector per frame.

Choice: the 6D rotation representation of Zhou et al. (CVPR 2019), i.e. the first two
columns of each joint's canonical local rotation (:mod:`aomitsuba.motion`), concatenated in
the motion's joint order (``motion.joints``; for synthetic and CMU motions that is
:data:`~aomitsuba.motion.jointmap.CMU_JOINTS`): ``P = 6 * J``, per joint
``[R00, R10, R20, R01, R11, R21]``. Rotation matrices are continuous in the pose (no Euler
wrap-around, no quaternion sign flips) and every entry lies in [-1, 1].

Invariance: the root translation is not used, and the root joint's heading (its twist
about +Z, from the swing-twist decomposition ``G_hips = R_z(yaw) @ swing``) is removed, so
the root contributes only its tilt. The heading is undefined only when the hips are
exactly upside down.

``with_root=True`` appends the root height over the T-pose, in leg lengths (P = 6 J + 1),
for scenes where the ground plane occludes the character.
"""

from __future__ import annotations

import numpy as np

from . import Motion
from .rotation import axis_rotation, yaw_about_z

FEATURE_VERSION = 1


def remove_heading(root_rotations: np.ndarray) -> np.ndarray:
    """[F,3,3] root rotations with their twist about +Z removed: ``R_z(-yaw) @ R``."""
    yaw = yaw_about_z(root_rotations)
    return axis_rotation("Z", -yaw) @ root_rotations


def pose_features(motion: Motion, with_root: bool = False) -> np.ndarray:
    """Heading- and translation-invariant pose vectors.

    Args:
        motion: F frames over J joints; the heading is removed from "Hips", the canonical
            root (a motion without Hips has no root rotation to remove it from).
        with_root: append the root height ``root_translation[:, 2] / leg_length``.
    Returns:
        [F,P] float32, P = 6 J (+1 with ``with_root``).
    """
    r = np.asarray(motion.rotations, np.float64).copy()
    if "Hips" in motion.joints:
        h = motion.joints.index("Hips")
        r[:, h] = remove_heading(r[:, h])
    f = len(r)
    feats = np.swapaxes(r[..., :2], -1, -2).reshape(f, -1)  # per joint: column 0, column 1
    if with_root:
        height = np.asarray(motion.root_translation, np.float64)[:, 2:3] / motion.leg_length
        feats = np.concatenate([feats, height], axis=1)
    return feats.astype(np.float32)
