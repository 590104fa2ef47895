"""Pose features for learning: one vector per frame.

Choice: the 6D rotation representation of Zhou et al. (CVPR 2019), i.e. the first two
columns of each joint's canonical local rotation (:mod:`aomitsuba.motion`), concatenated in
the motion's joint order (``motion.joints``; for synthetic and CMU motions that is
:data:`~aomitsuba.motion.jointmap.CMU_JOINTS`), per joint ``[R00, R10, R20, R01, R11, R21]``. Rotation matrices are continuous in the pose (no Euler
wrap-around, no quaternion sign flips) and every entry lies in [-1, 1].

Invariance: the features carry exactly the invariances of the AO. Without a ground plane
the skin is the only occluder, and a rigid motion of the whole character (the root joint's
rotation and translation) moves every vertex and its hemisphere together, so AO cannot
depend on it: the root joint is left out, ``P = 6 (J - 1)``. Version 1 kept the root's tilt,
so a body lying down (crawl, roll, get-up) sat further from the upright training poses than
its joints do. With a ground (``with_root=True``) the character's placement over it
matters: the root's tilt stays (its heading, the twist about +Z from the swing-twist
decomposition ``G_hips = R_z(yaw) @ swing``, is removed; it is undefined only when the hips
are exactly upside down) and the root height over the T-pose, in leg lengths, is appended:
``P = 6 J + 1``. The root is the joint "Hips"; a motion without it keeps all its joints.

Native motions (``motion.native``, a character's own joints): the roots are the joints whose
parent is -1 (left out, or with a ground the first one's tilt and height as above), and each
non-root joint's head offset ``translations[:, j]`` (3 numbers, in leg lengths) follows the
rotations: ``P = 6 (J - R) + 3 (J - R)`` for R roots without a ground. Canonical motions'
features are unchanged.
"""

from __future__ import annotations

import numpy as np

from . import Motion
from .rotation import axis_rotation, yaw_about_z

FEATURE_VERSION = 2  # 2: root rotation left out without a ground (1 kept its tilt)


def remove_heading(root_rotations: np.ndarray) -> np.ndarray:
    """[F,3,3] root rotations with their twist about +Z removed: ``R_z(-yaw) @ R``."""
    yaw = yaw_about_z(root_rotations)
    return axis_rotation("Z", -yaw) @ root_rotations


def pose_features(motion: Motion, with_root: bool = False) -> np.ndarray:
    """Pose vectors invariant to what the AO is invariant to (see the module docstring).

    Args:
        motion: F frames over J joints; "Hips" is the canonical root.
        with_root: the scene has a ground: keep the root's tilt (heading removed) and append
            its height ``root_translation[:, 2] / leg_length``.
    Returns:
        [F,P] float32: P = 6 (J - 1) without ``with_root``, 6 J + 1 with it (6 J for a
        motion without Hips).
    """
    if motion.native:
        return _native_features(motion, with_root)
    r = np.asarray(motion.rotations, np.float64).copy()
    if "Hips" in motion.joints:
        h = motion.joints.index("Hips")
        if with_root:
            r[:, h] = remove_heading(r[:, h])
        else:
            r = np.delete(r, h, axis=1)
    f = len(r)
    feats = np.swapaxes(r[..., :2], -1, -2).reshape(f, -1)  # per joint: column 0, column 1
    if with_root:
        height = np.asarray(motion.root_translation, np.float64)[:, 2:3] / motion.leg_length
        feats = np.concatenate([feats, height], axis=1)
    return feats.astype(np.float32)


def _native_features(motion: Motion, with_root: bool) -> np.ndarray:
    """:func:`pose_features` of a native motion (see the module docstring)."""
    r = np.asarray(motion.rotations, np.float64).copy()
    roots = [j for j, p in enumerate(motion.parents) if p < 0]
    keep = [j for j in range(len(motion.joints)) if j not in roots]
    f = len(r)
    parts = []
    if with_root:
        parts.append(np.swapaxes(remove_heading(r[:, roots[0]])[..., :2], -1, -2).reshape(f, -1))
    parts.append(np.swapaxes(r[:, keep][..., :2], -1, -2).reshape(f, -1))
    if motion.translations is not None:
        parts.append(np.asarray(motion.translations, np.float64)[:, keep].reshape(f, -1) / motion.leg_length)
    if with_root:
        parts.append(np.asarray(motion.root_translation, np.float64)[:, 2:3] / motion.leg_length)
    return np.concatenate(parts, axis=1).astype(np.float32)
