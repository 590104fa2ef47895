"""Random keys and sample points of the AO estimator (Dr.Jit, current Mitsuba variant).

The ``spp`` samples of a point are ``replicates`` (K) independent randomized point sets of
``n = spp/K`` samples each (:func:`sample_2d`). ``sampler="sobol"`` (default): the first n points
of the 2D Sobol' sequence (van der Corput x, the Pascal-matrix second dimension), Owen-scrambled
(nested uniform scrambling, the random flips drawn from a hash of the point's key, the replicate
and the digit prefix); for n a power of two this is a (0,m,2)-net, stratified in every elementary
interval. ``sampler="independent"``: plain uniform samples (for comparison). The key of a point
is a hash (:func:`hash_u32`) of (seed, frame_key, vertex) in the bake and of (seed, pixel ray) in
the integrator, so every vertex and frame gets its own randomization and the same seed
reproduces bit for bit. :func:`cosine_direction` maps a sample to a cosine-distributed direction.

:func:`check_settings` is the one check of spp / sampler / replicates (spp a positive multiple
of K >= 2, which the standard error of :func:`aomitsuba.bake.estimator.estimate` needs).
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import AomitsubaError

SAMPLERS = ("sobol", "independent")
DEFAULT_SAMPLER = "sobol"
DEFAULT_REPLICATES = 4


MAX_SPP = 1 << 20          # samples per vertex of one bake: ~1e-4 standard error, hours per frame
MAX_REPLICATES = 1024
MAX_SEED = 2**32 - 1       # sample keys hash the seed as an unsigned 32-bit integer


def check_seed(seed) -> int:
    """``seed`` as an int in [0, 2**32 - 1]; AomitsubaError otherwise (a negative or larger seed
    would wrap around and silently repeat another seed's samples)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise AomitsubaError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)


def check_settings(spp: int, sampler: str, replicates: int) -> None:
    """Raise AomitsubaError for impossible sampling settings (spp at most ``MAX_SPP``,
    replicates in [2, ``MAX_REPLICATES``])."""
    if sampler not in SAMPLERS:
        raise AomitsubaError(f"unknown sampler {sampler!r} (choose from {', '.join(SAMPLERS)})")
    if not 2 <= replicates <= MAX_REPLICATES:
        raise AomitsubaError(f"replicates must be in [2, {MAX_REPLICATES}] (2 for a standard error), "
                             f"got {replicates}")
    if spp <= 0 or spp % replicates:
        raise AomitsubaError(f"spp must be a positive multiple of {replicates} (the replicates), got {spp}")
    if spp > MAX_SPP:
        raise AomitsubaError(f"spp must be at most {MAX_SPP}, got {spp}")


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
