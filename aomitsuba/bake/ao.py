"""The one ambient-occlusion estimator: per-vertex bake and the Mitsuba ``"ao"`` integrator.

AO(p, n) = (1/pi) * integral over the hemisphere around n of V(p, w) cos(n, w) dw, in [0,1].
With cosine-weighted directions the integrand is the visibility V itself (0 or 1), so each
sample is a Bernoulli draw and the estimate is the visible fraction.

Sampling. The ``spp`` samples of a point are ``replicates`` (K) independent randomized point
sets of ``n = spp/K`` samples each. ``sampler="sobol"`` (default): the first n points of the 2D
Sobol' sequence (van der Corput x, the Pascal-matrix second dimension), Owen-scrambled (nested
uniform scrambling, the random flips drawn from a hash of the point's key, the replicate and the
digit prefix); for n a power of two this is a (0,m,2)-net, stratified in every elementary
interval. ``sampler="independent"``: plain uniform samples (for comparison). The key of a point
is a hash of (seed, frame_key, vertex) in the bake and of (seed, pixel ray) in the integrator, so
every vertex and frame gets its own randomization and the same seed reproduces bit for bit.

Standard error. The K replicate means are independent and unbiased, so the standard error of
their mean is ``std(replicate means, ddof=1) / sqrt(K)`` -- honest for the scrambled estimator,
whose own variance is far below the ``p(1-p)/spp`` of independent samples. The price: K nets of
n points stratify a little worse than one net of spp points (measured in reports/bench_bake.md).

Rays start at ``p + epsilon * n`` with ``epsilon = EPSILON_SCALE * bbox diagonal`` (no self-hits
on the triangles around p) and are tested with ``scene.ray_test`` up to ``max_distance``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import AomitsubaError

SAMPLERS = ("sobol", "independent")
DEFAULT_SAMPLER = "sobol"
DEFAULT_REPLICATES = 4
EPSILON_SCALE = 1e-4  # ray offset as a fraction of the mesh's bounding-box diagonal
_MAX_WAVEFRONT = 1 << 24  # rays per kernel launch (64 MB of per-ray results)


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


# -- sampling (Dr.Jit, current variant) ----------------------------------------------------

def _fmix(x):
    """32-bit avalanche finalizer (MurmurHash3's): every input bit flips each output bit ~1/2."""
    x ^= x >> 16
    x *= 0x85EBCA6B
    x ^= x >> 13
    x *= 0xC2B2AE35
    x ^= x >> 16
    return x


def hash_u32(*keys):
    """Hash any number of UInt32 arrays / ints into one well-mixed UInt32 array."""
    import mitsuba as mi
    h = mi.UInt32(0x9E3779B9)
    for k in keys:
        h = _fmix(h ^ (mi.UInt32(k) + 0x7F4A7C15 + (h << 6) + (h >> 2)))
    return h


def _to_unit(x):
    """UInt32 -> Float in [0,1) from the top 24 bits (exactly representable)."""
    import mitsuba as mi
    return mi.Float(x >> 8) * (1.0 / (1 << 24))


def _log2_ceil(n: int) -> int:
    return max(0, (n - 1).bit_length())


@functools.lru_cache(maxsize=None)
def sobol_net(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first n points of the 2D Sobol' sequence, 32-bit fixed point, in Morton order.

    Dimension 0 is the bit-reversed index (van der Corput), dimension 1 uses the Pascal
    matrix mod 2 (direction numbers v_b = v_(b-1) xor v_(b-1) >> 1). The points are listed in
    the Morton (Z) order of their coordinates, so consecutive samples of a vertex point in
    nearby directions: coherent rays trace ~1.3x faster. Owen scrambling maps dyadic intervals
    onto dyadic intervals, so that locality survives the scramble.

    Returns:
        (x [n] uint32, y [n] uint32).
    """
    m = _log2_ceil(n)
    i = np.arange(n, dtype=np.uint64)
    x = np.zeros(n, np.uint64)
    y = np.zeros(n, np.uint64)
    v = 1 << 31
    for b in range(m):
        bit = (i >> np.uint64(b)) & np.uint64(1)
        x |= bit << np.uint64(31 - b)
        y ^= bit * np.uint64(v)
        v ^= v >> 1
    order = np.argsort(_morton(x >> np.uint64(16), y >> np.uint64(16)), kind="stable")
    return x[order].astype(np.uint32), y[order].astype(np.uint32)


def _morton(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Interleave the bits of two [n] 16-bit integer arrays (x in the even bits)."""
    code = np.zeros(len(x), np.uint64)
    for b in range(16):
        code |= ((x >> np.uint64(b)) & np.uint64(1)) << np.uint64(2 * b)
        code |= ((y >> np.uint64(b)) & np.uint64(1)) << np.uint64(2 * b + 1)
    return code


def _owen(x, key, m: int):
    """Nested uniform scramble of the top ``m`` bits of ``x``; lower bits uniform random.

    Digit b (from the top) is flipped by a coin drawn from (key, b, the b digits above it), so
    points sharing a prefix are permuted together (Owen 1995); below depth m every point is alone
    in its interval and a uniform random position inside it is the same distribution.
    """
    import mitsuba as mi
    out = mi.UInt32(x)
    for b in range(m):
        # (b, prefix) as one word: the b-digit prefix under a leading marker bit, so the
        # coins of different depths never share a hash input (one mix per digit).
        node = ((x >> (32 - b)) if b else mi.UInt32(0)) | (1 << b)
        out ^= (_fmix(key ^ (node * 0x9E3779B1)) >> 31) << (31 - b)
    high = ((x >> (32 - m)) if m else mi.UInt32(0)) | (1 << m)
    low = _fmix(_fmix(key ^ (high * 0x9E3779B1)) + 0x632BE5AB)
    if not m:
        return low
    return (out & ((0xFFFFFFFF << (32 - m)) & 0xFFFFFFFF)) | (low >> m)


def sample_2d(sampler: str, j, n: int, key):
    """The j-th of a point's samples (j < K*n): sample ``j % n`` of replicate ``j // n``.

    Args:
        sampler: "sobol" or "independent".
        j: [N] UInt32 sample index.
        n: samples per replicate.
        key: [N] UInt32 per-point key (hash of seed, frame, vertex / pixel).
    Returns:
        [N] Point2f in [0,1)^2.
    """
    import drjit as dr
    import mitsuba as mi
    r, i = j // n, j % n
    rkey = hash_u32(key, r)
    if sampler == "independent":
        return mi.Point2f(_to_unit(hash_u32(rkey, i, 0)), _to_unit(hash_u32(rkey, i, 1)))
    if sampler == "sobol":
        tx, ty = sobol_net(n)
        x = dr.gather(mi.UInt32, mi.UInt32(tx), i)
        y = dr.gather(mi.UInt32, mi.UInt32(ty), i)
        m = _log2_ceil(n)
        return mi.Point2f(_to_unit(_owen(x, hash_u32(rkey, 0), m)), _to_unit(_owen(y, hash_u32(rkey, 1), m)))
    raise AomitsubaError(f"unknown sampler {sampler!r} (choose from {', '.join(SAMPLERS)})")


def cosine_direction(u, normal):
    """[N] Point2f, [N] unit Vector3f -> [N] cosine-distributed directions around ``normal``."""
    import mitsuba as mi
    return mi.Frame3f(normal).to_world(mi.warp.square_to_cosine_hemisphere(u))


def visible(scene, origin, direction, max_distance: float, active=True):
    """[N] Bool: the ray leaves without hitting anything within ``max_distance``."""
    import mitsuba as mi
    if math.isfinite(max_distance):
        ray = mi.Ray3f(origin, direction, mi.Float(max_distance), mi.Float(0.0), mi.Color0f())
    else:
        ray = mi.Ray3f(origin, direction)
    return ~scene.ray_test(ray, active)


def estimate(scene, origin, normal, key, spp: int, sampler: str, replicates: int,
             max_distance: float, active=True):
    """AO and its standard error at N points (the shared core of bake and integrator).

    As few wavefronts as the ray budget allows (all K replicates in one launch for a mesh;
    one replicate per launch for a large image), point-major (a point's samples are adjacent
    lanes, each replicate in the net's Morton order, for coherent tracing); visible counts are
    summed per replicate and point with block reductions.

    Args:
        origin: [N] Point3f ray origins (already offset along the normal).
        normal: [N] unit Vector3f.
        key: [N] UInt32 per-point randomization key.
        active: [N] Bool, points to estimate (others trace nothing and read 0).
    Returns:
        (ao [N] Float, std_error [N] Float).
    """
    import drjit as dr
    import mitsuba as mi
    n, k = spp // replicates, replicates
    width = dr.width((origin, normal, key, active))
    group = max(1, min(k, _MAX_WAVEFRONT // max(1, width * n)))  # replicates per launch
    total = dr.zeros(mi.Float, width)
    sq = dr.zeros(mi.Float, width)
    for r0 in range(0, k, group):  # few launches; each bounded to ~_MAX_WAVEFRONT rays
        g = min(group, k - r0)
        o, d, act = replicate_rays(origin, normal, key, active, n, r0, g, sampler)
        hit = visible(scene, o, d, max_distance, act) & act
        rep = dr.block_sum(dr.select(hit, 1.0, 0.0), n) * (1.0 / n)  # [N*g] replicate means
        total += dr.block_sum(rep, g) if g > 1 else rep
        sq += dr.block_sum(rep * rep, g) if g > 1 else rep * rep
        dr.eval(total, sq)
    ao = total * (1.0 / k)
    var_rep = dr.maximum(sq - k * ao * ao, 0.0) * (1.0 / (k - 1))  # unbiased, one replicate
    return ao, dr.sqrt(var_rep * (1.0 / k))


def replicate_rays(origin, normal, key, active, n: int, r0: int, g: int, sampler: str):
    """The rays of replicates r0 .. r0+g-1 of N points, point-major (a point's g*n samples are
    adjacent lanes): (origins, directions, active), each [N*g*n]."""
    import drjit as dr
    import mitsuba as mi
    width = dr.width((origin, normal, key, active))
    lane = dr.arange(mi.UInt32, width * g * n)
    point, i = lane // (g * n), lane % (g * n)

    def spread(dtype, x):  # [N] (or [1], broadcast) -> [N*g*n]
        return dr.gather(dtype, x, point if dr.width(x) == width else point * 0)

    o = mi.Point3f(*(spread(mi.Float, c) for c in origin))
    nrm = mi.Vector3f(*(spread(mi.Float, c) for c in normal))
    act = spread(mi.Bool, mi.Bool(active)) if not isinstance(active, bool) else mi.Bool(active)
    j = i + dr.opaque(mi.UInt32, r0 * n)  # opaque: one kernel for every group
    u = sample_2d(sampler, j, n, spread(mi.UInt32, mi.UInt32(key)))
    return o, cosine_direction(u, nrm), act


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
    step = max(1, _MAX_WAVEFRONT // spp)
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


def check_settings(spp: int, sampler: str, replicates: int) -> None:
    """Raise AomitsubaError for impossible sampling settings."""
    if sampler not in SAMPLERS:
        raise AomitsubaError(f"unknown sampler {sampler!r} (choose from {', '.join(SAMPLERS)})")
    if replicates < 2:
        raise AomitsubaError(f"replicates must be >= 2 for a standard error, got {replicates}")
    if spp <= 0 or spp % replicates:
        raise AomitsubaError(f"spp must be a positive multiple of {replicates} (the replicates), got {spp}")


# -- Mitsuba integrator ---------------------------------------------------------------------

_REGISTERED: set[str] = set()


def register_integrator() -> None:
    """Register the ``"ao"`` integrator for the current variant (idempotent).

    Scene dict / XML use: ``{"type": "ao", "samples": 256, "max_distance": 0.5}``
    (``sample_count`` is accepted for ``samples``; optional ``sampler``, ``replicates``,
    ``seed``, ``epsilon``). The radiance is AO (grey), alpha is 1 on the surface and 0 on the
    background; AOV ``std_error`` carries the per-sample standard error.
    """
    import mitsuba as mi
    variant = mi.variant()
    if variant is None or variant in _REGISTERED:
        return
    cls = _integrator_class()
    mi.register_integrator("ao", lambda props: cls(props))
    _REGISTERED.add(variant)


def _integrator_class():
    """The integrator class for the current variant (Mitsuba classes are per variant)."""
    import drjit as dr
    import mitsuba as mi

    class AOIntegrator(mi.SamplingIntegrator):
        def __init__(self, props):
            super().__init__(props)
            spp = props.get("samples", props.get("sample_count", 64))
            self.spp = int(spp)
            self.sampler = str(props.get("sampler", DEFAULT_SAMPLER))
            self.replicates = int(props.get("replicates", DEFAULT_REPLICATES))
            self.seed = int(props.get("seed", 0))
            self.max_distance = float(props.get("max_distance", math.inf))
            self.epsilon = props.get("epsilon", None)
            check_settings(self.spp, self.sampler, self.replicates)

        def aov_names(self):
            return ["std_error"]

        def sample(self, scene, sampler, ray, medium=None, active=True):
            si = scene.ray_intersect(mi.Ray3f(ray), active)
            hit = active & si.is_valid()
            # Shading normal: the interpolated vertex normals where the mesh has them (the
            # normals of the vertex bake). Flipped only on back faces (geometric normal away
            # from the viewer), not where an interpolated normal merely grazes a silhouette.
            n = si.sh_frame.n
            n = dr.select(dr.dot(si.n, ray.d) > 0, -n, n)
            eps = self.epsilon if self.epsilon is not None else EPSILON_SCALE * dr.norm(scene.bbox().extents())
            # Per-sample key from the primary ray (distinct per pixel for perspective and
            # orthographic cameras alike) and the sampler (distinct per camera sample).
            bits = [dr.reinterpret_array(mi.UInt32, mi.Float(c))
                    for c in (*ray.o, *ray.d, sampler.next_1d(active))]
            key = hash_u32(dr.opaque(mi.UInt32, self.seed & 0xFFFFFFFF), *bits)
            ao, se = estimate(scene, si.p + n * eps, n, key, self.spp, self.sampler,
                              self.replicates, self.max_distance, active=hit)
            ao = dr.select(hit, ao, 0.0)
            return mi.Spectrum(ao), hit, [dr.select(hit, se, 0.0)]

        def to_string(self):
            return f"AOIntegrator[samples={self.spp}, sampler={self.sampler}, max_distance={self.max_distance}]"

    return AOIntegrator
