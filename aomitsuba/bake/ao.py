"""Per-vertex and per-point AO of Mitsuba scenes: the bake's entry points, and the variant.

:func:`vertex_ao` estimates AO at every vertex of one posed mesh occluded by itself (a
:class:`VertexScene`, the mesh moved in place per frame); :func:`point_ao` at arbitrary points
of any scene; :func:`ray_batch` returns the exact rays they trace (for other tracers). All use
the one estimator, :func:`aomitsuba.bake.estimator.estimate` (definition, standard error and
ray offset in its module), with the samples of :mod:`aomitsuba.bake.sampling`: point i's key is
hash(seed, frame_key, vertex i), so the same (seed, frame_key) reproduces bit for bit, and a
vertex gets the same samples whether baked alone or with its mesh. The ray offset of a mesh is
:func:`mesh_epsilon` (``EPSILON_SCALE`` times its bounding-box diagonal).

:func:`resolve_variant` picks and sets the Mitsuba variant (a vectorized llvm_* or cuda_* one)
and registers the ``"ao"`` integrator (:mod:`aomitsuba.bake.integrator`) in it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import AomitsubaError
from .estimator import EPSILON_SCALE, MAX_WAVEFRONT, estimate, replicate_rays
from .integrator import register_integrator
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER, check_settings, hash_u32

# -- variant ------------------------------------------------------------------------------

def resolve_variant(variant: str | None = None) -> str:
    """Set and return the Mitsuba variant: ``variant``, else cuda_ad_rgb with CUDA, else llvm_ad_rgb."""
    import mitsuba as mi
    if variant is None:
        current = mi.variant()
        if current in ("cuda_ad_rgb", "llvm_ad_rgb"):
            return current
        variant = "cuda_ad_rgb" if has_cuda_backend() else "llvm_ad_rgb"
    if variant not in mi.variants():
        raise AomitsubaError(f"unknown Mitsuba variant {variant!r} (available: {', '.join(mi.variants())})")
    if not variant.startswith(("llvm_", "cuda_")):
        raise AomitsubaError(f"variant {variant!r} is scalar; the bake needs a vectorized llvm_* or cuda_* variant")
    try:
        mi.set_variant(variant)
    except Exception as e:  # e.g. cuda_* without a GPU, llvm_* without libLLVM
        raise AomitsubaError(f"Mitsuba variant {variant!r} unusable here: {e}") from None
    register_integrator()
    return variant


def has_cuda_backend() -> bool:
    """Dr.Jit has a working CUDA backend (False when the driver is missing or broken)."""
    import drjit as dr
    try:
        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:
        return False


# -- meshes and points ---------------------------------------------------------------------

def ray_batch(points, normals, spp: int, seed: int = 0, frame_key: int = 0,
              sampler: str = DEFAULT_SAMPLER, replicates: int = DEFAULT_REPLICATES,
              epsilon: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The exact rays :func:`point_ao` traces, as numpy (for benchmarks against other tracers).

    Returns:
        origins [N*spp,3] float32, directions [N*spp,3] float32, in the bake's lane order.
    """
    import drjit as dr
    import mitsuba as mi
    check_settings(spp, sampler, replicates)
    pts = np.asarray(points, np.float32)
    nrm = np.asarray(normals, np.float32)
    p = mi.Point3f(*(mi.Float(c) for c in pts.T))
    nn = mi.Vector3f(*(mi.Float(c) for c in nrm.T))
    key = hash_u32(dr.opaque(mi.UInt32, seed & 0xFFFFFFFF), dr.opaque(mi.UInt32, frame_key & 0xFFFFFFFF),
                   dr.arange(mi.UInt32, 0, len(pts)))
    o, d, _ = replicate_rays(p + nn * epsilon, nn, key, True, spp // replicates, 0, replicates, sampler)
    return np.stack([c.numpy() for c in o], 1), np.stack([c.numpy() for c in d], 1)


def mesh_epsilon(vertices: np.ndarray) -> float:
    """Ray offset for a mesh: ``EPSILON_SCALE`` times its bounding-box diagonal ([V,3] -> float)."""
    v = np.asarray(vertices, np.float64)
    return float(EPSILON_SCALE * np.linalg.norm(v.max(0) - v.min(0)))


class VertexScene:
    """A Mitsuba scene holding one triangle mesh whose vertices are moved in place per frame.

    Rebuilding only the acceleration structure (``params.update()``) keeps the scene and the
    compiled estimator kernel alive across frames. ``ground``: height z (m) of an optional
    occluding ground quad, ``ground_size`` m on a side (None: no ground).
    """

    def __init__(self, faces: np.ndarray, n_vertices: int, variant: str | None = None,
                 ground: float | None = None, ground_size: float = 200.0):
        import mitsuba as mi
        self.variant = resolve_variant(variant)
        faces = np.ascontiguousarray(faces, np.uint32)
        self.n_vertices = int(n_vertices)
        if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and faces.max() >= n_vertices):
            raise AomitsubaError(f"faces must be [T,3] indices below {n_vertices}, got shape {faces.shape}")
        mesh = mi.Mesh("skin", self.n_vertices, len(faces), has_vertex_normals=False)
        params = mi.traverse(mesh)
        params["faces"] = mi.UInt32(faces.ravel())
        params.update()
        shapes = {"type": "scene", "skin": mesh}
        if ground is not None:
            half = 0.5 * float(ground_size)
            shapes["ground"] = {"type": "rectangle",
                                "to_world": mi.ScalarTransform4f().translate([0.0, 0.0, float(ground)])
                                @ mi.ScalarTransform4f().scale([half, half, 1.0])}
        self.scene = mi.load_dict(shapes)
        self.params = mi.traverse(self.scene)

    def set_vertices(self, vertices: np.ndarray) -> None:
        """[V,3] new positions; rebuilds the BVH."""
        import mitsuba as mi
        v = np.ascontiguousarray(vertices, np.float32)
        if v.shape != (self.n_vertices, 3):
            raise AomitsubaError(f"expected vertices of shape ({self.n_vertices}, 3), got {v.shape}")
        self.params["skin.vertex_positions"] = mi.Float(v.ravel())
        self.params.update()


def point_ao(scene, points, normals, spp: int, seed: int = 0, frame_key: int = 0,
             max_distance: float = math.inf, sampler: str = DEFAULT_SAMPLER,
             replicates: int = DEFAULT_REPLICATES, epsilon: float = 0.0, ids=None):
    """AO at arbitrary points of a Mitsuba scene (current variant).

    Args:
        scene: mi.Scene.
        points: [N,3] positions.  normals: [N,3] unit normals.
        spp: samples per point (a multiple of ``replicates``).
        seed, frame_key: randomization; point i's key is hash(seed, frame_key, ids[i]).
        epsilon: ray origins are ``points + epsilon * normals``.
        ids: [N] integer ids of the points (default 0..N-1): a subset of a mesh's vertices
            passed with their vertex numbers gets the same samples as in the whole mesh.
    Returns:
        (ao [N] float32, std_error [N] float32).
    """
    import drjit as dr
    import mitsuba as mi
    check_settings(spp, sampler, replicates)
    pts = np.asarray(points, np.float32)
    nrm = np.asarray(normals, np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3 or nrm.shape != pts.shape:
        raise AomitsubaError(f"points and normals must both be [N,3], got {pts.shape} and {nrm.shape}")
    if ids is not None:
        ids = np.asarray(ids, np.uint32)
        if ids.shape != (len(pts),):
            raise AomitsubaError(f"ids must be [N] with N = {len(pts)}, got shape {ids.shape}")
    ao = np.empty(len(pts), np.float32)
    se = np.empty(len(pts), np.float32)
    seed_u = dr.opaque(mi.UInt32, seed & 0xFFFFFFFF)  # opaque: one compiled kernel for all seeds
    frame_u = dr.opaque(mi.UInt32, frame_key & 0xFFFFFFFF)
    step = max(1, MAX_WAVEFRONT // spp)
    for a in range(0, len(pts), step):
        b = min(len(pts), a + step)
        p = mi.Point3f(*(mi.Float(c) for c in pts[a:b].T))
        nn = mi.Vector3f(*(mi.Float(c) for c in nrm[a:b].T))
        idx = dr.arange(mi.UInt32, a, b) if ids is None else mi.UInt32(ids[a:b])
        key = hash_u32(seed_u, frame_u, idx)
        m, s = estimate(scene, p + nn * epsilon, nn, key, spp, sampler, replicates, max_distance)
        ao[a:b], se[a:b] = m.numpy(), s.numpy()
    return ao, se


def vertex_ao(vertices, normals, faces, spp: int, seed: int = 0, frame_key: int = 0,
              max_distance: float = math.inf, variant: str | None = None,
              sampler: str = DEFAULT_SAMPLER, replicates: int = DEFAULT_REPLICATES,
              epsilon: float | None = None, scene: VertexScene | None = None):
    """Per-vertex AO of one posed mesh, occluded by that mesh.

    Args:
        vertices: [V,3] posed positions.  normals: [V,3] unit vertex normals.
        faces: [T,3] triangles.
        spp: samples per vertex (a multiple of ``replicates``).
        seed, frame_key: randomization; the same (seed, frame_key) reproduces bit for bit.
        epsilon: ray offset (default ``mesh_epsilon(vertices)``).
        scene: reuse a :class:`VertexScene` of this topology (fast path across frames).
    Returns:
        (ao [V] float32, std_error [V] float32).
    """
    v = np.asarray(vertices, np.float32)
    if scene is None:
        scene = VertexScene(faces, len(v), variant)
    scene.set_vertices(v)
    eps = mesh_epsilon(v) if epsilon is None else float(epsilon)
    return point_ao(scene.scene, v, normals, spp, seed, frame_key, max_distance, sampler,
                    replicates, eps)
