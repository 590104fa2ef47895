"""One source per shader formula (issue 32.4): the GLSL chunk of aomitsuba/export/shaders/ is the
text both the GLSL 330 shader (``aomitsuba export --format glsl``) and the three.js shader of
aomitsuba-ao.js compile, and on the same inputs (the skeleton three.js posed in headless
Chromium, the same coefficients) both shaders' AO equals the numpy model's. A broken chunk
fails the comparison in either host: the tolerance below is one the formula's errors exceed."""

import shutil

import _viewer as vw
import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import chunks, glsl, gltf, host, proxy
from aomitsuba.export import host_step as hs
from aomitsuba.export import quantize as qz
from aomitsuba.export.glsl import run_shader
from aomitsuba.export.viewer import build_viewer
from aomitsuba.model import state as st

pytest_plugins = ["_browser"]   # the chromium and browser fixtures, the console-error check

TOL = 1e-4          # float32 in two GL stacks and numpy (measured: ~2e-5 proxy, ~1e-7 clustered)
# the live test's page, keeping the vertex shader three.js compiles (to find the chunk in it)
SOURCE_PAGE = vw.LIVE_PAGE.replace("  patched(shader);\n",
                                   "  patched(shader);\n  window.vertexShader = shader.vertexShader;\n")
# a realistic slip in each shared text: the bend matrix read transposed (bend[i][k] for
# bend[k][i]); a reduced coordinate multiplying the coefficient before its own (off by one)
BROKEN = {"proxy": ("(bend[k][i] - (i == k ? 1.0 : 0.0))", "(bend[i][k] - (i == k ? 1.0 : 0.0))"),
          "clustered": ("ao_cluster_coefficient(row, r, k, j + 1)", "ao_cluster_coefficient(row, r, k, j)")}


def _gl(source, buffers, uniforms, n):
    try:
        return run_shader(source, buffers, uniforms, n)[0]
    except AomitsubaError as e:
        if "OpenGL context" in str(e):
            pytest.skip(str(e))
        raise


def _page(browser, folder, pose: str) -> dict:
    """Open the live page of ``folder`` and pose it (``window.live.pose`` spec)."""
    with vw.serve(folder) as url:
        browser.open(f"{url}/live.html")
        browser.wait_for("window.live", timeout=60)
        return browser.evaluate(f"window.live.pose({pose})") | {"source": browser.evaluate("window.vertexShader")}


def _broken_copy(out, tmp_path, chunk):
    """A copy of the viewer folder whose aomitsuba-shaders.js holds the broken chunk (its own
    folder, served at its own origin: nothing cached from the good one)."""
    bad = tmp_path / "broken"
    shutil.copytree(out, bad)
    text = chunks.chunk(chunk)
    assert BROKEN[chunk][0] in text
    js = (bad / chunks.JS_MODULE).read_text()
    (bad / chunks.JS_MODULE).write_text(js.replace(text, text.replace(*BROKEN[chunk])))
    return bad


def _proxy(model, encoding, step):
    """(GLSL 330 source, run_shader's other arguments, numpy's AO) of the proxy model."""
    x = step["skin_inputs"][None]
    q = proxy.quantize(model, encoding)
    want = proxy.dequantized_model(model, q).predict(x)[0]
    return (proxy.shader_source(q, model.rig_),
            (proxy.shader_buffers(q, model.rig_), proxy.frame_uniforms(model.rig_, x), len(want)), want)


def _clustered(model, encoding, step):
    """The same for a clustered or regional model (quantized as the viewer's .glb is)."""
    x = step["features"][None]
    state = st.model_state(model)
    q = qz.quantize(state["coef_"], state["static_mask_"], encoding, "column", prune=False, region=state["region_"])
    want = qz.quantized_model(model, q).predict(x)[0]
    return (glsl.shader_source(q, glsl.n_active(model), model.n_regions),
            (glsl.shader_buffers(q, glsl.region_buffer(model)), glsl.frame_uniforms(model, x), len(want)), want)


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("one_source") / "motion.npz"
    vw.motion().save(path)
    return path


@pytest.mark.parametrize("kind,encoding", [("proxy", "f32"), ("proxy", "u8"), ("clustered", "f32"),
                                           ("clustered", "u8"), ("regional", "u8")])
def test_the_formula_is_one_text_and_both_gpus_equal_numpy(tmp_path, browser, motion_file, kind, encoding):
    pytest.importorskip("moderngl")
    ch, m, model = vw.character(), vw.motion(), vw.model(kind)
    chunk = "proxy" if kind == "proxy" else "clustered"
    text = chunks.chunk(chunk)
    out = tmp_path / "view"
    build_viewer(model, ch, motion_file, out, encoding, frames="0:48")
    (out / "live.html").write_text(SOURCE_PAGE)
    assert (out / chunks.JS_MODULE).read_text() == chunks.js_module()
    pose = "{a: 0, ta: 0.15, b: 4, tb: 0.225, fade: 0.2}"          # walk -> crouch at 50 %, between keys
    page = _page(browser, out, pose)
    assert text in page["source"], "three.js's vertex shader lacks the chunk's text"

    # the same inputs for the GLSL 330 shader and numpy: the page's bones, the coefficients it has
    step = hs.step(host.layout(gltf.read_glb(out / "character.glb"), ch, m), vw.page_bones(page))
    src, args, want = (_proxy if kind == "proxy" else _clustered)(model, encoding, step)
    assert text in src
    gl, js = _gl(src, *args), np.asarray(page["ao"])
    errs = {"gl-numpy": np.abs(gl - want).max(), "js-numpy": np.abs(js - want).max(), "gl-js": np.abs(gl - js).max()}
    print(kind, encoding, {k: f"{v:.1e}" for k, v in errs.items()})
    assert max(errs.values()) <= TOL, errs
    assert np.ptp(want) > 0.1                                     # an AO that varies over the body

    # the comparison can fail: the broken chunk, in the GLSL 330 shader and in the page
    bad = _page(browser, _broken_copy(out, tmp_path, chunk), pose)
    assert text.replace(*BROKEN[chunk]) in bad["source"]
    assert np.abs(vw.page_bones(bad) - vw.page_bones(page)).max() < 1e-6     # the same pose: only the chunk differs
    broken = {"gl": np.abs(_gl(src.replace(*BROKEN[chunk]), *args) - want).max(),
              "js": np.abs(np.asarray(bad["ao"]) - want).max()}
    print("broken chunk", {k: f"{v:.1e}" for k, v in broken.items()})
    assert min(broken.values()) > 10 * TOL, broken


def test_the_chunks_go_in_whole_and_a_bad_template_or_chunk_is_refused(monkeypatch):
    js = chunks.js_module()
    for kind, (_, marker, export) in chunks.CHUNKS.items():
        text = chunks.chunk(kind)
        assert f"export const {export} = /* glsl */`\n{text}`;" in js
        src = chunks.assemble(f"#version 330 core\n{marker}\nvoid main() {{}}\n", kind)
        assert text.rstrip("\n") in src and marker not in src
        with pytest.raises(AomitsubaError, match="exactly once"):
            chunks.assemble("#version 330 core\nvoid main() {}\n", kind)
        with pytest.raises(AomitsubaError, match="exactly once"):
            chunks.assemble(f"{marker}\n{marker}\n", kind)
    assert set(chunks.runtime_files()) == {"aomitsuba-ao.js", "aomitsuba-step.js", chunks.JS_MODULE}
    real = chunks.chunk
    monkeypatch.setattr(chunks, "chunk", lambda kind: real(kind) + "// a `quoted` word\n")
    with pytest.raises(AomitsubaError, match="backtick"):
        chunks.js_module()
