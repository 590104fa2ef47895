"""The AO from the live pose in the browser (headless Chromium, three.js's own AnimationMixer):
a cross-fade of two clips at 50 % and a time between keyframes, posed by three.js; the page's
per-vertex AO (AOModel.update + the patched shader, read back from a float target, one pixel
per vertex) equals the Python model's prediction on the page's own bone matrices."""

from functools import lru_cache

import _viewer as vw
import numpy as np
import pygltflib
import pytest

from aomitsuba.export import gltf, host
from aomitsuba.export import host_step as hs
from aomitsuba.export.viewer import build_viewer

pytest_plugins = ["_browser"]   # the chromium and browser fixtures, the console-error check

BOUND = 2e-3        # the bound in f32 (8-bit output rounding is 2e-3)


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "motion.npz"
    vw.motion().save(path)                   # 5 sequences: walk, run, skip, reach, crouch
    return path


@lru_cache(maxsize=None)
def _ground_model():
    """A clustered model of a scene with a ground: its features carry the root's tilt and height."""
    from aomitsuba.model import ClusteredAO
    from aomitsuba.motion.features import pose_features
    ch, m = vw.character(), vw.motion()
    x = pose_features(m, with_root=True)
    model = ClusteredAO(n_clusters=3, n_dims=3, n_init=2).fit(x, vw.fake_ao(x, ch.n_vertices))
    model.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
    return model


@pytest.mark.parametrize("kind,encoding", [("proxy", "f32"), ("clustered", "f32"), ("regional", "f32"),
                                           ("proxy", "u8"), ("ground", "f32")])
def test_live_pose_ao_equals_the_python_model(tmp_path, browser, motion_file, kind, encoding):
    ch, m = vw.character(), vw.motion()
    out = tmp_path / "view"
    build_viewer(_ground_model() if kind == "ground" else vw.model(kind), ch, motion_file, out, encoding,
                 frames="0:48")
    (out / "live.html").write_text(vw.LIVE_PAGE)
    doc = pygltflib.GLTF2().load_binary(str(out / "character.glb"))
    assert len(doc.animations) == 5                       # one clip per sequence, nothing per frame:
    assert not any(a.extras["aomitsuba"].get("frames") for a in doc.animations)
    model = gltf.read_glb(out / "character.glb")          # the file's model (u8: as dequantized)
    lay = host.layout(model, ch, m)

    def predict(bones):
        step = hs.step(lay, bones)
        x = step["skin_inputs"] if kind == "proxy" else step["features"]
        return model.predict(x[None])[0], step

    with vw.serve(out) as url:
        browser.open(f"{url}/live.html")
        browser.wait_for("window.live", timeout=60)
        clips, fps = browser.evaluate("window.live.clips"), browser.evaluate("window.live.fps")
        assert clips == ["walk", "run", "skip", "reach", "crouch"]
        walk, crouch = clips.index("walk"), clips.index("crouch")
        # a cross-fade walk -> crouch at 50 %, both clips between keyframes
        fade = browser.evaluate(f"window.live.pose({{a: {walk}, ta: {1.5 / fps}, b: {crouch}, tb: {2.25 / fps}, "
                                f"fade: {6 / fps}}})")
        between = browser.evaluate(f"window.live.pose({{a: {walk}, ta: {4.5 / fps}}})")
        key = browser.evaluate(f"window.live.pose({{a: {crouch}, ta: 0}})")
    assert fade["weights"][walk] == pytest.approx(0.5) and fade["weights"][crouch] == pytest.approx(0.5)
    assert fade["times"][walk] * fps == pytest.approx(4.5) and fade["times"][crouch] * fps == pytest.approx(5.25)
    got = {}
    for name, r in (("fade", fade), ("between", between), ("key", key)):
        want, step = predict(vw.page_bones(r))
        page = np.asarray(r["ao"])
        err = np.abs(page - want).max()
        got[name] = (page, want)
        assert err <= BOUND, (name, err)
        print(f"{kind} {encoding} {name}: max |page - python| = {err:.2e}")
        if r["features"] is not None:                     # the page's pose features are the reference step's
            assert np.abs(np.asarray(r["features"]) - step["features"]).max() < 1e-5
        if r["uniforms"] is not None:                     # the page's blend is the reference step's
            assert np.array_equal(np.asarray(r["uniforms"]["k"])[:len(step["ao_cluster"])], step["ao_cluster"])
            assert np.abs(np.asarray(r["uniforms"]["w"])[:len(step["ao_weight"])] - step["ao_weight"]).max() < 1e-5
            assert np.abs(np.asarray(r["uniforms"]["y"])[:len(step["ao_y"])] - step["ao_y"]).max() < 1e-4
    # the poses differ, and so does their AO: the previous pose's AO (stale) fails the bound
    assert np.abs(got["fade"][0] - got["key"][1]).max() > 3 * BOUND
    assert np.abs(got["fade"][0] - got["between"][1]).max() > 3 * BOUND
    assert np.abs(vw.page_bones(fade) - vw.page_bones(between)).max() > 0.05
    if encoding == "u8":                                  # the file's model is the quantized one
        f32 = vw.model(kind).predict(hs.step(lay, vw.page_bones(fade))["skin_inputs"][None])[0]
        assert np.abs(got["fade"][0] - f32).max() > 1e-4


def test_viewer_page_blends_and_cross_fades_two_clips(tmp_path, browser, motion_file):
    """The viewer's page: one clip per sequence in its menus, a weight of clip B that the pose
    and AO follow, and three.js's crossFadeTo, after which clip B plays alone as clip A."""
    from aomitsuba.validate.viewer_check import READY
    out = tmp_path / "view"
    build_viewer(vw.model("clustered"), vw.character(), motion_file, out, "f16", frames="0:48")
    browser.open((out / "index.html").as_uri())
    browser.wait_for(READY, timeout=120)
    assert browser.evaluate("window.aomitsuba.error") is None
    names = browser.evaluate("[...document.getElementById('clipA').options].map((o) => o.text)")
    assert names == ["walk (10 frames)", "run (10 frames)", "skip (10 frames)", "reach (9 frames)", "crouch (9 frames)"]
    set_value = "(() => {{ const s = document.getElementById('{0}'); s.value = '{1}'; s.dispatchEvent(new Event('{2}')); }})()"
    browser.evaluate(set_value.format("clipB", 4, "change"))
    browser.evaluate(set_value.format("fade", 0.5, "input"))
    browser.wait_for("document.getElementById('frame').textContent.includes('+ 50% crouch')", timeout=30)
    browser.evaluate("document.getElementById('xfade').click()")
    browser.wait_for("document.getElementById('clipA').value === '4' && "
                     "document.getElementById('clipB').value === '0'", timeout=30)
    assert "crouch" in browser.evaluate("document.getElementById('frame').textContent")
    assert browser.evaluate("window.aomitsuba.error") is None


def test_live_pose_of_a_gltf_characters_own_clip(tmp_path, browser):
    """A glTF character over its own clip (native features: rotations and the head offsets of
    joints that translate), posed by the mixer between keyframes: the page's features and AO are
    the reference step's and the Python model's."""
    import warnings

    from _gltf_builder import build

    from aomitsuba.character import load_character
    from aomitsuba.model import ClusteredAO
    from aomitsuba.motion.features import pose_features
    from aomitsuba.motion.gltf import gltf_motion
    build(tmp_path / "tube.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the weights-normalized note
        ch = load_character(str(tmp_path / "tube.glb"))
    m = gltf_motion(str(tmp_path / "tube.glb"), fps=8)
    m.save(tmp_path / "clip.npz")
    x = pose_features(m)
    z = ch.vertices[:, 2]
    ao = np.clip(0.3 + 0.5 * (z - z.min()) / np.ptp(z) + 0.2 * np.tanh(3 * x[:, -3:-2]), 0, 1).astype(np.float32)
    model = ClusteredAO(n_clusters=2, n_dims=2, n_init=1).fit(x, ao)
    model.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
    out = tmp_path / "view"
    build_viewer(model, ch, tmp_path / "clip.npz", out, "f32")
    (out / "live.html").write_text(vw.LIVE_PAGE)
    lay = host.layout(gltf.read_glb(out / "character.glb"), ch, m)
    assert (lay["blocks"][:, 0] == hs.OFFSET).any()
    with vw.serve(out) as url:
        browser.open(f"{url}/live.html")
        browser.wait_for("window.live", timeout=60)
        rs = [browser.evaluate(f"window.live.pose({{a: 0, ta: {t / m.fps}}})") for t in (0.5, m.n_frames - 1.5)]
    for r in rs:
        step = hs.clustered_step(lay, vw.page_bones(r))
        assert np.abs(np.asarray(r["features"]) - step["features"]).max() < 1e-5
        assert np.abs(np.asarray(r["ao"]) - model.predict(step["features"][None])[0]).max() <= BOUND
    assert np.abs(np.asarray(rs[0]["features"]) - rs[1]["features"]).max() > 0.1     # the tip slid
