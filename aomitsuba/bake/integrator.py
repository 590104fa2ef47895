"""The Mitsuba ``"ao"`` integrator: per-pixel AO with :func:`aomitsuba.bake.estimator.estimate`.

Registered for the current variant by :func:`register_integrator` (which
:func:`aomitsuba.bake.ao.resolve_variant` calls), so a scene dict or XML can use
``{"type": "ao", ...}``. A pixel's AO is estimated at the surface point its camera ray hits,
by the same estimator as a vertex's (shading normal, ray offset ``epsilon``, default
``EPSILON_SCALE`` times the scene's bounding-box diagonal), its key a hash of the seed, the
primary ray and the camera sample.
"""

from __future__ import annotations

import math

from .estimator import EPSILON_SCALE, estimate
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER, check_settings, hash_u32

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
