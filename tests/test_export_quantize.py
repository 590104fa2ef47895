import numpy as np
import pytest
from _export_data import fitted, fitted_regional

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import quantize as qz
from aomitsuba.model import blend_weights

CASES = [("f32", "column"), ("f16", "column"), ("u8", "column"), ("u8", "vertex_cluster")]


@pytest.mark.parametrize("fmt,scheme", CASES)
def test_ao_error_within_stated_bound(fmt, scheme):
    model, x, _ = fitted()
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme)
    delta = qz.coef_error_bound(q)
    coef = qz.dequantize(q)
    # per coefficient
    assert np.all(np.abs(coef - model.coef_) <= delta + 1e-7)
    # per vertex and frame, through the blended prediction
    err = np.abs(qz.quantized_model(model, q).predict(x) - model.predict(x))
    bound = qz.ao_error_bound(delta, *blend_weights(model, x))
    assert np.all(err <= bound + 1e-6)
    if fmt == "f32":
        assert err.max() == 0
    else:  # the bound is attained to within a small factor somewhere (not vacuous)
        assert 0 < err.max() and bound.max() < 20 * err.max()


def test_static_vertices_pruned_and_exactly_restored():
    model, _, _ = fitted()
    assert model.static_mask_.sum() >= 50
    for fmt in ("f32", "f16", "u8"):
        q = qz.quantize(model.coef_, model.static_mask_, fmt)
        assert np.array_equal(q.static_mask, model.static_mask_)
        assert q.data.shape[0] == len(model.static_mask_) - model.static_mask_.sum()
        coef = qz.dequantize(q)
        assert np.all(coef[:, q.static_mask, 1:] == 0)
        assert np.all(coef[:, q.static_mask, 0] == coef[:1, q.static_mask, 0])


def test_pruning_only_constant_vertices():
    model, _, _ = fitted()
    lying = np.ones(model.coef_.shape[1], bool)  # claims every vertex is static
    q = qz.quantize(model.coef_, lying, "f32")
    assert np.array_equal(q.static_mask, qz.constant_vertices(model.coef_))
    assert np.array_equal(qz.dequantize(q), model.coef_)


def test_sizes_shrink_by_format():
    model, _, _ = fitted()
    n = {f: qz.quantize(model.coef_, model.static_mask_, f).nbytes for f in ("f32", "f16", "u8")}
    assert n["f16"] <= 0.51 * n["f32"] and n["u8"] <= 0.27 * n["f32"]


def test_u8_column_grid_keeps_zero_exact():
    model, _, _ = fitted()
    q = qz.quantize(model.coef_, model.static_mask_, "u8", prune=False)
    coef = qz.dequantize(q)
    zero = model.coef_ == 0
    assert zero.any() and np.all(coef[zero] == 0)


def test_f16_overflow_and_bad_format_are_errors():
    coef = np.zeros((1, 3, 2), np.float32)
    coef[0, 1, 1] = 1e6
    with pytest.raises(AomitsubaError, match="float16 range"):
        qz.quantize(coef, None, "f16")
    with pytest.raises(AomitsubaError, match="unknown quantization"):
        qz.quantize(coef, None, "u4")


def test_trim_to_budget_shrinks_dims_then_clusters():
    model, x, ao = fitted(n_clusters=4, n_dims=3)
    size = lambda m: qz.quantize(m.coef_, m.static_mask_, "f32").nbytes
    full = size(model)
    trimmed, steps = qz.trim_to_budget(model, int(full * 0.6), size)
    assert size(trimmed) <= full * 0.6 and steps
    K, V, D1 = trimmed.coef_.shape
    assert trimmed.pca_components_.shape == (K, D1 - 1, x.shape[1])
    assert trimmed.n_clusters == K and trimmed.n_dims == D1 - 1
    pred = trimmed.predict(x)  # still a working model, and not absurd
    assert pred.shape == ao.shape and np.abs(pred - ao).mean() < 3 * np.abs(model.predict(x) - ao).mean()
    assert model.coef_.shape[2] == 4  # the original is untouched
    with pytest.raises(AomitsubaError, match="cannot fit"):
        qz.trim_to_budget(model, 10, size)


@pytest.mark.parametrize("fmt,scheme", CASES)
def test_regional_ao_error_within_bound_of_each_vertexs_region(fmt, scheme):
    from aomitsuba.model import state as st
    model, x, _ = fitted_regional()
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme, region=model.region_)
    err = np.abs(qz.quantized_model(model, q).predict(x) - model.predict(x))
    bound = qz.ao_error_bound(qz.coef_error_bound(q), *st.blend_weights(model, x), region=model.region_)
    assert np.all(err <= bound + 1e-6)
    for r in range(3):  # = the one-region bound of region r's own model on its vertices
        sub = model.region_model(r)
        cols = model.region_ == r
        one = qz.ao_error_bound(qz.coef_error_bound(q)[:, cols], *blend_weights(sub, x))
        np.testing.assert_allclose(bound[:, cols], one, rtol=1e-6)
    if fmt != "f32":
        assert 0 < err.max() and bound.max() < 20 * err.max()


def test_regional_trimming_is_per_region():
    """Each step drops, in every region, what that region's own model would drop."""
    model, x, ao = fitted_regional()
    for step in (qz.drop_last_dim, qz.drop_redundant_cluster):
        trimmed = step(model)
        for r in range(3):
            alone = step(model.region_model(r))
            part = trimmed.region_model(r)
            for n in ("centers_", "pca_components_", "n_dims_", "y_lo_", "coef_", "static_mask_"):
                assert np.array_equal(getattr(part, n), getattr(alone, n)), (step.__name__, r, n)
            assert np.array_equal(part.predict(x), alone.predict(x))
    size = lambda m: qz.quantize(m.coef_, m.static_mask_, "f32").nbytes
    trimmed, steps = qz.trim_to_budget(model, int(size(model) * 0.6), size)
    assert size(trimmed) <= size(model) * 0.6 and steps
    assert trimmed.region_centers_.shape[0] == 3 and np.array_equal(trimmed.region_, model.region_)
    from aomitsuba.model import StaticAO  # still uses the pose: better than the mean AO
    assert np.abs(trimmed.predict(x) - ao).mean() < np.abs(StaticAO().fit(x, ao).predict(x) - ao).mean() / 2


def test_u8_columns_are_per_region():
    """Region r's 8-bit coefficients are what quantizing its vertices alone gives, so a region
    with large slopes does not coarsen another's grid."""
    model, x, _ = fitted_regional()
    coef = model.coef_.copy()
    coef[:, model.region_ == 2, 1:] *= 100  # one region's slopes far larger
    q = qz.quantize(coef, model.static_mask_, "u8", region=model.region_)
    assert q.scale.shape == (3 * 4, 4) and q.column_regions == 3
    deq, delta = qz.dequantize(q), qz.coef_error_bound(q)
    for r in range(3):  # (static vertices share one grid of their own)
        cols = np.flatnonzero(model.region_ == r)
        alone = qz.quantize(coef[:, cols], model.static_mask_[cols], "u8")
        dyn = cols[~alone.static_mask]
        assert np.array_equal(deq[:, dyn], qz.dequantize(alone)[:, ~alone.static_mask])
        assert np.array_equal(delta[:, dyn], qz.coef_error_bound(alone)[:, ~alone.static_mask])
    shared = qz.quantize(coef, model.static_mask_, "u8")
    small = model.region_ != 2
    assert qz.coef_error_bound(shared)[:, small].max() > 50 * delta[:, small].max()
    one = qz.quantize(model.coef_, model.static_mask_, "u8", region=np.zeros(400, int))
    assert one.region is None and np.array_equal(one.data, qz.quantize(model.coef_, model.static_mask_, "u8").data)
