"""An independent AO implementation, for cross-checking the bake: numpy + embreex.

Shares nothing with :mod:`aomitsuba.bake.ao` but the definition: its own random numbers
(numpy), tangent frames, cosine mapping (Malley: uniform disk lifted to the hemisphere) and
ray tracer (Embree through embreex, a dev dependency). Plain independent samples, so its
standard error is the binomial ``sqrt(p (1 - p) / (spp - 1))``.
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError


def embree_ao(vertices, faces, points, normals, spp: int, epsilon: float, seed: int = 0,
              batch: int = 1 << 22) -> tuple[np.ndarray, np.ndarray]:
    """AO at ``points`` [N,3] (unit ``normals`` [N,3]) occluded by the mesh (``vertices``
    [V,3], ``faces`` [T,3]): (ao [N] float64, std_error [N] float64)."""
    try:
        import embreex.mesh_construction as emc
        import embreex.rtcore_scene as ers
    except ImportError:
        raise AomitsubaError("the cross-check needs embreex (pip install embreex)") from None
    scene = ers.EmbreeScene()
    emc.TriangleMesh(scene, np.ascontiguousarray(vertices, np.float32),
                     np.ascontiguousarray(faces, np.int32))
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t = np.cross(helper, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    rng = np.random.default_rng(seed)
    visible = np.zeros(len(p))
    per = max(1, batch // spp)
    for a in range(0, len(p), per):
        sl = slice(a, min(len(p), a + per))
        k = sl.stop - sl.start
        u1, u2 = rng.random((k, spp)), rng.random((k, spp))
        r, phi = np.sqrt(u1), 2 * np.pi * u2
        x, y, z = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1 - u1))
        d = x[..., None] * t[sl, None] + y[..., None] * b[sl, None] + z[..., None] * n[sl, None]
        o = np.broadcast_to((p[sl] + epsilon * n[sl])[:, None], d.shape)
        occ = scene.run(np.ascontiguousarray(o.reshape(-1, 3), np.float32),
                        np.ascontiguousarray(d.reshape(-1, 3), np.float32), query="OCCLUDED")
        visible[sl] = (occ.reshape(k, spp) == -1).mean(axis=1)
    se = np.sqrt(visible * (1 - visible) / max(1, spp - 1))
    return visible, se


def compare(ao_a, se_a, ao_b, se_b) -> dict:
    """Agreement of two estimates [N] with standard errors [N]: the mean difference against
    its standard error, and the mean abs difference against what the combined noise predicts
    (``sqrt(2/pi) * mean(sqrt(se_a^2 + se_b^2))`` for Gaussian errors)."""
    d = np.asarray(ao_a, np.float64) - np.asarray(ao_b, np.float64)
    s = np.sqrt(np.asarray(se_a, np.float64) ** 2 + np.asarray(se_b, np.float64) ** 2)
    return {"n": int(d.size), "mean_difference": float(d.mean()),
            "mean_difference_std_error": float(np.sqrt(np.sum(s ** 2)) / d.size),
            "mean_abs_difference": float(np.abs(d).mean()),
            "mean_abs_difference_expected": float(np.sqrt(2 / np.pi) * s.mean()),
            "rms_difference": float(np.sqrt(np.mean(d ** 2))),
            "rms_difference_expected": float(np.sqrt(np.mean(s ** 2)))}
