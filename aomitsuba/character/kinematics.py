"""Forward kinematics (batched, numpy): local bone rotations -> global bone transforms."""

from __future__ import annotations

import numpy as np

from .skeleton import Skeleton


def forward_kinematics(skeleton: Skeleton, local_rotations: np.ndarray,
                       root_translation: np.ndarray | None = None,
                       local_translations: np.ndarray | None = None) -> np.ndarray:
    """Global bone transforms in Blender's pose-bone convention.

    ``G_j = G_parent(j) @ T(t_j) @ (Rest_parent^-1 @ Rest_j) @ [R_j | 0]`` and, for a root,
    ``G_j = T(root_translation + t_j) @ Rest_j @ [R_j | 0]``: ``R_j`` (Blender's ``matrix_basis``)
    rotates bone j about its head, in its own rest frame; identity everywhere is the bind pose.
    ``t_j`` (``local_translations``, zero by default) moves bone j's head off its rest place,
    in its parent's posed frame axes (a root's: world axes), for rigs whose joints translate
    (glTF animations).

    Args:
        skeleton: J bones.
        local_rotations: [F,J,3,3] rotation of each bone in its rest frame.
        root_translation: [F,3] world offset of the root bones' heads (default zero).
        local_translations: [F,J,3] head offsets ``t_j`` (default zero).
    Returns:
        [F,J,4,4] world transform of each bone's posed frame.
    """
    rot = np.asarray(local_rotations, np.float64)
    f, j = rot.shape[:2]
    rest = skeleton.rest_matrices
    local = np.zeros((f, j, 4, 4))
    local[:, :, :3, :3] = rot
    local[:, :, 3, 3] = 1.0
    out = np.empty((f, j, 4, 4))
    moved = None if local_translations is None else np.asarray(local_translations, np.float64)
    for b, p in enumerate(skeleton.parents):
        if p < 0:
            base = np.broadcast_to(rest[b], (f, 4, 4)).copy()
            if root_translation is not None:
                base[:, :3, 3] += np.asarray(root_translation, np.float64)
            if moved is not None:
                base[:, :3, 3] += moved[:, b]
        else:
            rel = np.broadcast_to(np.linalg.inv(rest[p]) @ rest[b], (f, 4, 4)).copy()
            if moved is not None:
                rel[:, :3, 3] += moved[:, b]
            base = out[:, p] @ rel
        out[:, b] = base @ local[:, b]
    return out


def skinning_matrices(skeleton: Skeleton, global_transforms: np.ndarray) -> np.ndarray:
    """[F,J,4,4] transforms taking rest-pose points to posed points: ``G_j @ Rest_j^-1``."""
    return global_transforms @ np.linalg.inv(skeleton.rest_matrices)


def quat_matrix(q: np.ndarray, normalize: bool = True) -> np.ndarray:
    """[...,3,3] rotation of unit quaternions [...,4] (x, y, z, w) (normalized first unless
    ``normalize`` is False: the caller already did)."""
    q = np.asarray(q, np.float64)
    if normalize:
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)
