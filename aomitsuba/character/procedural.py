"""The embedded default character: a small procedural humanoid, built without any download.

Skin: the zero level set of a smooth union of rounded cones and ellipsoids placed along the
bones (metres, Z up, feet on z = 0, facing -Y, left at +X, about 1.76 m tall), meshed with
marching cubes on a 2 cm grid: one closed, connected surface of about 4k vertices. The bind
pose is the T-pose (``tpose`` = identity). Arms hang clear of the torso and legs clear of each
other at rest, so folding limbs (arm down against the chest, knee bent) changes the AO.

Bones: 25 of MakeHuman's 31 ``cmu_mb`` bones, with the same names and hierarchy; the finger
bones (``LeftFingerBase``, ``LeftHandFinger1``, ``LThumb`` and their right twins) are left out,
their motion is carried by the hand. Rest frames follow Blender's head/tail convention with
roll 0.

Weights: "bone heat" diffusion (Baran & Popovic 2007, reimplemented): per bone j, solve
``(L + H) w_j = H p_j`` on the mesh, with L the graph Laplacian, ``H_ii = 2 (h / d_i)^2`` (h: mean
edge length, d_i: the vertex's distance to its nearest bone segment) and ``p_j`` = 1 where j is
that nearest bone. Blends thus spread over about 0.7 limb radius on each side of a joint,
along the surface (so one thigh never drags the other), and mid-limb skin is rigid. Each vertex
keeps its 4 largest weights (those under 2% are dropped), rows sum to 1.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from skimage.measure import marching_cubes

from . import Character
from .skeleton import Skeleton

GRID_STEP = 0.0225  # marching-cubes cell (m): ~4.4k vertices
HEAT = 2.0         # bone-heat strength: blends span ~0.7 limb radius each side of a joint
INFLUENCES = 4
MIN_WEIGHT = 0.02

# name, parent, head, tail (metres). Left side; the right side mirrors x.
_CENTRE = [
    ("Hips", None, (0, 0, 0.95), (0, 0, 1.05)),
    ("LowerBack", "Hips", (0, 0, 1.05), (0, 0, 1.17)),
    ("Spine", "LowerBack", (0, 0, 1.17), (0, 0, 1.29)),
    ("Spine1", "Spine", (0, 0, 1.29), (0, 0, 1.43)),
    ("Neck", "Spine1", (0, 0, 1.43), (0, 0, 1.50)),
    ("Neck1", "Neck", (0, 0, 1.50), (0, 0, 1.56)),
    ("Head", "Neck1", (0, 0, 1.56), (0, 0, 1.74)),
]
_LEFT = [
    ("LeftShoulder", "Spine1", (0.03, 0, 1.40), (0.18, 0, 1.40)),
    ("LeftArm", "LeftShoulder", (0.18, 0, 1.40), (0.46, 0, 1.40)),
    ("LeftForeArm", "LeftArm", (0.46, 0, 1.40), (0.72, 0, 1.40)),
    ("LeftHand", "LeftForeArm", (0.72, 0, 1.40), (0.81, 0, 1.40)),
    ("LHipJoint", "Hips", (0, 0, 0.95), (0.095, 0, 0.91)),
    ("LeftUpLeg", "LHipJoint", (0.095, 0, 0.91), (0.095, 0, 0.49)),
    ("LeftLeg", "LeftUpLeg", (0.095, 0, 0.49), (0.095, 0, 0.08)),
    ("LeftFoot", "LeftLeg", (0.095, 0, 0.08), (0.095, -0.12, 0.03)),
    ("LeftToeBase", "LeftFoot", (0.095, -0.12, 0.03), (0.095, -0.19, 0.03)),
]

# Shapes, left side mirrored, each smoothly united with all shapes before it within its blend
# width (m): ("cone", blend, a, ra, b, rb) rounded cone, ("ellipsoid", blend, centre, radii).
# The torso blends widely (no seams); limbs narrowly (thighs must not fuse).
_SHAPES_CENTRE = [
    ("ellipsoid", 0.0, (0, 0.0, 0.97), (0.16, 0.11, 0.11)),       # pelvis
    ("ellipsoid", 0.08, (0, 0.0, 1.13), (0.14, 0.10, 0.13)),      # abdomen
    ("ellipsoid", 0.08, (0, 0.0, 1.31), (0.165, 0.11, 0.15)),     # chest
    ("cone", 0.04, (0, 0, 1.40), 0.05, (0, 0, 1.57), 0.047),       # neck
    ("ellipsoid", 0.03, (0, -0.01, 1.655), (0.085, 0.10, 0.105)),  # head
]
_SHAPES_LEFT = [
    ("cone", 0.04, (0.05, 0, 1.39), 0.06, (0.18, 0, 1.40), 0.052),      # shoulder
    ("cone", 0.03, (0.18, 0, 1.40), 0.05, (0.46, 0, 1.40), 0.04),       # upper arm
    ("cone", 0.03, (0.46, 0, 1.40), 0.04, (0.71, 0, 1.40), 0.032),      # forearm
    ("cone", 0.03, (0.72, 0, 1.40), 0.034, (0.80, 0, 1.40), 0.03),      # hand
    ("cone", 0.03, (0.095, 0, 0.92), 0.075, (0.095, 0, 0.49), 0.05),    # thigh
    ("cone", 0.03, (0.095, 0, 0.49), 0.05, (0.095, 0, 0.09), 0.036),    # shin
    ("cone", 0.03, (0.095, 0.0, 0.05), 0.045, (0.095, -0.16, 0.03), 0.03),  # foot
]


def _mirror(p):
    return (-p[0], p[1], p[2])


def _bones():
    def rename(n):
        return n.replace("Left", "Right").replace("LHip", "RHip")
    right = [(rename(n), rename(p), _mirror(h), _mirror(t)) for n, p, h, t in _LEFT]
    return _CENTRE + _LEFT + right


def _shapes():
    right = [(kind, k, _mirror(a), ra, _mirror(b), rb) for kind, k, a, ra, b, rb in _SHAPES_LEFT]
    return _SHAPES_CENTRE + _SHAPES_LEFT + right


def _sdf_cone(p, a, ra, b, rb):
    """Approximate distance [N] to a rounded cone: segment distance minus the lerped radius."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * ab, axis=1) - (ra + t * (rb - ra))


def _sdf_ellipsoid(p, centre, radii):
    """Approximate distance [N] to an ellipsoid (exact on its axes)."""
    radii = np.asarray(radii, float)
    q = (p - np.asarray(centre, float)) / radii
    return (np.linalg.norm(q, axis=1) - 1.0) * radii.min()


def _smooth_min(a, b, k):
    """Polynomial smooth minimum: blends two distances within ``k`` of each other."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def body_sdf(points: np.ndarray) -> np.ndarray:
    """[N,3] points -> [N] approximate signed distance to the skin (negative inside)."""
    d = None
    for kind, blend, *args in _shapes():
        di = _sdf_cone(points, *args) if kind == "cone" else _sdf_ellipsoid(points, *args)
        d = di if d is None else _smooth_min(d, di, blend)
    return d


def _mesh() -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([-0.90, -0.26, -0.04])
    hi = np.array([0.90, 0.18, 1.80])
    n = np.ceil((hi - lo) / GRID_STEP).astype(int) + 1
    axes = [lo[i] + GRID_STEP * np.arange(n[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    volume = body_sdf(grid).reshape(n)
    verts, faces, _, _ = marching_cubes(volume, 0.0, spacing=(GRID_STEP,) * 3)
    verts = verts.astype(np.float64) + lo
    faces = faces.astype(np.int64)
    tri = verts[faces]
    if np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() < 0:
        faces = faces[:, ::-1]  # make the winding counter-clockwise seen from outside
    return verts, np.ascontiguousarray(faces)


def _segment_distances(points, heads, tails):
    """[N,J] distance from each point to each bone segment."""
    ab = tails - heads
    ap = points[:, None, :] - heads[None]
    t = np.clip(np.einsum("njk,jk->nj", ap, ab) / np.einsum("jk,jk->j", ab, ab), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[None], axis=-1)


def bone_heat_weights(vertices, faces, heads, tails) -> np.ndarray:
    """[V,J] float32 smooth skin weights by bone-heat diffusion (see the module docstring)."""
    nv, nj = len(vertices), len(heads)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, 1), axis=0)
    adj = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(nv, nv))
    adj = (adj + adj.T).tocsr()
    laplacian = sp.diags(np.asarray(adj.sum(1)).ravel()) - adj
    h = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1).mean()
    dist = _segment_distances(vertices, heads, tails)
    nearest = dist.argmin(1)
    heat = HEAT * (h / np.maximum(dist[np.arange(nv), nearest], h)) ** 2
    solve = splu((laplacian + sp.diags(heat)).tocsc()).solve
    target = np.zeros((nv, nj))
    target[np.arange(nv), nearest] = heat
    w = np.clip(solve(target), 0.0, None)
    # keep the strongest few influences, drop the faint ones, renormalize
    order = np.argsort(-w, axis=1, kind="stable")
    w[np.arange(nv)[:, None], order[:, INFLUENCES:]] = 0.0
    w /= w.sum(1, keepdims=True)
    w[w < MIN_WEIGHT] = 0.0
    return (w / w.sum(1, keepdims=True)).astype(np.float32)


@lru_cache(maxsize=1)
def _build() -> Character:
    bones = _bones()
    names = [b[0] for b in bones]
    parents = [-1 if b[1] is None else names.index(b[1]) for b in bones]
    skel = Skeleton.from_head_tail_roll(names, parents, [b[2] for b in bones],
                                        [b[3] for b in bones], [0.0] * len(bones))
    verts, faces = _mesh()
    weights = bone_heat_weights(verts, faces, skel.heads, skel.tails)
    arrays = dict(vertices=verts, faces=faces.astype(np.int32), weights=weights,
                  tpose=np.tile(np.eye(3), (len(bones), 1, 1)),
                  source_indices=np.arange(len(verts), dtype=np.int64))
    for a in arrays.values():
        a.flags.writeable = False  # shared between callers
    return Character("procedural", skeleton=skel, **arrays)


def build_procedural() -> Character:
    """The built-in humanoid (see the module docstring); built once per process (~1 s)."""
    return _build()
