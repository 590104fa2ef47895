"""Linear blend skinning and vertex normals, batched over frames (numpy reference + Dr.Jit).

Pose convention (see :mod:`.kinematics`): ``local_rotations[F,J,3,3]`` rotate each bone about
its head in its own rest frame (Blender's ``matrix_basis``); identity everywhere is the bind
pose (``Character.vertices``), ``character.tpose`` is the T-pose. Skinning matrices
``A = G @ Rest^-1`` take rest-pose points to posed points; a vertex goes to
``sum_j w_vj A_j [v, 1]``.

The Dr.Jit path (``drjit.llvm``, float32) gathers each vertex's top-``k`` influences, so it
equals the reference exactly when no vertex has more than ``k`` nonzero weights (MakeHuman:
at most 7; procedural: at most 4) and otherwise renormalizes the ``k`` largest.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from ..errors import AomitsubaError
from .kinematics import forward_kinematics, skinning_matrices

BACKENDS = ("drjit", "numpy")
MAX_INFLUENCES = 8
CHUNK = 32  # frames per numpy batch


def lbs_numpy(vertices: np.ndarray, weights: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Reference linear blend skinning (float64 inside).

    Args:
        vertices: [V,3] rest positions.
        weights: [V,J] skin weights (rows sum to 1).
        A: [F,J,4,4] skinning matrices.
    Returns:
        [F,V,3] float32 posed positions.
    """
    A = np.asarray(A, np.float64)
    f, j = A.shape[:2]
    w = np.asarray(weights, np.float64)
    v = np.asarray(vertices, np.float64)
    out = np.empty((f, len(v), 3), np.float32)
    for s in range(0, f, CHUNK):  # bounded temporaries: [CHUNK,V,12] float64
        blend = np.einsum("vj,fjk->fvk", w, A[s:s + CHUNK, :, :3, :].reshape(-1, j, 12))
        blend = blend.reshape(len(blend), -1, 3, 4)
        out[s:s + CHUNK] = np.einsum("fvrc,vc->fvr", blend[..., :3], v) + blend[..., 3]
    return out


def top_influences(weights: np.ndarray, k: int = MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest weights per vertex, rescaled to the row's total when some are dropped.

    Args:
        weights: [V,J].
    Returns:
        joints [V,k'] int32, weights [V,k'] float64 with k' = min(k, most nonzero weights
        of any vertex); unused slots have weight 0 (joint 0).
    """
    w = np.asarray(weights, np.float64)
    k = max(1, min(k, int((w > 0).sum(1).max()), w.shape[1]))
    idx = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, idx, 1)
    idx = np.where(top > 0, idx, 0)
    top *= (w.sum(1) / top.sum(1))[:, None]  # keeps each row's total (a no-op unless truncated)
    return idx.astype(np.int32), top


def _dr():
    import drjit as dr
    import drjit.llvm as llvm
    return dr, llvm


def _lbs_dr(vertices, weights, A, k):
    """Dr.Jit LBS; returns the posed positions as an evaluated ``drjit.llvm.Array3f`` of F*V
    lanes (frame-major).

    Accumulates in float64 (rounded once at the end, like :func:`lbs_numpy`): normals of the
    smallest triangles (0.3 mm edges on MakeHuman) are sensitive to 1-ulp position differences.
    """
    dr, llvm = _dr()
    idx, w = top_influences(weights, k)
    A = np.asarray(A, np.float64)
    f, j = A.shape[:2]
    n = len(vertices)
    mats = llvm.Float64(np.ascontiguousarray(A[:, :, :3, :]).ravel())
    lane = dr.arange(llvm.UInt32, f * n)
    frame = lane // n
    v = lane - frame * n
    rest = dr.gather(llvm.Array3f64, llvm.Array3f64(np.asarray(vertices, np.float64).T), v)
    acc = [llvm.Float64(0.0) for _ in range(12)]
    for s in range(idx.shape[1]):
        ws = dr.gather(llvm.Float64, llvm.Float64(w[:, s]), v)
        base = (frame * j + dr.gather(llvm.UInt32, llvm.UInt32(idx[:, s].astype(np.uint32)), v)) * 12
        for e in range(12):
            acc[e] = dr.fma(ws, dr.gather(llvm.Float64, mats, base + e), acc[e])
    rows = [dr.fma(acc[4 * r], rest.x, dr.fma(acc[4 * r + 1], rest.y,
                                              dr.fma(acc[4 * r + 2], rest.z, acc[4 * r + 3])))
            for r in range(3)]
    out = llvm.Array3f(llvm.Array3f64(*rows))
    dr.eval(out)  # gathering from an unevaluated array below would fuse badly
    return out


def _to_numpy(x, f: int, n: int) -> np.ndarray:
    """Array3f of F*N lanes -> [F,N,3] float32."""
    return np.asarray(x, np.float32).T.reshape(f, n, 3) if f * n else np.zeros((f, n, 3), np.float32)


def lbs_drjit(vertices: np.ndarray, weights: np.ndarray, A: np.ndarray,
              k: int = MAX_INFLUENCES) -> np.ndarray:
    """Linear blend skinning with Dr.Jit (LLVM, float32), one lane per (frame, vertex).

    Args and result as :func:`lbs_numpy`; ``k``: influences gathered per vertex.
    """
    out = _lbs_dr(vertices, weights, A, k)
    return _to_numpy(out, len(A), len(vertices))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (numpy).

    Args:
        vertices: [F,V,3] (or [V,3]) positions.
        faces: [T,3] counter-clockwise triangles.
    Returns:
        [F,V,3] (or [V,3]) float32 unit normals; zero for a vertex without any face area.
    """
    verts = np.asarray(vertices)
    single = verts.ndim == 2
    verts = verts[None] if single else verts
    faces = np.asarray(faces, np.int64)
    t, nv = len(faces), verts.shape[1]
    incidence = sp.csr_matrix((np.ones(3 * t), (faces.T.ravel(), np.tile(np.arange(t), 3))),
                              shape=(nv, t))
    out = np.empty(verts.shape, np.float32)
    for s in range(0, len(verts), CHUNK):
        v = np.asarray(verts[s:s + CHUNK], np.float64)
        fn = np.cross(v[:, faces[:, 1]] - v[:, faces[:, 0]], v[:, faces[:, 2]] - v[:, faces[:, 0]])
        vn = (incidence @ fn.transpose(1, 0, 2).reshape(t, -1)).reshape(nv, len(v), 3)
        vn = vn.transpose(1, 0, 2)
        length = np.linalg.norm(vn, axis=-1, keepdims=True)
        out[s:s + CHUNK] = np.divide(vn, length, out=np.zeros_like(vn), where=length > 0)
    return out[0] if single else out


@lru_cache(maxsize=4)
def _corner_table(faces_bytes: bytes, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex, the other two corners (a, b) of each incident face in winding order.

    Returns [V,D,2] int32 (padded with the vertex itself, which contributes a zero cross product)
    and the maximum valence D. Summing ``cross(a - v, b - v)`` over a vertex's faces in this
    fixed order gives deterministic results, unlike atomic scatter-adds.
    """
    faces = np.frombuffer(faces_bytes, np.int32).reshape(-1, 3).astype(np.int64)
    corner_v = faces.ravel()
    others = np.stack([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]], 1).reshape(-1, 2)
    order = np.argsort(corner_v, kind="stable")
    corner_v, others = corner_v[order], others[order]
    counts = np.bincount(corner_v, minlength=n_vertices)
    d = max(1, int(counts.max()))
    slot = np.arange(len(corner_v)) - np.repeat(np.cumsum(counts) - counts, counts)
    table = np.repeat(np.arange(n_vertices)[:, None, None], d, 1).repeat(2, 2)
    table[corner_v, slot] = others
    return table.astype(np.int32), d


def _normals_dr(pos, faces, f, n):
    """Dr.Jit area-weighted unit normals of F*N posed lanes (frame-major ``Array3f``)."""
    dr, llvm = _dr()
    faces = np.ascontiguousarray(faces, np.int32)
    table, d = _corner_table(faces.tobytes(), n)
    lane = dr.arange(llvm.UInt32, f * n)
    frame_base = (lane // n) * n
    p = dr.gather(llvm.Array3f, pos, lane)
    acc = llvm.Array3f(0.0)
    for s in range(d):
        a = dr.gather(llvm.Array3f, pos, frame_base + dr.gather(llvm.UInt32, llvm.UInt32(
            table[:, s, 0].astype(np.uint32)), lane - frame_base))
        b = dr.gather(llvm.Array3f, pos, frame_base + dr.gather(llvm.UInt32, llvm.UInt32(
            table[:, s, 1].astype(np.uint32)), lane - frame_base))
        acc += dr.cross(a - p, b - p)
    length = dr.norm(acc)
    return dr.select(length > 0, acc / length, llvm.Array3f(0.0))


def skin_local(character, local_rotations: np.ndarray, root_translation: np.ndarray | None = None,
               backend: str = "drjit", local_translations: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Pose a character from rig-local bone rotations.

    Args:
        character: :class:`~aomitsuba.character.Character` with J bones and V vertices.
        local_rotations: [F,J,3,3] rotations in each bone's rest frame (``character.tpose[None]``
            is the T-pose, identity the bind pose).
        root_translation: [F,3] world offset of the root bone's head (default zero).
        backend: "drjit" or "numpy".
        local_translations: [F,J,3] head offsets of translating joints
            (:func:`~aomitsuba.character.kinematics.forward_kinematics`; default none).
    Returns:
        vertices [F,V,3] float32, unit normals [F,V,3] float32.
    """
    if backend not in BACKENDS:
        raise AomitsubaError(f"unknown skinning backend {backend!r} (choose from {', '.join(BACKENDS)})")
    rot = np.asarray(local_rotations, np.float64)
    if rot.ndim != 4 or rot.shape[1:] != (len(character.skeleton), 3, 3):
        raise AomitsubaError(f"local rotations have shape {rot.shape}, expected "
                             f"[F,{len(character.skeleton)},3,3] for {character.name!r}")
    A = skinning_matrices(character.skeleton,
                          forward_kinematics(character.skeleton, rot, root_translation,
                                             local_translations))
    if backend == "numpy":
        verts = lbs_numpy(character.vertices, character.weights, A)
        return verts, vertex_normals(verts, character.faces)
    f, n = len(rot), character.n_vertices
    pos = _lbs_dr(character.vertices, character.weights, A, MAX_INFLUENCES)
    normals = _normals_dr(pos, character.faces, f, n)
    return _to_numpy(pos, f, n), _to_numpy(normals, f, n)
