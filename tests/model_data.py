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



def cycles(n_seq=10, n_frames=80, latent=2, style=20, v=40, seed=0, jitter=0.05):
    """Animation-like data: each sequence one densely sampled cycle of a 2-D latent motion
    (random phase and amplitudes) plus ``style`` features that are nearly constant within a
    sequence and differ between sequences; AO a nonlinear function of the latent only.
    Neighbouring frames are near-duplicates, and the style features can explain
    per-sequence residuals spuriously (what overfits unseen sequences).
    Returns features [F,latent+style] f32, ao [F,v] f32, sequence [F]."""
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(latent, v))
    xs, aos = [], []
    for _ in range(n_seq):
        t = np.linspace(0, 2 * np.pi, n_frames) + rng.uniform(0, 2 * np.pi)
        amp = rng.uniform(0.5, 1.5, latent)
        lat = amp * np.stack([np.sin(t * (i + 1)) for i in range(latent)], 1)
        sty = rng.normal(size=style) + jitter * rng.normal(size=(n_frames, style))
        xs.append(np.concatenate([lat, sty], 1))
        aos.append(0.5 + 0.3 * np.tanh(lat @ w) + 0.002 * rng.normal(size=(n_frames, v)))
    seq = np.repeat(np.arange(n_seq), n_frames)
    return np.concatenate(xs).astype(np.float32), np.concatenate(aos).astype(np.float32), seq
