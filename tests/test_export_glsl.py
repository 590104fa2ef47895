"""The GLSL shader, compiled and run headless (moderngl EGL, Mesa llvmpipe), against the Python model."""

import numpy as np
import pytest
from _export_data import fitted, fitted_body_regions, fitted_regional

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import glsl
from aomitsuba.export import quantize as qz
from aomitsuba.model import blend_weights

CASES = [("f32", "column"), ("f16", "column"), ("u8", "column"), ("u8", "vertex_cluster")]


def _check(model, x, fmt, scheme):
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme, region=getattr(model, "region_", None))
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


# ----- regional models: each vertex reads its region's m slots -----

@pytest.mark.parametrize("fmt,scheme", CASES)
def test_shader_matches_regional_model(fmt, scheme):
    model, x, _ = fitted_regional()
    r = _check(model, x[:24], fmt, scheme)
    assert r["vertices"] == 400


def test_shader_on_body_regions_of_procedural_character():
    """14 body regions, (5,5), m = 3: every region's blending on the real region layout."""
    model, x, _ = fitted_body_regions()
    assert len(model.region_centers_) == 14
    for fmt in ("f32", "u8"):
        _check(model, x[:8], fmt, "column")


def test_regional_uniforms_are_region_major():
    model, x, _ = fitted_regional()
    u = glsl.frame_uniforms(model, x[:5])
    m = glsl.n_active(model)
    assert u["ao_cluster"].shape == (5, 3 * m) and u["ao_weight"].shape == (5, 3 * m)
    assert u["ao_y"].shape == (5, 3 * m * 3)
    for r in range(3):   # slots r*m .. r*m+m-1 are region r's own blending
        idx, w, y = blend_weights(model.region_model(r), x[:5])
        assert np.array_equal(u["ao_cluster"][:, r * m:(r + 1) * m], idx)
        assert np.array_equal(u["ao_weight"][:, r * m:(r + 1) * m], w)
        assert np.array_equal(u["ao_y"][:, r * m * 3:(r + 1) * m * 3], y.reshape(5, -1))
    assert not np.array_equal(u["ao_cluster"][:, :m], u["ao_cluster"][:, m:2 * m])  # regions differ


def test_uniform_limit_is_guarded():
    model, _, _ = fitted_regional()
    q = qz.quantize(model.coef_, model.static_mask_, "f32")   # D = 3: R m (D+2) + 16 components
    assert "#define AO_R 3" in glsl.shader_source(q, 3, 3)
    glsl.shader_source(q, 3, 67)                               # 67*3*5 + 16 = 1021 <= 1024
    with pytest.raises(AomitsubaError, match="1036 vertex uniform components.*OpenGL 3.3 guarantees"):
        glsl.shader_source(q, 3, 68)


def test_shader_from_written_regional_aoz(tmp_path):
    """The region index and coefficients read back from a regional .aoz drive the shader."""
    from aomitsuba.export.aoz import load_aoz, read_aoz, save_aoz
    model, x, _ = fitted_regional()
    save_aoz(model, tmp_path / "r.aoz", "u8")
    aoz = read_aoz(tmp_path / "r.aoz")
    r = glsl.shader_agreement(model, aoz.coef, x[:8])
    assert r["max_abs_vs_python"] <= 1e-4 and r["excess"] <= 1e-4, r
    loaded = load_aoz(tmp_path / "r.aoz")  # the loaded model's own uniforms and region buffer
    gpu = glsl.run_shader(glsl.shader_source(aoz.coef, glsl.n_active(loaded), 3),
                          glsl.shader_buffers(aoz.coef, glsl.region_buffer(loaded)),
                          glsl.frame_uniforms(loaded, x[:8]), 400)
    assert np.abs(gpu - loaded.predict(x[:8])).max() <= 1e-4
