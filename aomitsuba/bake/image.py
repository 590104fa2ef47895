"""Reference AO images: Mitsuba renders of the skinned character with the ``"ao"`` integrator.

Each pixel's primary ray goes through the pixel centre (stratified sampler, no jitter, box
filter: no antialiasing, so a pixel is one surface point), and AO is estimated there exactly as
for a vertex (:func:`aomitsuba.bake.estimator.estimate`, shading normal = interpolated skinned vertex
normals, the same epsilon as the vertex bake).

Files: ``write_ao_exr`` writes a float32 EXR with channels ``Y`` (AO; NaN on the background),
``A`` (alpha: 1 on the character, 0 on the background) and ``std_error``; ``write_ao_png`` an
8-bit grey+alpha preview, grey = round(255 * AO) (linear, not sRGB-encoded), background
transparent.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import AomitsubaError, file_error
from ..motion.retarget import skin
from . import ao as ao_mod
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER, check_settings


def mesh_scene(vertices, normals, faces, camera):
    """(mi.Scene of the mesh with its vertex normals, the camera's pixel-centre mi.Sensor)."""
    import mitsuba as mi
    v = np.ascontiguousarray(vertices, np.float32)
    n = np.ascontiguousarray(normals, np.float32)
    f = np.ascontiguousarray(faces, np.uint32)
    mesh = mi.Mesh("skin", len(v), len(f), has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["vertex_normals"] = mi.Float(n.ravel())
    params["faces"] = mi.UInt32(f.ravel())
    params.update()
    sensor = mi.load_dict({
        "type": "perspective", "fov_axis": "y", "fov": float(camera.fov_deg),
        "to_world": mi.ScalarTransform4f().look_at(origin=list(camera.eye),
                                                   target=list(camera.target), up=list(camera.up)),
        "film": {"type": "hdrfilm", "width": int(camera.width), "height": int(camera.height),
                 "pixel_format": "rgba", "rfilter": {"type": "box"}},
        "sampler": {"type": "stratified", "sample_count": 1, "jitter": False}})
    return mi.load_dict({"type": "scene", "skin": mesh}), sensor


def render_mesh_ao(vertices, normals, faces, camera, spp: int, seed: int = 0,
                   max_distance: float = math.inf, variant: str | None = None,
                   sampler: str = DEFAULT_SAMPLER, replicates: int = DEFAULT_REPLICATES,
                   epsilon: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel AO of a posed mesh seen by ``camera``.

    Args:
        vertices, normals: [V,3] posed positions and unit vertex normals. faces: [T,3].
        camera: :class:`aomitsuba.camera.Camera`.
        spp: AO samples per pixel.
    Returns:
        (ao [H,W] float32, NaN on the background; std_error [H,W] float32, NaN likewise).
    """
    import mitsuba as mi
    check_settings(spp, sampler, replicates)
    ao_mod.resolve_variant(variant)
    scene, sensor = mesh_scene(vertices, normals, faces, camera)
    eps = ao_mod.mesh_epsilon(vertices) if epsilon is None else float(epsilon)
    props = {"type": "ao", "samples": int(spp), "sampler": sampler, "replicates": int(replicates),
             "seed": int(seed), "epsilon": eps}
    if math.isfinite(max_distance):
        props["max_distance"] = float(max_distance)
    integrator = mi.load_dict(props)
    out = np.array(mi.render(scene, sensor=sensor, integrator=integrator), np.float32)
    alpha = out[..., 3]
    bg = alpha <= 0
    img = np.where(bg, np.nan, out[..., 0]).astype(np.float32)
    se = np.where(bg, np.nan, out[..., 4]).astype(np.float32)
    return img, se


def render_ao_image(character, motion, frame: int, camera, spp: int, seed: int = 0,
                    max_distance: float = math.inf, variant: str | None = None):
    """AO image of ``character`` posed at ``motion`` frame ``frame``: ([H,W] AO, [H,W] std_error),
    NaN on the background. ``camera``: a Camera, or a scene CameraSpec (resolved on the pose)."""
    if not 0 <= frame < motion.n_frames:
        raise AomitsubaError(f"frame {frame} out of range (motion {motion.source!r} has "
                             f"{motion.n_frames} frames)")
    verts, normals = skin(character, motion, frames=[frame])
    if hasattr(camera, "resolve"):
        camera = camera.resolve(character, motion, frame, verts[0])
    return render_mesh_ao(verts[0], normals[0], character.faces, camera, spp, seed, max_distance,
                          variant, epsilon=ao_mod.mesh_epsilon(character.vertices))


def write_ao_exr(path, ao: np.ndarray, std_error: np.ndarray | None = None) -> Path:
    """Float EXR: channels Y (AO, NaN background), A (alpha), std_error. Atomic."""
    import OpenImageIO as oiio
    path = Path(path)
    h, w = ao.shape
    alpha = np.isfinite(ao).astype(np.float32)
    se = np.full_like(ao, np.nan) if std_error is None else std_error
    data = np.ascontiguousarray(np.stack([ao, alpha, se], -1).astype(np.float32))
    spec = oiio.ImageSpec(w, h, 3, oiio.FLOAT)
    spec.channelnames = ("Y", "A", "std_error")
    spec.alpha_channel = 1
    spec.attribute("compression", "zip")
    _write(path, spec, data)
    return path


def write_ao_png(path, ao: np.ndarray) -> Path:
    """8-bit grey + alpha preview: grey = round(255 AO), transparent background. Atomic."""
    import OpenImageIO as oiio
    path = Path(path)
    h, w = ao.shape
    fg = np.isfinite(ao)
    grey = np.where(fg, np.round(255 * np.clip(np.nan_to_num(ao), 0, 1)), 0).astype(np.uint8)
    data = np.ascontiguousarray(np.stack([grey, (255 * fg).astype(np.uint8)], -1))
    spec = oiio.ImageSpec(w, h, 2, oiio.UINT8)
    spec.channelnames = ("Y", "A")
    spec.alpha_channel = 1
    _write(path, spec, data)
    return path


def _write(path: Path, spec, data: np.ndarray) -> None:
    import OpenImageIO as oiio
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise file_error(path, f"cannot write images of this type ({oiio.geterror()})")
        ok = out.open(str(tmp), spec) and out.write_image(data)
        out.close()
        if not ok:
            raise file_error(path, f"image write failed: {out.geterror() or oiio.geterror()}")


def read_ao_exr(path) -> tuple[np.ndarray, np.ndarray]:
    """(ao [H,W], std_error [H,W]) from :func:`write_ao_exr`'s file."""
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise file_error(path, f"cannot read image ({oiio.geterror()})")
    spec = inp.spec()
    data = inp.read_image(oiio.FLOAT)
    inp.close()
    names = list(spec.channelnames)
    if "Y" not in names:
        raise file_error(path, f"no Y channel (has {', '.join(names)})")
    se = data[..., names.index("std_error")] if "std_error" in names else np.full(data.shape[:2], np.nan)
    return data[..., names.index("Y")], se
