"""Raster path: camera convention, float precision, the 8-bit pyrender path, the sRGB step."""

import math

import numpy as np
import pytest
import trimesh

from aomitsuba.camera import Camera
from aomitsuba.errors import AomitsubaError
from aomitsuba.validate.raster import Rasterizer, unproject
from aomitsuba.validate.srgb import from_srgb, to_srgb, to_srgb8, write_png

RADIUS, DIST = 0.5, 3.0


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    return np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.int32)


@pytest.fixture(scope="module")
def rasters():
    with Rasterizer() as fl, Rasterizer(backend="pyrender") as pr:
        yield {"float": fl, "pyrender": pr}


CAM = Camera("front", eye=(0.0, -DIST, 0.0), target=(0.0, 0.0, 0.0), fov_deg=30.0, width=160, height=120)


def _interior(mask: np.ndarray) -> np.ndarray:
    """Mask pixels whose 4-neighbours are all inside too (no silhouette pixels)."""
    m = mask.copy()
    m[1:] &= mask[:-1]; m[:-1] &= mask[1:]; m[:, 1:] &= mask[:, :-1]; m[:, :-1] &= mask[:, 1:]
    return m


@pytest.mark.parametrize("backend", ["float", "pyrender"])
def test_sphere_silhouette_matches_pinhole_model(sphere, rasters, backend):
    v, f = sphere
    im = rasters[backend].render(v, f, CAM, values=np.ones(len(v)))
    assert im.rgb.shape == (120, 160, 3) and im.mask.shape == (120, 160)
    # silhouette of a sphere: a disc of angular radius asin(r/d), centred in the image
    pr = math.tan(math.asin(RADIUS / DIST)) / math.tan(math.radians(15.0)) * 60.0
    assert im.mask.sum() == pytest.approx(math.pi * pr * pr, rel=0.02)  # icosphere facets
    ys, xs = np.nonzero(im.mask)
    assert xs.mean() == pytest.approx(79.5, abs=0.5) and ys.mean() == pytest.approx(59.5, abs=0.5)
    assert im.depth[im.mask].min() == pytest.approx(DIST - RADIUS, abs=2e-3)


def test_orientation_top_is_up_right_is_right(sphere, rasters):
    v, f = sphere
    im = rasters["float"].render(v, f, CAM, colors=np.clip(v + 0.5, 0, 1))
    m = im.mask
    # camera at -Y looking +Y, Z up: image right = +X, image top = +Z
    left, right = im.rgb[:, :80, 0][m[:, :80]].mean(), im.rgb[:, 80:, 0][m[:, 80:]].mean()
    top, bottom = im.rgb[:60, :, 2][m[:60]].mean(), im.rgb[60:, :, 2][m[60:]].mean()
    assert right > left + 0.3 and top > bottom + 0.3


def test_float_path_interpolates_exactly(sphere, rasters):
    """A linear function of position is linear on each flat triangle: the raster must return it
    at the visible surface point (recovered from depth) to float precision, not 1/255."""
    v, f = sphere
    coef = np.array([0.31, -0.17, 0.43])
    vals = (v @ coef + 0.5).astype(np.float32)
    im = rasters["float"].render(v, f, CAM, values=vals)
    inner = _interior(im.mask)
    p = unproject(im.depth, CAM)
    err = np.abs(im.rgb[..., 0] - (p @ coef + 0.5))[inner]
    assert err.max() < 2e-4, err.max()


def test_pyrender_path_is_8bit(sphere, rasters):
    v, f = sphere
    rng = np.random.default_rng(0)
    vals = rng.uniform(0.2, 0.9, len(v)).astype(np.float32)
    a = rasters["float"].render(v, f, CAM, values=vals)
    b = rasters["pyrender"].render(v, f, CAM, values=vals)
    codes = b.rgb[b.mask, 0] * 255
    assert np.allclose(codes, np.round(codes), atol=1e-4)  # values on the 1/255 grid
    inner = _interior(a.mask) & _interior(b.mask)
    d = np.abs(a.rgb[inner, 0] - b.rgb[inner, 0])
    # quantization (<= 1/510) plus MSAA's blend of neighbouring triangles across edges
    assert np.median(d) < 1.5 / 255 and np.median(d) > 0


def test_render_rejects_bad_input(sphere, rasters):
    v, f = sphere
    with pytest.raises(AomitsubaError, match="exactly one"):
        rasters["float"].render(v, f, CAM)
    with pytest.raises(AomitsubaError, match="values has shape"):
        rasters["float"].render(v, f, CAM, values=np.ones(3))
    with pytest.raises(AomitsubaError, match="face indices"):
        rasters["float"].render(v, f + len(v), CAM, values=np.ones(len(v)))
    with pytest.raises(AomitsubaError, match="unknown raster backend"):
        Rasterizer(backend="vulkan")


def test_fixed_size_overrides_camera(sphere):
    v, f = sphere
    with Rasterizer(64, 48) as r:
        im = r.render(v, f, CAM, values=np.ones(len(v)))
    assert im.mask.shape == (48, 64)


def test_srgb_curve_and_png(tmp_path):
    x = np.linspace(0, 1, 1001)
    assert np.allclose(from_srgb(to_srgb(x)), x, atol=1e-6)
    assert to_srgb(0.0031308) == pytest.approx(0.0031308 * 12.92, rel=1e-5)
    assert to_srgb(0.5) == pytest.approx(0.7353569, abs=1e-6)  # IEC 61966-2-1
    assert to_srgb8(np.array([0.0, 1.0, 0.2158605])).tolist() == [0, 255, 128]
    from PIL import Image
    img = np.full((4, 5), 0.5, np.float32)
    mask = np.zeros((4, 5), bool); mask[1:3, 1:4] = True
    p = write_png(tmp_path / "a.png", img, mask)
    got = np.asarray(Image.open(p))
    assert got.shape == (4, 5, 4) and got[1, 1, 0] == 188 and got[0, 0, 3] == 0 and got[1, 1, 3] == 255
    assert not list(tmp_path.glob("*.tmp.png"))


def test_backends_interleave_across_sizes(sphere):
    """Both GL contexts live in one process (preview and metrics in one run), sizes change."""
    v, f = sphere
    with Rasterizer() as fl, Rasterizer(backend="pyrender") as pr:
        for size in ((64, 48), (64, 48), (80, 80), (32, 40)):
            cam = Camera("c", eye=(0.0, -DIST, 0.0), target=(0.0, 0.0, 0.0), width=size[0], height=size[1])
            a = fl.render(v, f, cam, values=np.ones(len(v)))
            b = pr.render(v, f, cam, values=np.ones(len(v)))
            assert a.mask.shape == b.mask.shape == (size[1], size[0]) and a.mask.any() and b.mask.any()
