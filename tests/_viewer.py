"""Helpers of the web viewer tests: small models on the procedural character, the browser's
AO-only frame against the project's own raster of the same frame, camera and AO values."""

from __future__ import annotations

import base64
import functools
import http.server
import threading
from contextlib import contextmanager
from functools import lru_cache

import numpy as np

READY = "window.aomitsuba && (window.aomitsuba.ready || window.aomitsuba.error)"
#: the AO-only screenshot's mean |browser - raster| (sRGB, 0..1, interior pixels) may reach:
#: 8-bit rounding of the browser's output alone is uniform on +-0.5/255 (mean 1/1020 = 0.001);
#: the rest is float32 evaluation order (GPU vs numpy, ~1e-6) and the few interior pixels
#: where the two rasterizers resolve a self-occluding fold differently (measured: 0.0010-0.0013
#: over the models and encodings of tests/test_viewer.py and the demo's proxy model). 0.003 is
#: three times that rounding floor: a wrong camera, pose, frame or AO value moves it to 0.02+.
MAE_BOUND = 0.003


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
            out = RegionalAO(regions=body_regions(ch.weights, ch.skeleton.names), n_clusters=3, n_dims=2,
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


def shot(browser, folder, frame: int, view: str = "ao") -> np.ndarray:
    """The viewer's rendering of ``frame`` in shot mode: [H,W,4] uint8, row 0 at the top."""
    browser.open((folder / "index.html").as_uri() + f"?frame={frame}&view={view}&shot=1")
    browser.wait_for(READY, timeout=120)
    err = browser.evaluate("window.aomitsuba.error")
    assert err is None, err
    w, h = browser.evaluate("[window.aomitsuba.width, window.aomitsuba.height]")
    px = np.frombuffer(base64.b64decode(browser.evaluate("window.aomitsuba.pixels")), np.uint8)
    return px.reshape(h, w, 4)[::-1]


def reference(folder, motion_path, frames: str | None, frame: int, ch=None, values=None) -> dict:
    """The project's raster (validate.raster, float) of ``frame`` with the same camera, the
    glb's skinning (4 influences) and the AO the glb's model predicts (or ``values`` [V]):
    sRGB [H,W] and mask."""
    from aomitsuba.export import animation as an
    from aomitsuba.export import gltf, viewer
    from aomitsuba.validate.raster import Rasterizer
    from aomitsuba.validate.srgb import to_srgb
    ch = ch or character()
    m = gltf.read_glb(folder / "character.glb")
    vm = viewer.load_view_motion(motion_path, ch, frames)
    if vm.features is None and not hasattr(m, "rig"):
        vm.features = viewer._pose_features(m, motion_path, vm.rows)
    anim = an.character_animation(ch, vm.local_rotations, vm.root_translation, vm.fps,
                                  local_translations=vm.local_translations)
    verts = an.skin_keyframes(ch, anim) @ an._C                                   # Z up
    cam = viewer.camera_at(viewer.default_camera(verts), viewer.follow_offsets(vm.root_translation)[frame])
    ao = m.predict(viewer.model_inputs(m, ch, vm)[frame:frame + 1])[0] if values is None else values
    img = Rasterizer(cam.width, cam.height, "float").render(verts[frame], ch.faces, cam, values=ao)
    return {"srgb": to_srgb(img.rgb[..., 0]), "mask": img.mask, "ao": ao, "vertices": verts[frame]}


def compare(pixels: np.ndarray, ref: dict) -> dict:
    """MAE (sRGB 0..1) over the raster's interior pixels, and silhouette agreement."""
    from aomitsuba.validate.metrics import interior
    got = pixels[..., 0] / 255.0
    m = interior(ref["mask"])
    return {"mae": float(np.abs(got - ref["srgb"])[m].mean()), "pixels": int(m.sum()),
            "silhouette": float(((pixels[..., 0] > 0) == ref["mask"]).mean()),
            "grey": bool((pixels[..., 0] == pixels[..., 1]).all() and (pixels[..., 1] == pixels[..., 2]).all())}


@contextmanager
def serve(folder):
    """A static HTTP server of ``folder`` on 127.0.0.1 (a user's web server); yields its URL."""
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *a):
            pass
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder)))
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
