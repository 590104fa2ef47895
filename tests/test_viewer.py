"""The web viewer (aomitsuba view) in headless Chromium: the AO-only frame against the project's
raster, the interactive page's toggles, the .glb through three.js's own GLTFLoader, the docs'
drop-in example, the Khronos validator, and bad input."""

import json
import subprocess
import sys
from pathlib import Path

import _viewer as vw
import numpy as np
import pytest

from aomitsuba.export import validator
from aomitsuba.export.viewer import build_viewer

pytest_plugins = ["_browser"]   # the chromium and browser fixtures, the console-error check


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return vw.bake_dataset(tmp_path_factory.mktemp("viewer") / "gt.zarr")


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("viewer") / "motion.npz"
    vw.motion().save(path)
    return path


@pytest.mark.parametrize("kind,encoding", [("clustered", "f16"), ("clustered", "u8"), ("nearest", "f32"), ("regional", "u8"),
                                           ("proxy", "f16"), ("proxy", "u8")])
def test_ao_view_matches_the_raster(tmp_path, browser, dataset, kind, encoding):
    out = tmp_path / "view"
    res = build_viewer(vw.model(kind), vw.character(), dataset, out, encoding)
    assert res["frames"] == 6 and res["kind"] == ("proxy" if kind == "proxy" else "clustered")
    refs = {f: vw.reference(out, dataset, None, f) for f in (1, 5)}
    for f in (1, 5):
        c = vw.compare(vw.shot(browser, out, f), refs[f])
        assert c["grey"] and c["pixels"] > 5000, c
        assert c["silhouette"] > 0.999, c
        assert c["mae"] <= vw.MAE_BOUND, (f, c)
        assert np.ptp(refs[f]["ao"]) > 0.2                  # the frame has AO to get wrong
    # the check tells frames apart: frame 5's pixels against frame 1's raster
    wrong = vw.compare(vw.shot(browser, out, 5), refs[1])
    assert wrong["mae"] > 3 * vw.MAE_BOUND, wrong


def test_ground_truth_view_matches_the_raster_of_the_baked_ao(tmp_path, browser, dataset):
    from aomitsuba.bake.dataset import Dataset
    out = tmp_path / "view"
    build_viewer(vw.model("clustered"), vw.character(), dataset, out, "u8")
    gt = np.asarray(Dataset.open(dataset).ao[2], np.float32)
    c = vw.compare(vw.shot(browser, out, 2, "gt"), vw.reference(out, dataset, None, 2, values=gt))
    assert c["mae"] <= vw.MAE_BOUND and c["silhouette"] > 0.999, c


def test_plays_on_makehuman(tmp_path, browser, makehuman, motion_file):
    """The demo's character and model family (proxy spheres): the AO-only frame matches the
    raster and the page plays."""
    out = tmp_path / "view"
    build_viewer(vw.makehuman_proxy(makehuman), makehuman, motion_file, out, "f16", frames="0:6")
    c = vw.compare(vw.shot(browser, out, 3), vw.reference(out, motion_file, "0:6", 3, makehuman))
    assert c["mae"] <= vw.MAE_BOUND and c["silhouette"] > 0.999 and c["pixels"] > 20000, c
    browser.open((out / "index.html").as_uri())
    browser.wait_for(vw.READY, timeout=120)
    assert browser.evaluate("window.aomitsuba.error") is None
    assert browser.evaluate("window.aomitsuba.vertices") == makehuman.n_vertices
    first = browser.evaluate("document.getElementById('frame').textContent")
    browser.wait_for(f"document.getElementById('frame').textContent !== {json.dumps(first)}", timeout=60)


def test_viewer_page_toggles_and_plays(tmp_path, browser, dataset):
    out = tmp_path / "view"
    build_viewer(vw.model("clustered"), vw.character(), dataset, out, "f16")
    browser.open((out / "index.html").as_uri())
    browser.wait_for(vw.READY, timeout=120)
    assert browser.evaluate("window.aomitsuba.error") is None
    first = browser.evaluate("document.getElementById('frame').textContent")
    browser.wait_for(f"document.getElementById('frame').textContent !== {json.dumps(first)}", timeout=30)
    for view in ("ao", "gt", "error", "shaded"):
        browser.evaluate(f"(() => {{ const s = document.getElementById('view'); s.value = '{view}'; "
                         "s.dispatchEvent(new Event('change')); })()")
        browser.wait_for(f"document.getElementById('ms').textContent.includes('{view}')", timeout=30)
    browser.evaluate("document.getElementById('aoOn').click()")
    browser.wait_for("document.getElementById('ms').textContent.includes('AO off')", timeout=30)
    browser.evaluate("document.getElementById('play').click()")          # pause
    browser.evaluate("document.getElementById('next').click()")
    browser.evaluate("(() => { const s = document.getElementById('scrub'); s.value = '3'; "
                     "s.dispatchEvent(new Event('input')); })()")
    browser.wait_for("document.getElementById('frame').textContent.startsWith('frame 4/6')", timeout=30)
    browser.evaluate("document.getElementById('measure').click()")
    cost = browser.wait_for("document.getElementById('cost').textContent.includes('AO costs') && "
                            "document.getElementById('cost').textContent", timeout=60)
    assert "AO on" in cost


def test_bench_mode_times_ao_on_and_off(tmp_path, browser, motion_file):
    out = tmp_path / "view"
    build_viewer(vw.model("proxy"), vw.character(), motion_file, out, "f16", frames="0:8")
    browser.open((out / "index.html").as_uri() + "?bench=8")
    browser.wait_for(vw.READY, timeout=120)
    r = browser.evaluate("window.aomitsuba.bench")
    step = r.pop("step")                 # the per-frame step against three.js's own posing
    assert step["kind"] == "proxy" and step["update_ms"] > 0 and step["mixer_ms"] > 0, step
    assert set(r) == {"shaded:off", "shaded:on"}
    assert all(v["frames"] == 8 and v["median_ms"] > 0 for v in r.values()), r
    assert all(v["gpu_median_ms"] is None or v["gpu_median_ms"] > 0 for v in r.values()), r
    assert "SwiftShader" in browser.evaluate("window.aomitsuba.renderer")   # the machine the tests run on


def test_gltfloader_reads_skin_animation_and_ao_attributes(tmp_path, browser, motion_file):
    """The .glb without the viewer: three.js's own GLTFLoader (the copy in the folder) finds
    the skinned mesh and its skeleton, the motion as one clip and the _AO_* attributes."""
    out = tmp_path / "view"
    res = build_viewer(vw.model("regional"), vw.character(), motion_file, out, "u8", frames="0:10")
    (out / "check.html").write_text("""<!doctype html><link rel="icon" href="data:,"><script type="importmap">
{"imports": {"three": "./three/build/three.module.js", "three/addons/": "./three/examples/jsm/"}}
</script><script type="module">
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const g = await new GLTFLoader().loadAsync('character.glb');
let mesh = null; g.scene.traverse((o) => { if (o.isSkinnedMesh) mesh = o; });
window.result = { bones: mesh.skeleton.bones.length, clips: g.animations.length,
  tracks: g.animations[0].tracks.map((t) => t.name), duration: g.animations[0].duration,
  attributes: Object.keys(mesh.geometry.attributes).sort() };
</script>""")
    with vw.serve(out) as url:
        browser.open(f"{url}/check.html")
        r = browser.wait_for("window.result", timeout=60)
    J = len(vw.character().skeleton)
    assert r["bones"] == J and r["clips"] == 1
    assert sum(t.endswith(".quaternion") for t in r["tracks"]) == J
    assert sum(t.endswith(".position") for t in r["tracks"]) == 1
    assert r["duration"] == pytest.approx(9 / res["animation"].fps, rel=1e-5)
    coef = [a for a in r["attributes"] if a.startswith("_ao_coef")]
    import pygltflib
    names = pygltflib.GLTF2().load_binary(str(out / "character.glb")).meshes[0].extras["aomitsuba"]["coefficients"]
    assert coef == sorted(n.lower() for n in names["attributes"]) and len(coef) >= 2
    assert {"_ao_region", "position", "normal", "skinIndex", "skinWeight"} <= set(r["attributes"])


def test_readme_example_runs_as_written(tmp_path, browser, motion_file):
    """example.html (the drop-in example of docs/tutorials/renderer.md, verbatim) over a static
    server: the user's own scene loads the .glb, patches its material with aomitsuba-ao.js and plays."""
    from pathlib import Path
    out = tmp_path / "view"
    build_viewer(vw.model("clustered"), vw.character(), motion_file, out, "f16", frames="0:10")
    example = (out / "example.html").read_text()
    script = example.split('<script type="module">')[1].split("</script>")[0].strip()
    tutorial = (Path(__file__).parents[1] / "docs" / "tutorials" / "renderer.md").read_text()
    assert script in tutorial, "docs/tutorials/renderer.md's three.js example is not example.html's script"
    with vw.serve(out) as url:
        browser.open(f"{url}/example.html")
        browser.wait_for("window.ao && window.ao.frame > 0", timeout=60)
        assert browser.evaluate("window.ao.kind") == "clustered"
        png = tmp_path / "example.png"
        browser.screenshot(png)
    from PIL import Image
    img = np.asarray(Image.open(png).convert("L"), np.float32)
    assert (img > 20).mean() > 0.01 and np.ptp(img[img > 20]) > 40      # a lit, shaded character


def test_animated_glb_passes_the_khronos_validator(tmp_path, chromium, dataset):
    if not validator.installed():
        try:
            validator.ensure_validator()
        except Exception as e:  # noqa: BLE001  (no network on first install)
            pytest.skip(f"glTF validator unavailable: {e}")
    for kind in ("clustered", "proxy"):
        out = tmp_path / kind
        build_viewer(vw.model(kind), vw.character(), dataset, out, "u8")
        report = validator.validate_glb(out / "character.glb")
        assert report["issues"]["numErrors"] == 0, validator.summary(report)
        assert report["issues"]["numWarnings"] == 0, validator.summary(report)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "aomitsuba", "view", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_bad_input_one_line_nothing_written(tmp_path, chromium, dataset):
    from aomitsuba.model.io import save_model
    model = tmp_path / "m.npz"
    save_model(vw.model("clustered"), model)
    out = tmp_path / "out"
    for args, needle in [((model, "--motion", tmp_path / "nope.zarr", "--out", out), "no such motion"),
                         ((model, "--motion", dataset, "--out", out, "--frames", "4:99"), "out of range"),
                         ((model, "--motion", dataset, "--out", out, "--quantize", "f8"), "unknown encoding"),
                         ((tmp_path / "nope.npz", "--motion", dataset, "--out", out), "nope.npz")]:
        p = _cli(*args)
        assert p.returncode == 1, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, p.stderr
        assert not out.exists()
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    p = _cli(model, "--motion", dataset, "--out", other)
    assert p.returncode == 1 and "did not write" in p.stderr and (other / "keep.txt").exists()
    p = _cli(model, "--motion", dataset, "--out", out)
    assert p.returncode == 0, p.stderr
    assert {"index.html", "viewer.js", "data.js", "character.glb", "aomitsuba-ao.js"} <= {x.name for x in out.iterdir()}


def _own_clip_viewer(tmp_path, glb, animations=None, fps=8.0, frames=None):
    """A viewer of a glTF character over its own clip (a small clustered model of a smooth
    stand-in AO) -> (out, clip path, character, motion)."""
    import warnings

    from aomitsuba.character import load_character
    from aomitsuba.model import ClusteredAO
    from aomitsuba.motion.features import pose_features
    from aomitsuba.motion.gltf import gltf_motion
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the weights-normalized note
        ch = load_character(str(glb))
    m = gltf_motion(str(glb), animations=animations, fps=fps)
    if frames is not None:
        m = m.subset(frames)
    m.save(tmp_path / "clip.npz")
    x = pose_features(m)
    z = ch.vertices[:, 2]
    h = (z - z.min()) / np.ptp(z)
    ao = np.clip(0.3 + 0.5 * h[None] + 0.1 * np.tanh(3 * x[:, :1]) * h[None], 0, 1).astype(np.float32)
    model = ClusteredAO(n_clusters=2, n_dims=2, n_init=1).fit(x, ao)
    model.meta_ = {"character": ch.name, "character_hash": ch.content_hash}
    build_viewer(model, ch, tmp_path / "clip.npz", tmp_path / "view", "f16")
    return tmp_path / "view", tmp_path / "clip.npz", ch, m


def test_plays_a_gltf_characters_own_animation(tmp_path, browser):
    """A glTF character over its own clip, whose joints translate (tests/_gltf_builder.py's tube:
    Tip slides off Middle): the browser's silhouette is the pipeline's posing. (The tube's few,
    large triangles interpolate AO differently in the two rasterizers, so only the robot's test
    below bounds the AO values.)"""
    from _gltf_builder import build

    from aomitsuba.motion.retarget import skin
    build(tmp_path / "tube.glb")
    out, clip, ch, m = _own_clip_viewer(tmp_path, tmp_path / "tube.glb")
    f = m.n_frames - 1                          # the tip slid furthest
    ref = vw.reference(out, clip, None, f, ch)
    want, _ = skin(ch, m.subset([f]), backend="numpy")   # the raster's skin is the pipeline's
    assert np.abs(ref["vertices"] - want[0]).max() < 1e-5
    c = vw.compare(vw.shot(browser, out, f), ref)
    assert c["silhouette"] > 0.999 and c["pixels"] > 5000, c


ROBOT = Path(__file__).resolve().parents[2] / "shared" / "characters" / "RobotExpressive.glb"


@pytest.mark.skipif(not ROBOT.is_file(), reason="../shared/characters/RobotExpressive.glb absent")
def test_plays_the_robot_with_its_joint_translations(tmp_path, browser):
    """RobotExpressive over its Walking clip (every joint translates): AO values and silhouette
    match the raster of the pipeline's posing."""
    out, clip, ch, m = _own_clip_viewer(tmp_path, ROBOT, animations=["Walking"], fps=15.0, frames=slice(0, 8))
    for f in (2, 7):
        c = vw.compare(vw.shot(browser, out, f), vw.reference(out, clip, None, f, ch))
        assert c["mae"] <= vw.MAE_BOUND and c["silhouette"] > 0.999 and c["pixels"] > 10000, c
