"""The GLSL shader, compiled and run headless (moderngl EGL, Mesa llvmpipe), against the Python model."""

import numpy as np
import pytest
from _export_data import fitted

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import glsl
from aomitsuba.export import quantize as qz

CASES = [("f32", "column"), ("f16", "column"), ("u8", "column"), ("u8", "vertex_cluster")]


def _check(model, x, fmt, scheme):
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme)
    r = glsl.shader_agreement(model, q, x)
    assert r["max_abs_vs_python"] <= 1e-4, r   # same quantized model, float32 arithmetic
    if fmt == "f32":
        assert r["max_abs_vs_f32"] <= 1e-4, r
    else:                                       # within the stated quantization bound
        assert r["excess"] <= 1e-4 and r["max_abs_vs_f32"] > 0, r
    return r


@pytest.mark.parametrize("fmt,scheme", CASES)
def test_shader_matches_model(fmt, scheme):
    model, x, _ = fitted()
    _check(model, x[:24], fmt, scheme)


@pytest.mark.parametrize("fmt", ["f32", "f16", "u8"])
def test_shader_on_procedural_character(fmt):
    from aomitsuba.character import load_character
    V = load_character("procedural").n_vertices
    model, x, _ = fitted(n_clusters=5, n_dims=5, n_vertices=V)
    _check(model, x[:8], fmt, "column")


def test_shader_on_makehuman_character():
    from aomitsuba.character import load_character
    from aomitsuba.character.assets import asset_path
    try:
        asset_path("3dobjs/base.obj")
    except AomitsubaError:
        pytest.skip("MakeHuman cache absent (aomitsuba assets fetch)")
    V = load_character("makehuman").n_vertices
    model, x, _ = fitted(n_clusters=5, n_dims=5, n_vertices=V)
    for fmt in ("f32", "u8"):
        _check(model, x[:4], fmt, "column")


def test_zero_dims_and_one_cluster():
    model, x, _ = fitted(n_clusters=1, n_dims=0)
    assert model.coef_.shape[2] == 1
    _check(model, x[:6], "u8", "column")


def test_uniforms_shapes():
    model, x, _ = fitted()
    u = glsl.frame_uniforms(model, x[:5])
    m = glsl.n_active(model)
    assert u["ao_cluster"].shape == (5, m) and u["ao_cluster"].dtype == np.int32
    assert u["ao_weight"].shape == (5, m) and np.allclose(u["ao_weight"].sum(1), 1)
    assert u["ao_y"].shape == (5, m * 3)


def test_source_is_specialized_and_bad_source_is_an_error():
    model, x, _ = fitted()
    q = qz.quantize(model.coef_, model.static_mask_, "u8")
    src = glsl.shader_source(q, 3)
    assert src.startswith("#version 330 core") and "#define AO_K 4" in src and "#define AO_D 3" in src
    with pytest.raises(AomitsubaError, match="GLSL compile"):
        glsl.run_shader(src.replace("clamp(ao", "clamp(undefined_name"), glsl.shader_buffers(q),
                        glsl.frame_uniforms(model, x[:1]), q.shape[1])


def test_shader_from_written_aoz(tmp_path):
    """The buffers of a file read back from disk drive the shader (the .glsl export's data)."""
    from aomitsuba.export.aoz import read_aoz, save_aoz
    model, x, _ = fitted()
    save_aoz(model, tmp_path / "m.aoz", "u8")
    r = glsl.shader_agreement(model, read_aoz(tmp_path / "m.aoz").coef, x[:8])
    assert r["max_abs_vs_python"] <= 1e-4 and r["excess"] <= 1e-4, r
