"""Synthetic data for the model tests (no bake needed)."""

import numpy as np


def piecewise_linear(n_per=150, k=3, p=6, sub=2, v=40, sep=50.0, seed=0, noise=0.0):
    """Poses in k well-separated blobs, each in a sub-dim affine subspace; AO is a different
    linear function of the pose in each blob. Returns features [F,p], ao [F,v], blob [F],
    and a sampler(n, rng) -> (features, exact ao) for fresh poses of the same blobs."""
    rng = np.random.default_rng(seed)
    centers = rng.normal(size=(k, p))
    centers *= sep / np.linalg.norm(centers, axis=1, keepdims=True)
    bases = [np.linalg.qr(rng.normal(size=(p, sub)))[0] for _ in range(k)]
    bias = rng.uniform(0.3, 0.7, (k, v))
    slope = rng.uniform(-0.1, 0.1, (k, p, v))

    def sample(n, rng):
        blob = np.repeat(np.arange(k), n)
        u = rng.uniform(-1, 1, (n * k, sub))
        x = np.stack([centers[b] + bases[b] @ uu for b, uu in zip(blob, u)]).astype(np.float32)
        xd = x.astype(np.float64)
        ao = np.stack([bias[b] + (xd[i] - centers[b]) @ slope[b] for i, b in enumerate(blob)])
        return x, ao, blob

    x, ao, blob = sample(n_per, rng)
    ao = ao + noise * rng.normal(size=ao.shape)
    return x, ao.astype(np.float32), blob, sample


def smooth(f=600, p=8, v=300, seed=0, noise=0.01):
    """Poses on a curved 2-D manifold, AO a smooth nonlinear function of them plus noise;
    some vertices are constant. Returns features [F,p] f32, ao [F,v] f32, sequence [F]."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.normal(scale=0.05, size=(f, 2)), axis=0)        # random walk = "motion"
    a = rng.normal(size=(2, p // 2))
    ang = t @ a
    x = np.concatenate([np.cos(ang), np.sin(ang)], axis=1)
    w = rng.normal(size=(p, v)) / np.sqrt(p)
    ao = 0.5 + 0.3 * np.tanh(x @ w) + noise * rng.normal(size=(f, v))
    ao[:, : v // 10] = 1.0                                               # never occluded
    return x.astype(np.float32), np.clip(ao, 0, 1).astype(np.float32), np.arange(f) // (f // 6)
