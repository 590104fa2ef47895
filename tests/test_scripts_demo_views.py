"""scripts/demo_views.py: the README's picture of the demo, composed from the images `make demo` writes."""

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from _scripts import load_script


@pytest.fixture(scope="module")
def demo_views():
    return load_script("demo_views")


def _png(path, h, w, value):
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), np.full((h, w, 3), value, np.float32))
    assert buf.write(str(path))


@pytest.fixture()
def report(tmp_path):
    (tmp_path / "img").mkdir()
    views = [{"frame": f, "camera": c, "metrics": {"model_vs_gt": {"mae": 0.01 * f}}} for f in (3, 7) for c in ("armpit", "knee")]
    (tmp_path / "metrics.json").write_text(json.dumps({"views": {"per_view": views}}))
    for v in views:
        for i, p in enumerate(("reference", "gt", "model", "model_vs_gt")):
            _png(tmp_path / "img" / f"f{v['frame']}_{v['camera']}_{p}.png", 10 + 2 * i, 20, 0.25 * i)
    return tmp_path


def test_rows_are_the_first_frames_armpit_and_the_last_frames_knee(demo_views, report, capsys):
    out = report / "views.png"
    assert demo_views.main(["--report", str(report), "--out", str(out)]) == 0
    spec = oiio.ImageBuf(str(out)).spec()
    gap = demo_views.GAP
    assert (spec.width, spec.height) == (4 * 20 + 3 * gap, 2 * 16 + gap)   # 4 panels per row, the tallest 16 px
    printed = capsys.readouterr().out
    assert "3:armpit: mean abs image error, model vs GT, 0.0300" in printed and "7:knee" in printed


@pytest.mark.parametrize("views", [["9:armpit"], ["3:front"], ["x"]])
def test_a_view_the_report_lacks_is_one_line_and_writes_nothing(demo_views, report, capsys, views):
    out = report / "views.png"
    assert demo_views.main(["--report", str(report), "--views", *views, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a view of" in err and not out.exists()


def test_a_missing_image_is_one_line_naming_it(demo_views, report, capsys):
    (report / "img" / "f3_armpit_gt.png").unlink()
    assert demo_views.main(["--report", str(report), "--out", str(report / "v.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "f3_armpit_gt.png" in err and not (report / "v.png").exists()
