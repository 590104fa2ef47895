"""Camera agreement: the raster and Mitsuba see the same silhouette and depth for a Camera.

Mitsuba side: a perspective sensor with ``fov_axis="y"`` and ``look_at(eye, target, up)``
(ARCHITECTURE.md, camera), one ray through each pixel centre.
"""

import numpy as np
import pytest
import trimesh

from aomitsuba.camera import Camera
from aomitsuba.validate.compare import depth_agreement, silhouette_iou
from aomitsuba.validate.raster import Rasterizer

mi = pytest.importorskip("mitsuba")
NEAR = 1e-2


def mitsuba_depth(vertices, faces, camera: Camera) -> np.ndarray:
    """[H,W] view depth of the first hit through each pixel centre (0 = background).

    Mitsuba starts camera rays on the near plane, so ``si.t`` is measured from there.
    """
    from aomitsuba.bake.ao import resolve_variant
    mi.set_variant(resolve_variant())
    mesh = mi.Mesh("m", len(vertices), len(faces))
    p = mi.traverse(mesh)
    p["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).ravel())
    p["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
    p.update()
    sensor = mi.load_dict({
        "type": "perspective", "fov_axis": "y", "fov": camera.fov_deg, "near_clip": NEAR,
        "to_world": mi.ScalarTransform4f().look_at(origin=camera.eye, target=camera.target, up=camera.up),
        "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height}})
    scene = mi.load_dict({"type": "scene", "mesh": mesh})
    w, h = camera.width, camera.height
    j, i = np.meshgrid(np.arange(w), np.arange(h))
    pos = mi.Point2f(((j.ravel() + 0.5) / w).astype(np.float32), ((i.ravel() + 0.5) / h).astype(np.float32))
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    fwd = np.asarray(camera.target, float) - np.asarray(camera.eye, float)
    fwd /= np.linalg.norm(fwd)
    d = np.stack([ray.d.x.numpy(), ray.d.y.numpy(), ray.d.z.numpy()], -1)
    depth = np.where(si.is_valid().numpy(), si.t.numpy() * (d @ fwd) + NEAR, 0.0)
    return depth.reshape(h, w).astype(np.float32)


@pytest.fixture(scope="module")
def mesh():
    """An asymmetric object: an ellipsoid with a box stuck to its upper right."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    s.vertices = s.vertices * [1.0, 0.6, 1.4] + [0.1, 0.0, 0.2]
    b = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    b.vertices += [0.55, 0.0, 0.7]
    m = trimesh.util.concatenate([s, b])
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)


CAMERAS = [
    Camera("front", eye=(0.0, -3.0, 0.3), target=(0.1, 0.0, 0.3), fov_deg=40, width=120, height=160),
    Camera("oblique", eye=(1.8, -2.2, 1.4), target=(0.0, 0.0, 0.2), fov_deg=30, width=160, height=96),
    Camera("top", eye=(0.2, -0.3, 3.5), target=(0.1, 0.0, 0.2), up=(0.0, 1.0, 0.0), fov_deg=35,
           width=100, height=100),
]


@pytest.mark.parametrize("camera", CAMERAS, ids=lambda c: c.name)
def test_raster_and_mitsuba_agree(mesh, camera):
    v, f = mesh
    ref = mitsuba_depth(v, f, camera)
    with Rasterizer() as r:
        im = r.render(v, f, camera, values=np.ones(len(v)))
    assert im.mask.shape == ref.shape
    iou = silhouette_iou(im.mask, ref > 0)
    assert iou > 0.995, iou
    assert depth_agreement(im.depth, ref, im.mask & (ref > 0)) < 1e-5
    # the test can fail: a mirrored or flipped image would not match
    assert silhouette_iou(im.mask[:, ::-1], ref > 0) < 0.95
    assert silhouette_iou(im.mask[::-1], ref > 0) < 0.95


def test_raster_matches_the_bake_stage_reference_renderer():
    """The posed procedural character through the scene's cameras: the raster's silhouette and
    the bake stage's Mitsuba AO image (NaN = background) cover the same pixels."""
    from aomitsuba.bake.image import render_mesh_ao
    from aomitsuba.bake.scene import load_scene
    from aomitsuba.character import load_character
    from aomitsuba.motion.retarget import skin
    from aomitsuba.motion.synth import synthesize

    ch = load_character("procedural")
    motion = synthesize(frames=100, seed=3).subset([40])
    verts, normals = skin(ch, motion)
    scene = load_scene("procedural")
    with Rasterizer() as r:
        for name in ("three_quarter", "armpit"):
            cam = scene.camera(name).resolve(ch, motion, 0, verts[0])
            cam = Camera(cam.name, cam.eye, cam.target, cam.up, cam.fov_deg, cam.width // 2, cam.height // 2)
            ao, _ = render_mesh_ao(verts[0], normals[0], ch.faces, cam, spp=4)
            im = r.render(verts[0], ch.faces, cam, values=np.ones(ch.n_vertices))
            ref = np.isfinite(ao)
            assert ref.sum() > 500, name  # the character is in view
            assert silhouette_iou(im.mask, ref) > 0.99, name
            assert silhouette_iou(im.mask[:, ::-1], ref) < 0.97, name
