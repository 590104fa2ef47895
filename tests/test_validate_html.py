"""Report building blocks: Pareto front, charts, the HTML page and the headless-Chromium check."""

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.validate import plots
from aomitsuba.validate.browser import check_report, find_chromium
from aomitsuba.validate.html import Html, fmt
from aomitsuba.validate.srgb import write_png


def test_pareto_front():
    x = np.array([1.0, 2.0, 3.0, 1.5, 4.0, np.nan])
    y = np.array([5.0, 2.0, 1.0, 6.0, 1.0, 0.1])
    assert plots.pareto_front(x, y).tolist() == [True, True, True, False, False, False]


def test_fmt():
    assert fmt(0.123456) == "0.1235" and fmt(float("inf")) == "inf" and fmt(float("nan")) == "n/a"
    assert fmt(1234567) == "1,234,567" and fmt(2.5e-5) == "2.500e-05" and fmt(None) == "-"


def test_charts_write_pngs(tmp_path):
    rng = np.random.default_rng(0)
    seq = np.repeat(np.arange(4), 25)
    plots.frame_errors_plot(tmp_path / "f.png", rng.uniform(0, 0.02, 100), seq,
                            switches=rng.uniform(size=100) < 0.05, noise=np.full(100, 0.004),
                            labels=np.repeat(["walk", "run", "walk", "crouch"], 25))
    plots.histogram_plot(tmp_path / "h.png", rng.exponential(0.01, 5000), 0.004)
    pts = [{"method": m, "label": m, "time_s": t, "bytes": b, "error": e}
           for m, t, b, e in (("static", 1e-5, 1e4, 0.05), ("clustered+MLS", 1e-4, 1e6, 0.005),
                              ("GT bake", 1.0, 1e8, 0.002), ("model", 2e-4, 2e6, 0.006))]
    plots.speed_accuracy_plot(tmp_path / "s.png", pts)
    plots.grid_plot(tmp_path / "g.png", [1, 2], [0, 4], np.array([[0.1, np.nan], [0.05, 0.01]]), "g", mark=(2, 4))
    for name in ("f", "h", "s", "g"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000


def test_html_is_self_contained(tmp_path):
    page = Html("t <report>")
    page.h2("Section", "sec")
    page.p("a <code>x</code> & <script>")
    page.table(["name", "value"], [["a", 0.5], ["b", float("inf")]], classes=[{1: "pass"}, None])
    page.figure("img/a.png", "cap")
    with pytest.raises(ValueError):
        page.figure("/abs/a.png")
    text = page.write(tmp_path / "report.html").read_text()
    assert "<code>x</code>" in text and "&lt;script&gt;" in text and 'href="#sec"' in text
    assert 'src="img/a.png"' in text and "t &lt;report&gt;" in text


@pytest.mark.skipif(find_chromium() is None, reason="chromium not installed (scripts/setup.sh installs it)")
def test_chromium_finds_broken_images(tmp_path):
    write_png(tmp_path / "img" / "ok.png", np.random.default_rng(0).uniform(size=(20, 30)))
    page = Html("check")
    page.figure("img/ok.png", "fine")
    page.figure("img/missing.png", "missing")
    html = page.write(tmp_path / "report.html")
    r = check_report(html, tmp_path / "screenshot.png")
    assert r["images"] == 2 and r["loaded"] == 1 and r["broken"] == ["img/missing.png"]
    assert (tmp_path / "screenshot.png").stat().st_size > 1000
    assert not list(tmp_path.glob(".browser-check-*"))  # the probe copy is gone


def test_chromium_missing_is_an_error(tmp_path):
    (tmp_path / "r.html").write_text("<html><body></body></html>")
    with pytest.raises(AomitsubaError, match="chromium"):
        check_report(tmp_path / "r.html", chromium="/nonexistent/chromium")
