"""Adaptive per-vertex sampling: spend rays where the AO is uncertain, to a target standard error.

Most skin vertices see an open sky (AO near 1, tiny variance) or sit in a fixed crease; only
vertices near contacts need many samples. A frame is baked in two stages:

1. **Pilot.** Every vertex gets ``min_spp`` samples (the same K-replicate Owen-scrambled
   Sobol' construction as a fixed bake, :func:`~aomitsuba.bake.estimator.estimate`) from a key stream
   of its own (``frame_key | PILOT_BIT``). Its replicate variance, averaged over the vertex's
   closed one-ring on the mesh (neighbouring vertices see nearly the same hemisphere, so the
   average has many more degrees of freedom than one vertex's K - 1), predicts the standard
   error at S samples as ``sqrt(var) * (min_spp / S) ** RATE[sampler]``: the Monte Carlo rate
   1/2 for independent samples; for the scrambled Sobol' nets 0.7, their measured rate on the
   body (mean abs error 64 -> 1024 spp and 256 -> 4096 spp, ``reports/bench_bake.md``).
2. **Final.** Each vertex is estimated again from **fresh** samples, with the fewest
   ``S = min_spp * 2^k <= max_spp`` whose predicted standard error is ``<= target_error``.
   These are exactly the samples a fixed bake at ``spp = S`` draws for that vertex (same seed,
   frame key and vertex number), so its AO and standard error are those of a fixed bake at
   its own sample count.

Why fresh samples. A vertex stopped by its own running estimate is biased: an open-sky
vertex whose first samples all escape reports standard error 0 and stops at AO = 1 exactly,
one that caught an occluder goes on -- stopped estimates lean towards the extremes. Here the
sample count depends only on pilot samples, which are independent of the final ones, so the
final estimate is unbiased given its count, and its replicate standard error is honest.
The pilot's rays are the price (``min_spp`` per vertex, counted in ``rays``).

Determinism: everything is a function of (seed, frame_key, vertex): the same seed gives the
same result whatever the chunking or worker count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import AomitsubaError, ParameterError
from . import ao as ao_mod
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER

RATE = {"sobol": 0.7, "independent": 0.5}  # standard error ~ spp ** -RATE (see module docstring)
PILOT_BIT = 1 << 31       # pilot key stream: frame_key | PILOT_BIT (frame keys stay below 2^31)
MAX_SAMPLE_COUNT = 32768  # per-vertex counts are stored as uint16


@dataclass(frozen=True)
class Adaptive:
    """Adaptive sampling settings: stop at ``target_error`` between ``min_spp`` and ``max_spp``."""

    target_error: float
    min_spp: int = 64
    max_spp: int = 8192

    def check(self, replicates: int) -> "Adaptive":
        """Raise AomitsubaError for impossible settings; returns self."""
        e = self.target_error
        if not (isinstance(e, (int, float)) and math.isfinite(e) and 0 < e < 0.5):
            raise ParameterError(f"target_error must be a number in (0, 0.5), got {e!r}")
        for name in ("min_spp", "max_spp"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        n = self.min_spp // replicates
        if self.min_spp % replicates or n & (n - 1):
            raise ParameterError(f"min_spp must be {replicates} (the replicates) times a power of two, "
                                 f"got {self.min_spp}")
        ratio = self.max_spp // self.min_spp
        if self.max_spp % self.min_spp or ratio & (ratio - 1):
            raise ParameterError(f"max_spp must be min_spp ({self.min_spp}) times a power of two, "
                                 f"got {self.max_spp}")
        if self.max_spp > MAX_SAMPLE_COUNT:
            raise ParameterError(f"max_spp must be at most {MAX_SAMPLE_COUNT}, got {self.max_spp}")
        return self

    @property
    def levels(self) -> tuple[int, ...]:
        """The sample counts a vertex can end with: min_spp, 2 min_spp, ..., max_spp."""
        out, s = [], self.min_spp
        while s <= self.max_spp:
            out.append(s)
            s *= 2
        return tuple(out)


def sampling(spp: int | None = None, target_error: float | None = None, min_spp: int = 64,
             max_spp: int = 8192) -> "int | Adaptive":
    """What a bake's ``spp`` argument takes from the options: ``spp`` (fixed) or, with
    ``target_error``, an :class:`Adaptive` (exactly one of the two)."""
    if (spp is None) == (target_error is None):
        raise AomitsubaError("give exactly one of --spp N (fixed samples per vertex) and "
                             "--target-error E (adaptive)")
    return int(spp) if target_error is None else Adaptive(float(target_error), int(min_spp), int(max_spp))


def scene_sampling(bake: dict, spp: int | None = None) -> "int | Adaptive":
    """A scene file's ``[bake]`` table (``bake.DEFAULT_BAKE`` keys) as :func:`sampling` takes
    it; ``spp`` (a command-line override) replaces the scene's sampling with a fixed count."""
    if spp:
        return int(spp)
    return sampling(bake["spp"], bake["target_error"], bake["min_spp"], bake["max_spp"])


def ring_average(faces: np.ndarray, n_vertices: int):
    """The [V,V] sparse operator averaging a per-vertex value over the closed one-ring
    (the vertex and its edge neighbours in ``faces`` [T,3])."""
    f = np.asarray(faces, np.int64)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0], np.arange(n_vertices)])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2], np.arange(n_vertices)])
    a = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices))
    a.data[:] = 1.0  # duplicates (edges shared by two faces) count once
    deg = np.asarray(a.sum(1)).ravel()
    return sp.diags(1.0 / deg) @ a


def allocate(pilot_se: np.ndarray, settings: Adaptive, average=None,
             sampler: str = DEFAULT_SAMPLER) -> np.ndarray:
    """[V] samples each vertex gets in the final stage, from its pilot standard error [V]
    (at ``min_spp``): the fewest level whose predicted standard error is <= the target."""
    var = np.asarray(pilot_se, np.float64) ** 2
    if average is not None:
        var = average @ var
    # sqrt(var) * 2^(-k * rate) <= E  <=>  k >= log2(var / E^2) / (2 rate)
    ratio = np.maximum(var / settings.target_error ** 2, 1.0)
    k = np.ceil(np.log2(ratio) / (2 * RATE[sampler]) - 1e-9)
    top = len(settings.levels) - 1
    return (settings.min_spp * 2 ** np.clip(k, 0, top)).astype(np.int64)


def adaptive_point_ao(scene, points, normals, settings: Adaptive, seed: int = 0, frame_key: int = 0,
                      max_distance: float = math.inf, sampler: str = DEFAULT_SAMPLER,
                      replicates: int = DEFAULT_REPLICATES, epsilon: float = 0.0,
                      average=None):
    """Adaptive AO at N points of a Mitsuba scene (the module docstring's two stages).

    Args:
        scene: mi.Scene.  points, normals: [N,3].
        settings: :class:`Adaptive`.
        average: optional [N,N] sparse operator applied to the pilot variance
            (:func:`ring_average` for mesh vertices); None: each point on its own.
    Returns:
        (ao [N] float32, std_error [N] float32, spp [N] int64 final samples per point,
        rays: int, all rays traced including the pilot's).
    """
    settings.check(replicates)
    if not 0 <= frame_key < PILOT_BIT:
        raise AomitsubaError(f"frame_key must be in [0, 2^31) for adaptive sampling, got {frame_key}")
    n = len(points)
    ids = np.arange(n)
    common = dict(max_distance=max_distance, sampler=sampler, replicates=replicates, epsilon=epsilon)
    _, pilot_se = ao_mod.point_ao(scene, points, normals, settings.min_spp, seed,
                                  frame_key | PILOT_BIT, **common)
    spp = allocate(pilot_se, settings, average, sampler)
    ao = np.empty(n, np.float32)
    se = np.empty(n, np.float32)
    for s in np.unique(spp):
        sel = ids[spp == s]
        ao[sel], se[sel] = ao_mod.point_ao(scene, points[sel], normals[sel], int(s), seed, frame_key,
                                           ids=sel, **common)
    return ao, se, spp, int(n * settings.min_spp + spp.sum())


def adaptive_vertex_ao(vertices, normals, faces, settings: Adaptive, seed: int = 0, frame_key: int = 0,
                       max_distance: float = math.inf, variant: str | None = None,
                       sampler: str = DEFAULT_SAMPLER, replicates: int = DEFAULT_REPLICATES,
                       epsilon: float | None = None, scene: ao_mod.VertexScene | None = None,
                       average=None):
    """Per-vertex adaptive AO of one posed mesh (as :func:`~aomitsuba.bake.ao.vertex_ao`).

    ``average``: the mesh's :func:`ring_average` (built from ``faces`` when None; pass it to
    reuse across frames). Returns (ao [V], std_error [V], spp [V], rays).
    """
    v = np.asarray(vertices, np.float32)
    if scene is None:
        scene = ao_mod.VertexScene(faces, len(v), variant)
    scene.set_vertices(v)
    if average is None:
        average = ring_average(faces, len(v))
    eps = ao_mod.mesh_epsilon(v) if epsilon is None else float(epsilon)
    return adaptive_point_ao(scene.scene, v, np.asarray(normals, np.float32), settings, seed, frame_key,
                             max_distance, sampler, replicates, eps, average)
