"""RegionalAO: the clustered model with one reduction per vertex region."""

from dataclasses import replace

import numpy as np
import pytest
from model_data import piecewise_linear

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import load_model_file as load_model
from aomitsuba.model import ClusteredAO, RegionalAO, body_regions
from aomitsuba.model.io import model_bytes, save_model


def two_region_data(f=200, p=6, v=20, seed=0):
    """Region 0's AO is linear in feature 0, region 1's in feature 5 (a low-variance one):
    one shared direction per cluster cannot serve both, one per region can."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(f, p)) * np.array([1.0, 3.0, 3.0, 3.0, 3.0, 0.5])
    slopes = rng.uniform(0.02, 0.05, v)
    ao = np.empty((f, v))
    ao[:, : v // 2] = 0.5 + x[:, :1] * slopes[: v // 2]
    ao[:, v // 2:] = 0.5 + x[:, 5:6] * slopes[v // 2:]
    regions = np.repeat([7, 3], v // 2)     # any labels
    return x.astype(np.float32), ao.astype(np.float32), regions


def test_one_direction_per_region_recovers_what_a_shared_one_cannot():
    x, ao, regions = two_region_data()
    params = dict(n_clusters=1, n_dims=1, ridge=0.0, reduction="rrr", y_margin=None,
                  feature_scaling="none")
    reg = RegionalAO(regions=regions, **params).fit(x, ao)
    shared = ClusteredAO(**params).fit(x, ao)
    assert np.abs(reg.predict(x) - ao).max() < 1e-5
    assert np.abs(shared.predict(x) - ao).mean() > 1e-3
    assert reg.region_.tolist() == [1] * 10 + [0] * 10        # labels relabelled in sorted order
    assert reg.region_pca_components_.shape == (2, 1, 1, 6)


def test_piecewise_linear_ao_is_recovered_exactly_per_region():
    x, ao, _, _ = piecewise_linear()
    regions = np.arange(ao.shape[1]) % 3
    m = RegionalAO(regions=regions, n_clusters=3, n_dims=2, ridge=0.0, n_blend=1).fit(x, ao)
    assert np.abs(m.predict(x) - ao).max() < 1e-5


def test_one_region_is_the_clustered_model():
    x, ao, _, _ = piecewise_linear(noise=0.01)
    groups = np.arange(len(x)) // 50
    for red, scaling in (("pca", "none"), ("rrr", "relevance")):
        params = dict(n_clusters=3, n_dims=2, reduction=red, feature_scaling=scaling)
        a = RegionalAO(**params).fit(x, ao, groups=groups).predict(x)
        b = ClusteredAO(**params).fit(x, ao, groups=groups).predict(x)
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_drjit_agrees_with_numpy_and_the_file_round_trips(tmp_path):
    x, ao, regions = two_region_data()
    m = RegionalAO(regions=regions, n_clusters=3, n_dims=2).fit(x, ao, groups=np.arange(len(x)) // 20)
    ref = m.predict(x)
    np.testing.assert_allclose(m.predict(x, backend="drjit"), ref, atol=1e-5)
    path = save_model(m, tmp_path / "m.npz")
    back = load_model(path)
    assert isinstance(back, RegionalAO) and back.regions.tolist() == m.region_.tolist()
    np.testing.assert_array_equal(back.predict(x), ref)
    assert model_bytes(back) == model_bytes(m)


def test_a_tampered_file_is_rejected(tmp_path):
    x, ao, regions = two_region_data()
    path = save_model(RegionalAO(regions=regions, n_clusters=2, n_dims=1).fit(x, ao), tmp_path / "m.npz")
    with np.load(path) as z:
        arrays = dict(z)
    arrays["region_"] = arrays["region_"][:-1]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(AomitsubaError, match="checksum"):
        load_model(tmp_path / "bad.npz")


def test_bytes_count_every_regions_model_and_the_region_index():
    x, ao, regions = two_region_data()
    one = RegionalAO(n_clusters=2, n_dims=2).fit(x, ao)
    two = RegionalAO(regions=regions, n_clusters=2, n_dims=2).fit(x, ao)
    k, d, p, v = 2, 2, x.shape[1], ao.shape[1]
    # the second region's standardizer, centres, scales, bases, clamp ranges and dims, and
    # a second static mask of 10 bits (2 bytes where one of 20 bits took 3)
    per_region = 4 * (2 * p + k * (2 * p + 1) + k * d * (p + 2)) + 4 * k
    assert model_bytes(two) - model_bytes(one) == per_region + 2 + 2 - 3
    assert model_bytes(one) == model_bytes(one.region_model(0)) + 4 * v


@pytest.mark.parametrize("regions", [np.zeros(5, int), np.zeros(20, float), np.zeros((20, 1), int)])
def test_bad_regions_are_clear_errors(regions):
    x, ao, _ = two_region_data()
    with pytest.raises(AomitsubaError, match="regions must be"):
        RegionalAO(regions=regions).fit(x, ao)


def test_a_regional_model_exports_and_loads_back(tmp_path):
    from aomitsuba.export.exporter import export
    x, ao, regions = two_region_data()
    m = RegionalAO(regions=regions, n_clusters=2, n_dims=1).fit(x, ao)
    res = export(m, tmp_path / "m.aoz", "aoz")
    assert isinstance(res.model, RegionalAO) and res.model.region_.tolist() == m.region_.tolist()
    np.testing.assert_array_equal(load_model(tmp_path / "m.aoz").predict(x), m.predict(x))


def test_body_regions_of_the_procedural_character():
    from aomitsuba.character.procedural import build_procedural
    from aomitsuba.character.regions import BODY_REGIONS
    ch = build_procedural()
    reg = body_regions(ch)
    assert reg.shape == (len(ch.vertices),) and reg.min() >= 0 and reg.max() < len(BODY_REGIONS)
    names = list(BODY_REGIONS)
    dominant = np.asarray(ch.skeleton.names)[ch.weights.argmax(1)]
    assert all(b in BODY_REGIONS[names[r]] for b, r in zip(dominant, reg))
    assert len(np.unique(reg)) >= 10
    # bones with names that say nothing: the regions come from the skeleton's topology, the same
    renamed = replace(ch, skeleton=replace(ch.skeleton, names=tuple(f"Bone{i}" for i in range(len(ch.skeleton)))))
    assert renamed.humanoid.naming == "topology"
    np.testing.assert_array_equal(body_regions(renamed), reg)


def test_evaluate_reports_a_regional_model():
    from aomitsuba.model.evaluate import evaluate_model
    x, ao, regions = two_region_data()
    m = RegionalAO(regions=regions, n_clusters=2, n_dims=1).fit(x, ao)
    rep = evaluate_model(m, x, ao, backend="numpy")
    assert rep["model_bytes"] == model_bytes(m) and rep["mean_abs_error"] < 0.01


def test_blending_is_continuous_in_every_region():
    """Each region blends its own clusters: along a pose path on which every region's nearest
    cluster changes, the largest step shrinks with the step length (no jump)."""
    rng = np.random.default_rng(0)
    centers = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 1.5, 0], [0, -1.5, 0.5]])
    blob = rng.integers(0, 4, 800)
    x = (centers[blob] + 0.35 * rng.normal(size=(800, 3))).astype(np.float32)
    slopes = rng.normal(size=(4, 3, 20)) * 0.05
    ao = 0.2 + 0.15 * blob[:, None] + np.einsum("fp,fpv->fv", x, slopes[blob])
    ao[:, 10:] = 0.6 + 0.1 * np.tanh(x[:, 1:2] * 2)  # region 1 depends on another direction
    model = RegionalAO(np.repeat([0, 1], 10), n_clusters=4, n_dims=2, n_blend=2).fit(x, ao.astype(np.float32))
    start, end = np.array([-2.0, -1.0, 0.2]), np.array([2.0, 2.0, -0.1])
    from aomitsuba.model import blend_weights
    path = start + np.linspace(0, 1, 2001)[:, None] * (end - start)
    for r in range(2):
        assert len(np.unique(blend_weights(model.region_model(r), path)[0][:, 0])) >= 2, r
    jumps = []
    for n in (201, 2001, 20001):
        p = start + np.linspace(0, 1, n)[:, None] * (end - start)
        jumps.append(np.abs(np.diff(model.predict(p), axis=0)).max())
    assert jumps[2] < 2e-3 and jumps[1] / jumps[2] > 5 and jumps[0] / jumps[1] > 5, jumps


def test_regions_are_a_method_of_every_estimator():
    """One polymorphic n_regions / region_models: a RegionalAO's regions, [self] otherwise."""
    import numpy as np

    from aomitsuba.model import ClusteredAO, RegionalAO
    from aomitsuba.model.baselines import StaticAO
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 6)).astype(np.float32)
    a = rng.uniform(size=(40, 9)).astype(np.float32)
    regional = RegionalAO(regions=np.arange(9) % 3, n_clusters=2, n_dims=2).fit(x, a)
    assert regional.per_region_state and regional.n_regions == 3
    parts = regional.region_models()
    assert [m.coef_.shape[1] for m in parts] == [3, 3, 3]
    for m in (ClusteredAO(n_clusters=2, n_dims=2).fit(x, a), StaticAO().fit(x, a)):
        assert not m.per_region_state and m.n_regions == 1 and m.region_models() == [m]
