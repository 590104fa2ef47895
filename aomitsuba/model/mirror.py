"""Mirror images of training frames: twice the poses for a left-right symmetric character, no bake.

A character whose rest skin is symmetric under the reflection ``M`` of one axis (x -> -x for
the lateral axis), with a bone map b (each bone to its mirror: LeftArm <-> RightArm, the spine
to itself) under which the skin weights are symmetric, has for every pose a mirror pose: the
skinning matrices ``A'_j = M A_b(j) M``. Its posed skin is the mirror image of the first one's
(vertex v of the mirror pose sits at ``M p(v')``, v' = the mirror vertex of v), and AO, a
property of the shape, is unchanged by a reflection: ``AO'(v) = AO(v')``. So each baked frame
gives a second one, the same motion played by the other side of the body: the proxy fit sees
both (``ProxyAO(mirror=...)``), what the held-out-subject reports measure as more pose
diversity at no bake cost.

:class:`Mirror` finds the axis, the vertex map and the bone map from a
:class:`~aomitsuba.model.spheres.ProxyRig` (rest vertices, the 4 largest skin weights):
the axis whose reflection maps the rest vertices onto themselves best (nearest neighbours), the
bone map by the reflected weighted centroids of each bone's skin. :meth:`Mirror.error` measures,
on given frames, how far the posed skin of the mirror pose is from the mirror image of the
posed skin (the check that the character is symmetric enough: weights included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import AomitsubaError
from .spheres import posed_vertices

#: a rig is symmetric when reflected rest vertices land within this share of its bounding-box
#: diagonal of a vertex (every one) and the mirror pose's skin within it of the mirror image (mean)
TOLERANCE = 1e-3


@dataclass(frozen=True)
class Mirror:
    """A character's reflection: ``axis`` (0, 1, 2), ``vertex`` [V] i64 (each vertex's mirror
    vertex), ``bone`` [J] i64 (each bone's mirror bone, an involution); ``scale`` the rest
    skin's bounding-box diagonal."""

    axis: int
    vertex: np.ndarray
    bone: np.ndarray
    scale: float

    @classmethod
    def of(cls, rig, tol: float = TOLERANCE) -> "Mirror":
        """The reflection of ``rig`` (a ProxyRig); AomitsubaError when its rest skin is not
        symmetric within ``tol`` of its size under any axis, or the bone map is not one."""
        v = np.asarray(rig.vertices, np.float64)
        scale = float(np.linalg.norm(np.ptp(v, 0))) if len(v) else 0.0
        if scale <= 0:
            raise AomitsubaError("mirror: the rig has no extent")
        tree = cKDTree(v)
        best = None
        for axis in range(3):
            dist, idx = tree.query(v * _flip(axis))
            if best is None or dist.max() < best[0]:
                best = (dist.max(), axis, idx)
        gap, axis, vmap = best
        if gap > tol * scale:
            raise AomitsubaError(f"mirror: the character's rest skin is not left-right symmetric (a reflected "
                                 f"vertex lands {gap:.3g} from the nearest vertex, {gap / scale:.2g} of its size; "
                                 f"the tolerance is {tol:g})")
        j = rig.n_joints
        w = np.zeros((len(v), j))
        np.add.at(w, (np.arange(len(v))[:, None], rig.joints), rig.weights)
        mass = w.sum(0)
        skinned = np.flatnonzero(mass > 0)
        centroid = (w.T @ v)[skinned] / mass[skinned, None]
        near = cKDTree(centroid).query(centroid * _flip(axis))[1]
        bone = np.arange(j)
        bone[skinned] = skinned[near]
        if not np.array_equal(bone[bone], np.arange(j)):
            raise AomitsubaError("mirror: the bones' skin has no consistent left-right pairing")
        return cls(axis, vmap.astype(np.int64), bone.astype(np.int64), scale)

    def inputs(self, x: np.ndarray) -> np.ndarray:
        """[F,12J] f32: the mirror poses' skin inputs (:func:`~.spheres.skin_inputs` rows)."""
        j = len(self.bone)
        a = np.asarray(x, np.float32).reshape(len(x), j, 3, 4)[:, self.bone]
        m = _flip(self.axis).astype(np.float32)
        out = np.empty_like(a)
        out[..., :3] = m[:, None] * a[..., :3] * m[None, :]
        out[..., 3] = m * a[..., 3]
        return out.reshape(len(x), 12 * j)

    def ao(self, ao: np.ndarray) -> np.ndarray:
        """[F,V]: the AO of the mirror poses (each vertex takes its mirror vertex's)."""
        return np.asarray(ao)[:, self.vertex]

    def error(self, rig, x: np.ndarray) -> float:
        """Mean distance, as a share of the rig's size, between the posed skin of the mirror
        poses of frames ``x`` [F,12J] and the mirror image of their posed skin."""
        p = posed_vertices(rig, x)
        q = posed_vertices(rig, self.inputs(x))
        return float(np.linalg.norm(q - p[:, self.vertex] * _flip(self.axis), axis=-1).mean() / self.scale)


def _flip(axis: int) -> np.ndarray:
    m = np.ones(3)
    m[axis] = -1.0
    return m
