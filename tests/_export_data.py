"""Small synthetic fits shared by the export tests (a real ClusteredAO, seconds to fit)."""

from functools import lru_cache

import numpy as np


def synthetic(frames=160, n_features=12, n_vertices=400, n_static=60, seed=0):
    """features [F,P], ao [F,V]: smooth nonlinear AO of a few pose directions, some
    vertices constant (static), values kept inside (0,1)."""
    rng = np.random.default_rng(seed)
    # poses from a few clumps, so k-means has structure to find
    centres = rng.normal(size=(4, n_features)) * 2
    x = centres[rng.integers(0, 4, frames)] + rng.normal(size=(frames, n_features)) * 0.6
    a = rng.normal(size=(n_features, 3))
    h = np.tanh(x @ a / 3)                                  # [F,3]
    mix = rng.normal(size=(3, n_vertices)) * 0.15
    base = rng.uniform(0.3, 0.8, n_vertices)
    ao = base + h @ mix + 0.05 * np.sin(h[:, :1] * 3) * rng.normal(size=n_vertices)
    ao[:, :n_static] = base[:n_static]
    return x.astype(np.float32), np.clip(ao, 0.02, 0.98).astype(np.float32)


@lru_cache(maxsize=None)
def fitted(n_clusters=4, n_dims=3, n_blend=3, seed=0, n_vertices=400):
    """(model, features, ao) for a fitted ClusteredAO on :func:`synthetic` data."""
    from aomitsuba.model import ClusteredAO
    x, ao = synthetic(seed=seed, n_vertices=n_vertices, n_static=n_vertices // 7)
    model = ClusteredAO(n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend, n_init=2).fit(x, ao)
    return model, x, ao


@lru_cache(maxsize=None)
def fitted_regional(n_regions=3, n_clusters=4, n_dims=3, n_blend=3, seed=0, n_vertices=400):
    """(model, features, ao) for a fitted RegionalAO on :func:`synthetic` data, vertex v in
    region 7 v mod n_regions (interleaved regions, each with some static vertices)."""
    from aomitsuba.model import RegionalAO
    x, ao = synthetic(seed=seed, n_vertices=n_vertices, n_static=n_vertices // 7)
    regions = (np.arange(n_vertices) * 7) % n_regions
    model = RegionalAO(regions=regions, n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend,
                       n_init=2).fit(x, ao)
    return model, x, ao


@lru_cache(maxsize=None)
def fitted_body_regions(character="procedural", n_clusters=5, n_dims=5):
    """(model, features, ao): a RegionalAO over the character's 14 body regions
    (:func:`aomitsuba.model.body_regions`), fitted on :func:`synthetic` data of its size."""
    from aomitsuba.character import load_character
    from aomitsuba.model import RegionalAO, body_regions
    ch = load_character(character)
    x, ao = synthetic(n_vertices=ch.n_vertices, n_static=ch.n_vertices // 7)
    model = RegionalAO(regions=body_regions(ch), n_clusters=n_clusters,
                       n_dims=n_dims, n_init=2).fit(x, ao)
    return model, x, ao
