"""Bone hierarchy at rest, in Blender's head/tail/roll convention (metres, Z up)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix [3,3] for a right-handed rotation by ``angle`` about unit ``axis``."""
    x, y, z = axis
    c, s, t = np.cos(angle), np.sin(angle), 1.0 - np.cos(angle)
    return np.array([[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, t * z * z + c]])


def bone_rest_rotation(head: np.ndarray, tail: np.ndarray, roll: float) -> np.ndarray:
    """Blender's bone rest frame [3,3] (columns = bone x, y, z axes in world).

    The minimal rotation taking +Y onto head->tail, then a right-handed rotation by
    ``roll`` about the bone's own axis.
    """
    y = np.asarray(tail, float) - np.asarray(head, float)
    y = y / np.linalg.norm(y)
    up = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, y)
    s, c = np.linalg.norm(axis), float(np.dot(up, y))
    if s < 1e-12:  # parallel or anti-parallel to +Y
        align = np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    else:
        align = axis_angle_matrix(axis / s, np.arctan2(s, c))
    return align @ axis_angle_matrix(np.array([0.0, 1.0, 0.0]), roll)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A bone hierarchy at rest (bind pose), metres, Z up.

    Attributes:
        names: J bone names, every parent listed before its children.
        parents: [J] int, index of each bone's parent, -1 for a root.
        heads: [J,3] float64, world position of each bone's head (its joint) at rest.
        tails: [J,3] float64, world position of each bone's tail at rest.
        rest_rotations: [J,3,3] float64, world orientation of each bone's rest frame
            (columns are the bone's x, y, z axes; y runs head->tail).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rest_rotations: np.ndarray

    @classmethod
    def from_head_tail_roll(cls, names, parents, heads, tails, rolls) -> "Skeleton":
        heads, tails = np.asarray(heads, float), np.asarray(tails, float)
        length = np.linalg.norm(tails - heads, axis=-1)
        if not (length > 1e-9).all():   # no direction: the rest frame would be NaN
            j = int(np.argmin(np.where(np.isfinite(length), length, -1.0)))
            raise ValueError(f"bone {names[j]!r} has zero length (head = tail), so no rest frame")
        rot = np.stack([bone_rest_rotation(h, t, r) for h, t, r in zip(heads, tails, rolls)])
        return cls(tuple(names), np.asarray(parents, np.int64), heads, tails, rot)

    def __post_init__(self):
        for j, p in enumerate(self.parents):
            if p >= j:
                raise ValueError(f"bone {self.names[j]!r}: parent must come before the bone")

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    @property
    def rest_matrices(self) -> np.ndarray:
        """[J,4,4] world transform of each bone's rest frame (rotation, head as origin)."""
        m = np.tile(np.eye(4), (len(self), 1, 1))
        m[:, :3, :3] = self.rest_rotations
        m[:, :3, 3] = self.heads
        return m

    def children(self, j: int) -> list[int]:
        return [k for k, p in enumerate(self.parents) if p == j]

    def descendants(self, j: int) -> list[int]:
        """Bone j and every bone below it."""
        out = [j]
        for k in range(j + 1, len(self)):
            if self.parents[k] in out:
                out.append(k)
        return out
