"""Batched rotation helpers shared by the motion modules (numpy, float64)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..character.kinematics import quat_matrix

_AXES = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angle) -> np.ndarray:
    """[...,3,3] right-handed rotations by ``angle`` [...] (radians) about world axis "X"/"Y"/"Z"."""
    angle = np.asarray(angle, np.float64)
    c, s = np.cos(angle), np.sin(angle)
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros(angle.shape + (3, 3))
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_matrix(angles, axes: str) -> np.ndarray:
    """[...,3,3] ``R = R_a1(angles[...,0]) @ R_a2(angles[...,1]) @ ...`` (radians).

    This is the BVH convention: channels listed in order, each rotating in the frame left by
    the previous ones (intrinsic), so the first channel is the outermost factor.
    """
    angles = np.asarray(angles, np.float64)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for n, axis in enumerate(axes):
        out = out @ axis_rotation(axis, angles[..., n])
    return out


def rotation_angle(r: np.ndarray) -> np.ndarray:
    """[...] rotation angle (radians, 0..pi) of rotation matrices [...,3,3]."""
    tr = np.trace(r, axis1=-2, axis2=-1)
    # atan2 form is accurate near 0 and pi, unlike arccos of the trace alone.
    skew = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                     r[..., 1, 0] - r[..., 0, 1]], -1)
    return np.arctan2(0.5 * np.linalg.norm(skew, axis=-1), 0.5 * (tr - 1.0))


def yaw_about_z(r: np.ndarray) -> np.ndarray:
    """[...] the twist angle about +Z of rotations [...,3,3] (swing-twist decomposition).

    ``r = R_z(yaw) @ swing`` with ``swing`` about a horizontal axis. From the quaternion
    (w, x, y, z) of ``r``, ``yaw = 2 atan2(z, w)``; it is continuous except for rotations by
    exactly 180 degrees about a horizontal axis (upside down), where it is undefined.
    """
    tr = np.trace(r, axis1=-2, axis2=-1)
    w2 = np.maximum(0.0, 1.0 + tr) / 4.0  # w^2
    z2 = np.maximum(0.0, 1.0 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2]) / 4.0  # z^2
    wz = (r[..., 1, 0] - r[..., 0, 1]) / 4.0  # w z
    # q and -q give angles 2 pi apart, so fix whichever of w, z is larger to be positive.
    big_w = w2 >= z2
    w = np.where(big_w, np.sqrt(w2), wz / np.sqrt(np.maximum(z2, 1e-300)))
    z = np.where(big_w, wz / np.sqrt(np.maximum(w2, 1e-300)), np.sqrt(z2))
    return 2.0 * np.arctan2(z, w)


def minimal_rotation(a, b) -> np.ndarray:
    """[...,3,3] the smallest rotation taking unit vectors ``a`` [...,3] onto ``b`` [...,3].

    Rodrigues form ``I + [v]x + [v]x^2 / (1 + c)`` with ``v = a x b``, ``c = a . b``; for
    opposite vectors (``c`` near -1, axis undefined) a half turn about an axis normal to ``a``.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    a, b = np.broadcast_arrays(a, b)
    v, c = np.cross(a, b), np.sum(a * b, axis=-1)
    vx = np.zeros(a.shape + (3,))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx[..., 1, 0], vx[..., 2, 0], vx[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    opposite = c < -1.0 + 1e-9
    scale = 1.0 / np.where(opposite, 1.0, 1.0 + c)
    out = np.eye(3) + vx + (vx @ vx) * scale[..., None, None]
    if opposite.any():
        # Normal to a: cross with the world axis least aligned with it.
        ax = np.eye(3)[np.argmin(np.abs(a[opposite]), axis=-1)]
        n = np.cross(a[opposite], ax)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        out[opposite] = 2.0 * n[..., :, None] * n[..., None, :] - np.eye(3)
    return out


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """[...,3,3] rotation matrices of quaternions [...,4] (w, x, y, z; normalized here):
    :func:`aomitsuba.character.kinematics.quat_matrix` with glTF's (x, y, z, w) order."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return quat_matrix(np.roll(q, -1, axis=-1), normalize=False)


def matrix_quaternion(r: np.ndarray) -> np.ndarray:
    """[...,4] unit quaternions (x, y, z, w) of rotation matrices [...,3,3] (scipy's
    ``Rotation.from_matrix``; the sign is scipy's, not canonicalized)."""
    r = np.asarray(r, np.float64)
    return Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat().reshape(r.shape[:-2] + (4,))


def axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """[F,3,3] rotations by ``angle`` [F] (radians, right-handed) about ``axis`` [F,3] (any
    nonzero length; scipy's ``Rotation.from_rotvec``)."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    return Rotation.from_rotvec(a * np.asarray(angle, np.float64)[:, None]).as_matrix()
