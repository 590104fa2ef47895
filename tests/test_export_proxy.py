"""Export of the proxy-sphere model: .aoz round trip, GLSL shader against Python, refusals."""

import json
import zipfile

import numpy as np
import pytest

from aomitsuba.character.procedural import build_procedural
from aomitsuba.errors import AomitsubaError
from aomitsuba.export import proxy
from aomitsuba.export.aoz import load_aoz, save_aoz
from aomitsuba.export.exporter import export
from aomitsuba.export.glsl import run_shader
from aomitsuba.model import ProxyAO
from aomitsuba.model.spheres import ProxyRig, design, features, skin_inputs
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def fitted():
    ch = build_procedural()
    rig = ProxyRig.of(ch, vertices_per_sphere=60)
    x = skin_inputs(ch, synthesize(frames=40, seed=5))
    g = design(features(rig, x))
    ao = np.clip(0.95 - 0.7 * g[..., 1:8].sum(-1) - 0.3 * g[..., 8], 0, 1).astype(np.float32)
    return ProxyAO(rig).fit(x, ao, groups=np.arange(len(x)) // 8), x, ao


@pytest.mark.parametrize("fmt", ["f32", "f16", "u8"])
def test_aoz_round_trip_predicts_the_quantized_model(fitted, tmp_path, fmt):
    m, x, ao = fitted
    path = tmp_path / f"m_{fmt}.aoz"
    save_aoz(m, path, fmt)
    back = load_aoz(path)
    want = proxy.dequantized_model(m, proxy.quantize(m, fmt)).predict(x)
    np.testing.assert_array_equal(back.predict(x), want)
    err = np.abs(back.predict(x) - ao).mean() - np.abs(m.predict(x) - ao).mean()
    assert err < {"f32": 1e-7, "f16": 2e-4, "u8": 2e-3}[fmt]


@pytest.mark.parametrize("fmt", ["f32", "u8"])
def test_shader_matches_python(fitted, fmt):
    pytest.importorskip("moderngl")
    m, x, _ = fitted
    try:
        r = proxy.shader_agreement(m, proxy.quantize(m, fmt), x[::10])
    except AomitsubaError as e:
        if "OpenGL context" in str(e):
            pytest.skip(str(e))
        raise
    assert r["max_abs_vs_python"] < 2e-3, r


def test_export_writes_glsl_and_aoz_and_refuses_trimming(fitted, tmp_path):
    m, _, _ = fitted
    res = export(m, tmp_path / "m.glsl", "glsl", "u8")
    assert sorted(p.rsplit(".", 1)[1] for p in res.files) == ["aoz", "glsl"]
    assert isinstance(res.model, ProxyAO)
    with pytest.raises(AomitsubaError, match="max-bytes"):
        export(m, tmp_path / "n.aoz", "aoz", max_bytes=1000)
    assert not (tmp_path / "n.aoz").exists()


@pytest.mark.parametrize("fmt", ["f32", "f16", "u8"])
def test_gltf_round_trip_and_validator(fitted, tmp_path, fmt):
    m, x, _ = fitted
    m.meta_ = {"character": "procedural"}
    res = export(m, tmp_path / "m.glb", "gltf", fmt)
    want = proxy.dequantized_model(m, proxy.quantize(m, fmt)).predict(x[:5])
    np.testing.assert_allclose(res.model.predict(x[:5]), want, atol=1e-4)
    from aomitsuba.export.validator import validate_glb
    try:
        report = validate_glb(tmp_path / "m.glb")
    except AomitsubaError as e:
        pytest.skip(f"glTF validator unavailable: {e}")
    assert report["issues"]["numErrors"] == 0


def test_a_corrupt_proxy_aoz_is_one_line(fitted, tmp_path):
    m, _, _ = fitted
    path = tmp_path / "m.aoz"
    save_aoz(m, path, "u8")
    with zipfile.ZipFile(path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    man = json.loads(files["manifest.json"])
    del man["arrays"]["rig.sphere_group"]
    files["manifest.json"] = json.dumps(man).encode()
    bad = tmp_path / "bad.aoz"
    with zipfile.ZipFile(bad, "w") as z:
        for n, d in files.items():
            z.writestr(n, d)
    with pytest.raises(AomitsubaError, match="missing arrays rig.sphere_group"):
        load_aoz(bad)


def test_shader_lists_are_the_tables_rows_and_every_sphere_lists_give_the_same_ao(fitted):
    from aomitsuba.model.spheres import IGNORED
    m, x, _ = fitted
    t = m.rig_.sphere_group
    lists, counts = proxy.sphere_lists(m.rig_)
    assert lists.dtype == np.uint8 and counts.dtype == np.uint8 and lists.shape[0] == len(t)
    for j in range(len(t)):
        assert lists[j, :counts[j]].tolist() == np.flatnonzero(t[j] != IGNORED).tolist()
    assert counts.max() < t.shape[1]                     # the default share cut something
    every, n = proxy.sphere_lists(m.rig_, every_sphere=True)
    assert (n == t.shape[1]).all() and (every == np.arange(t.shape[1])).all()
    pytest.importorskip("moderngl")
    q = proxy.quantize(m, "f32")
    buffers = proxy.shader_buffers(q, m.rig_)
    uniforms = proxy.frame_uniforms(m.rig_, x[:3])
    try:
        cut = run_shader(proxy.shader_source(q, m.rig_), buffers, uniforms, len(m.rig_.vertices))
    except AomitsubaError as e:
        if "OpenGL context" in str(e):
            pytest.skip(str(e))
        raise
    full = run_shader(proxy.shader_source(q, m.rig_, every_sphere=True),
                      proxy.shader_buffers(q, m.rig_, every_sphere=True), uniforms, len(m.rig_.vertices))
    np.testing.assert_allclose(full, cut, atol=1e-6)
