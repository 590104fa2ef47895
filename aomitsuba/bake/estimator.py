"""The one ambient-occlusion estimator, shared by the vertex bake and the ``"ao"`` integrator.

AO(p, n) = (1/pi) * integral over the hemisphere around n of V(p, w) cos(n, w) dw, in [0,1].
With cosine-weighted directions the integrand is the visibility V itself (0 or 1), so each
sample is a Bernoulli draw and the estimate is the visible fraction. The samples are K
independent randomized point sets (replicates) of ``spp/K`` samples each
(:mod:`aomitsuba.bake.sampling`).

Standard error. The K replicate means are independent and unbiased, so the standard error of
their mean is ``std(replicate means, ddof=1) / sqrt(K)`` -- honest for the scrambled estimator,
whose own variance is far below the ``p(1-p)/spp`` of independent samples. The price: K nets of
n points stratify a little worse than one net of spp points (measured in reports/bench_bake.md).

Rays start at ``p + epsilon * n`` with ``epsilon = EPSILON_SCALE * bbox diagonal`` (no self-hits
on the triangles around p; :func:`aomitsuba.bake.ao.mesh_epsilon`) and are tested with
``scene.ray_test`` up to ``max_distance``. Callers pass origins already offset.
"""

from __future__ import annotations

import math

from .sampling import cosine_direction, sample_2d

EPSILON_SCALE = 1e-4  # ray offset as a fraction of the mesh's bounding-box diagonal
MAX_WAVEFRONT = 1 << 24  # rays per kernel launch (64 MB of per-ray results)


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
    group = max(1, min(k, MAX_WAVEFRONT // max(1, width * n)))  # replicates per launch
    total = dr.zeros(mi.Float, width)
    sq = dr.zeros(mi.Float, width)
    for r0 in range(0, k, group):  # few launches; each bounded to ~MAX_WAVEFRONT rays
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
