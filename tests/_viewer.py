"""Helpers of the web viewer tests: small models on the procedural character, the browser's
AO-only frame against the project's own raster of the same frame, camera and AO values."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from aomitsuba.export.cdp import serve  # noqa: F401  (the tests serve folders with it)
from aomitsuba.validate import viewer_check
from aomitsuba.validate.viewer_check import MAE_BOUND, READY, compare, shot  # noqa: F401


@lru_cache(maxsize=None)
def character():
    from aomitsuba.character import load_character
    return load_character("procedural")


@lru_cache(maxsize=None)
def motion():
    from aomitsuba.motion.synth import synthesize
    return synthesize(frames=48, seed=2)


def fake_ao(x: np.ndarray, n_vertices: int) -> np.ndarray:
    """A smooth, pose-dependent stand-in AO [F,V] (the tests need the shader's values, not a
    physical AO; the baked dataset's ground truth covers that)."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=(x.shape[1], n_vertices)) * 0.3 / np.sqrt(x.shape[1])
    return np.clip(0.55 + 0.4 * np.tanh(x @ w), 0, 1).astype(np.float32)


@lru_cache(maxsize=None)
def model(kind: str):
    """A small fitted model of ``kind`` ("clustered", "nearest", "regional", "proxy") for the character."""
    from aomitsuba.motion.features import pose_features
    ch, m = character(), motion()
    meta = {"character": ch.name, "character_hash": ch.content_hash}
    if kind == "proxy":
        from aomitsuba.model import ProxyAO
        from aomitsuba.model.spheres import ProxyRig, skin_inputs
        x = skin_inputs(ch, m)
        out = ProxyAO(ProxyRig.of(ch, vertices_per_sphere=300)).fit(x, fake_ao(x, ch.n_vertices))
    else:
        from aomitsuba.model import ClusteredAO, NearestClusterAO, RegionalAO, body_regions
        x = pose_features(m)
        if kind == "nearest":                  # a baseline: one cluster blended (m = 1)
            out = NearestClusterAO(n_clusters=3)
        elif kind == "regional":
            out = RegionalAO(regions=body_regions(ch), n_clusters=3, n_dims=2,
                             n_init=1)
        else:
            out = ClusteredAO(n_clusters=3, n_dims=3, n_init=2)
        out.fit(x, fake_ao(x, ch.n_vertices))
    out.meta_ = meta
    return out


@lru_cache(maxsize=None)
def makehuman_proxy(ch):
    """A proxy-sphere model on MakeHuman (the family the demo's --auto picks; fewer spheres
    than the demo's 95 to keep the fit short), on :func:`fake_ao` of the motion."""
    from aomitsuba.model import ProxyAO
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    x = skin_inputs(ch, motion())
    out = ProxyAO(ProxyRig.of(ch, vertices_per_sphere=400)).fit(x, fake_ao(x, ch.n_vertices))
    out.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
    return out


def bake_dataset(path):
    """A 6-frame bake of the motion's first frames (16 spp): ground truth for the GT views."""
    from aomitsuba.bake.bake import bake
    bake(character(), [motion()], path, spp=16, frames="0:6", chunk_frames=6)
    return path


def reference(folder, motion_path, frames, frame: int, ch=None, values=None) -> dict:
    """:func:`aomitsuba.validate.viewer_check.reference`, on the test character by default."""
    return viewer_check.reference(folder, motion_path, frames, frame, ch or character(), values)


