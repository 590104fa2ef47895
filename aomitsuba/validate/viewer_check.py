"""The web viewer checked against the project's own raster: the browser's AO-only frame of a
viewer folder (:mod:`aomitsuba.export.viewer`, shot mode) against :mod:`.raster`'s float render
of the same frame, camera, skin and AO values, after the same sRGB step. Used by the viewer's
tests and ``scripts/bench_viewer.py``; the browser is :class:`aomitsuba.export.cdp.Browser`.
"""

from __future__ import annotations

import base64

import numpy as np

from ..export import animation as an
from ..export import gltf, viewer
from .metrics import interior
from .raster import Rasterizer
from .srgb import to_srgb

READY = "window.aomitsuba && (window.aomitsuba.ready || window.aomitsuba.error)"
#: the AO-only screenshot's mean |browser - raster| (sRGB, 0..1, interior pixels) may reach:
#: 8-bit rounding of the browser's output alone is uniform on +-0.5/255 (mean 1/1020 = 0.001);
#: the rest is float32 evaluation order (GPU vs numpy, ~1e-6) and the few interior pixels
#: where the two rasterizers resolve a self-occluding fold differently (measured: 0.0010-0.0013
#: over the models and encodings of tests/test_viewer.py and the demo's proxy model). 0.003 is
#: three times that rounding floor: a wrong camera, pose, frame or AO value moves it to 0.02+.
MAE_BOUND = 0.003


def shot(browser, folder, frame: int, view: str = "ao") -> np.ndarray:
    """The viewer's rendering of ``frame`` in shot mode: [H,W,4] uint8, row 0 at the top."""
    browser.open((folder / "index.html").as_uri() + f"?frame={frame}&view={view}&shot=1")
    browser.wait_for(READY, timeout=120)
    err = browser.evaluate("window.aomitsuba.error")
    assert err is None, err
    w, h = browser.evaluate("[window.aomitsuba.width, window.aomitsuba.height]")
    px = np.frombuffer(base64.b64decode(browser.evaluate("window.aomitsuba.pixels")), np.uint8)
    return px.reshape(h, w, 4)[::-1]


def reference(folder, motion_path, frames: str | None, frame: int, ch, values=None) -> dict:
    """The project's raster (validate.raster, float) of ``frame`` with the same camera, the
    glb's skinning (4 influences) and the AO the glb's model predicts (or ``values`` [V]):
    sRGB [H,W] and mask."""
    m = gltf.read_glb(folder / "character.glb")
    vm = viewer.load_view_motion(motion_path, ch, frames)
    if vm.features is None and m.input_kind == "pose":
        vm.features = viewer.pose_features_of(m, motion_path, vm.rows)
    anim = an.character_animation(ch, vm.local_rotations, vm.root_translation, vm.fps,
                                  local_translations=vm.local_translations)
    verts = an.skin_keyframes(ch, anim) @ an.Z_UP_TO_Y_UP                                   # Z up
    cam = viewer.camera_at(viewer.default_camera(verts), viewer.follow_offsets(vm.root_translation)[frame])
    ao = m.predict(viewer.model_inputs(m, ch, vm)[frame:frame + 1])[0] if values is None else values
    img = Rasterizer(cam.width, cam.height, "float").render(verts[frame], ch.faces, cam, values=ao)
    return {"srgb": to_srgb(img.rgb[..., 0]), "mask": img.mask, "ao": ao, "vertices": verts[frame]}


def compare(pixels: np.ndarray, ref: dict) -> dict:
    """MAE (sRGB 0..1) over the raster's interior pixels, and silhouette agreement."""
    got = pixels[..., 0] / 255.0
    m = interior(ref["mask"])
    return {"mae": float(np.abs(got - ref["srgb"])[m].mean()), "pixels": int(m.sum()),
            "silhouette": float(((pixels[..., 0] > 0) == ref["mask"]).mean()),
            "grey": bool((pixels[..., 0] == pixels[..., 1]).all() and (pixels[..., 1] == pixels[..., 2]).all())}
