"""Image and vertex metrics on images with known answers."""

import math

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.validate.metrics import heatmap_png, image_metrics, interior, vertex_metrics


def _smooth(h=48, w=64, seed=0):
    y, x = np.mgrid[0:h, 0:w] / 16.0
    rng = np.random.default_rng(seed)
    return (0.5 + 0.3 * np.sin(x + rng.uniform()) * np.cos(1.3 * y)).astype(np.float32)


def test_identical_images():
    a = _smooth()
    m = np.ones(a.shape, bool)
    r = image_metrics(a, a, m)
    assert r["mae"] == 0 and r["rmse"] == 0 and r["psnr"] == math.inf
    assert r["ssim"] == pytest.approx(1.0, abs=1e-9) and r["flip"] == 0 and r["pixels"] == a.size


def test_constant_offset_known_values():
    a = np.full((40, 50), 0.5, np.float32)
    r = image_metrics(a + 0.1, a, np.ones(a.shape, bool))
    assert r["mae"] == pytest.approx(0.1, rel=1e-5) and r["rmse"] == pytest.approx(0.1, rel=1e-5)
    assert r["psnr"] == pytest.approx(20.0, abs=1e-3)
    # SSIM of flat images: only the luminance term, (2 mu_x mu_y + C1) / (mu_x^2 + mu_y^2 + C1)
    c1 = 0.01 ** 2
    assert r["ssim"] == pytest.approx((2 * 0.5 * 0.6 + c1) / (0.25 + 0.36 + c1), abs=1e-5)
    assert r["flip"] > 0


def test_only_masked_pixels_count():
    a = _smooth()
    b = a.copy()
    m = np.zeros(a.shape, bool)
    m[10:30, 10:40] = True
    b[~m] = 1.0 - b[~m]  # garbage outside the mask
    b[m] += 0.05
    r = image_metrics(b, a, m)
    assert r["mae"] == pytest.approx(0.05, rel=1e-4) and r["pixels"] == m.sum()


def test_metrics_grow_with_noise():
    a = _smooth()
    m = interior(np.ones(a.shape, bool))
    rng = np.random.default_rng(1)
    noise = rng.normal(size=a.shape)
    rs = [image_metrics(np.clip(a + s * noise, 0, 1), a, m) for s in (0.01, 0.05, 0.2)]
    assert rs[0]["mae"] < rs[1]["mae"] < rs[2]["mae"]
    assert rs[0]["psnr"] > rs[1]["psnr"] > rs[2]["psnr"]
    assert rs[0]["ssim"] > rs[1]["ssim"] > rs[2]["ssim"]
    assert rs[0]["flip"] < rs[1]["flip"] < rs[2]["flip"]
    assert rs[0]["rmse"] == pytest.approx(0.01, rel=0.05)  # Gaussian noise, no clipping at 1 %


def test_interior_erodes_the_border():
    m = np.zeros((7, 7), bool)
    m[1:6, 1:6] = True
    assert interior(m).sum() == 9 and interior(m, 2).sum() == 1
    assert not interior(np.ones((5, 5), bool))[0].any()  # the image border is a border too


def test_bad_input():
    a = _smooth()
    with pytest.raises(AomitsubaError, match="empty mask"):
        image_metrics(a, a, np.zeros(a.shape, bool))
    with pytest.raises(AomitsubaError, match="shapes"):
        image_metrics(a, a[:-1], np.ones(a.shape, bool))
    b = a.copy(); b[5, 5] = np.nan
    with pytest.raises(AomitsubaError, match="non-finite"):
        image_metrics(b, a, np.ones(a.shape, bool))


def test_vertex_metrics():
    gt = np.zeros((2, 4))
    pred = np.array([[0.1, -0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.4]])
    r = vertex_metrics(pred, gt)
    assert r["mae"] == pytest.approx(0.6 / 8) and r["max"] == pytest.approx(0.4)
    assert r["rmse"] == pytest.approx(math.sqrt(0.18 / 8))
    with pytest.raises(AomitsubaError):
        vertex_metrics(pred, gt[:, :3])


def test_heatmap_has_colour_bar(tmp_path):
    from PIL import Image
    e = np.abs(_smooth() - 0.5)
    m = np.ones(e.shape, bool); m[:5] = False
    p = heatmap_png(tmp_path / "h.png", e, m, title="test")
    img = np.asarray(Image.open(p))
    assert img.shape[1] > img.shape[0]  # the colour bar sits to the right
    assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 50
    heatmap_png(tmp_path / "s.png", e - 0.2, signed=True)
    assert (tmp_path / "s.png").stat().st_size > 1000
