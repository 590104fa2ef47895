import numpy as np
import pytest
from model_data import piecewise_linear, smooth

from aomitsuba.errors import AomitsubaError, ParameterError
from aomitsuba.model import ClusteredAO, GlobalLinearAO, NearestClusterAO, RegionalAO, StaticAO, blend_weights


@pytest.mark.parametrize("cls", [ClusteredAO, NearestClusterAO])
def test_piecewise_linear_ao_is_recovered_exactly(cls):
    x, ao, blob, sample = piecewise_linear()
    model = cls(n_clusters=3, n_dims=2).fit(x, ao)
    assert (model.n_dims_ == 2).all()
    assert np.abs(model.predict(x) - ao).max() < 1e-6
    xt, aot, _ = sample(50, np.random.default_rng(1))       # fresh poses of the same pieces
    assert np.abs(model.predict(xt) - aot).max() < 1e-6


def test_deep_inside_a_cluster_only_its_model_is_used():
    x, ao, blob, _ = piecewise_linear()
    idx, w, y = blend_weights(ClusteredAO(3, 2).fit(x, ao), x)
    assert idx.shape == (len(x), 3) and y.shape == (len(x), 3, 2)
    np.testing.assert_array_equal(w[:, 0], 1.0)
    assert len(np.unique(np.stack([idx[:, 0], blob]), axis=1).T) == 3   # clusters = blobs


def _boundary_data():
    rng = np.random.default_rng(0)
    centers = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 1.5, 0], [0, -1.5, 0.5]])
    blob = rng.integers(0, 4, 800)
    x = centers[blob] + 0.35 * rng.normal(size=(800, 3))
    slopes = rng.normal(size=(4, 3, 20)) * 0.05
    ao = 0.2 + 0.15 * blob[:, None] + np.einsum("fp,fpv->fv", x, slopes[blob])
    return x.astype(np.float32), ao.astype(np.float32)


def _max_jump(model, start, end, n):
    path = start + np.linspace(0, 1, n)[:, None] * (end - start)
    return np.abs(np.diff(model.predict(path), axis=0)).max()


@pytest.mark.parametrize("n_blend", [2, 3])
def test_blending_is_continuous_where_the_nearest_cluster_changes(n_blend):
    x, ao = _boundary_data()
    mls = ClusteredAO(n_clusters=4, n_dims=3, n_blend=n_blend).fit(x, ao)
    nearest = NearestClusterAO(n_clusters=4, n_dims=3).fit(x, ao)
    start, end = np.array([-2.0, -1.0, 0.2]), np.array([2.0, 2.0, -0.1])
    # the path does cross boundaries: the nearest cluster changes along it
    path = start + np.linspace(0, 1, 2001)[:, None] * (end - start)
    assert len(np.unique(blend_weights(mls, path)[0][:, 0])) >= 2
    jumps = [_max_jump(mls, start, end, n) for n in (201, 2001, 20001)]
    # Lipschitz: the largest step shrinks in proportion to the step length
    assert jumps[2] < 2e-3 and jumps[1] / jumps[2] > 5 and jumps[0] / jumps[1] > 5, jumps
    near = [_max_jump(nearest, start, end, n) for n in (201, 2001, 20001)]
    assert min(near) > 0.05, near       # no blending: a jump that does not shrink


def test_ridge_keeps_a_three_pose_cluster_finite():
    rng = np.random.default_rng(0)
    main = rng.normal(size=(200, 4))
    far = np.array([100.0, 0, 0, 0]) + np.array([[0, 0, 0, 0], [0, 1.0, 0, 0], [0, 2.0, 1e-4, 0]])
    x = np.concatenate([main, far]).astype(np.float32)
    ao = (0.5 + 0.01 * rng.normal(size=(203, 30))).astype(np.float32)
    gcv = ClusteredAO(n_clusters=2, n_dims=3, n_blend=2).fit(x, ao)
    small = int(np.argmin(np.bincount(blend_weights(gcv, x)[0][:, 0], minlength=2)))
    assert gcv.n_dims_[small] == 2                    # capped by the cluster's size - 1
    assert np.isfinite(gcv.coef_).all() and gcv.ridge_[small] > 0
    assert np.abs(gcv.coef_[small, :, 1:]).max() < 1.0
    assert np.abs(gcv.predict(x[-3:]) - 0.5).max() < 0.05
    # without the ridge the nearly collinear cluster's slopes blow up
    plain = ClusteredAO(n_clusters=2, n_dims=3, n_blend=2, ridge=0.0).fit(x, ao)
    assert np.abs(plain.coef_[small, :, 1:]).max() > 100.0


def test_static_vertices_get_a_constant_model():
    x, ao, _ = smooth()
    model = ClusteredAO(3, 3).fit(x, ao)
    static = model.static_mask_
    assert static[:30].all() and not static[30:].any()
    np.testing.assert_array_equal(model.coef_[:, static, 1:], 0.0)
    np.testing.assert_allclose(model.coef_[:, static, 0], 1.0)


def test_baselines_share_the_api_and_rank_sensibly():
    x, ao, seq = smooth(f=900)
    tr, te = seq < 4, seq >= 4
    err = {}
    for m in (StaticAO(), GlobalLinearAO(), NearestClusterAO(5, 3), ClusteredAO(5, 3)):
        pred = m.fit(x[tr], ao[tr]).predict(x[te])
        assert pred.shape == ao[te].shape and pred.dtype == np.float32
        assert pred.min() >= 0 and pred.max() <= 1
        err[type(m).__name__] = np.abs(pred - ao[te]).mean()
    assert err["StaticAO"] > max(err["GlobalLinearAO"], err["ClusteredAO"])
    g = GlobalLinearAO().fit(x, ao)
    assert g.coef_.shape == (1, 300, 9) and g.n_dims_[0] <= 8


def test_sample_weight_zero_drops_frames():
    x, ao, _ = smooth()
    w = np.ones(len(x))
    w[::2] = 0
    a = ClusteredAO(3, 3, n_init=2).fit(x, ao, sample_weight=w).coef_
    assert np.isfinite(a).all()
    with pytest.raises(AomitsubaError, match="sample_weight"):
        ClusteredAO(3, 3).fit(x, ao, sample_weight=-w)


@pytest.mark.parametrize("kwargs, match", [
    ({"n_clusters": 10}, "exceeds the 5 training frames"),
    ({"n_dims": -1}, "n_dims must be an integer >= 0"),
    ({"n_clusters": 0}, "n_clusters must be a positive integer"),
    ({"n_blend": 0}, "n_blend"),
    ({"ridge": -1.0}, "ridge"),
    ({"feature_scaling": "minmax"}, "feature_scaling must be one of none, std"),
    ({"reduction": "ica"}, "reduction must be one of pca, rrr"),
])
def test_bad_parameters_are_clear_errors(kwargs, match):
    rng = np.random.default_rng(0)
    with pytest.raises(AomitsubaError, match=match):
        ClusteredAO(**{"n_clusters": 2, **kwargs}).fit(rng.normal(size=(5, 3)), rng.uniform(size=(5, 4)))


def test_bad_input_shapes_are_clear_errors():
    with pytest.raises(AomitsubaError, match="same F"):
        ClusteredAO(2, 2).fit(np.zeros((5, 3)), np.zeros((4, 2)))
    with pytest.raises(AomitsubaError, match="more than the distinct"):
        ClusteredAO(3, 1).fit(np.zeros((5, 3)), np.zeros((5, 2)))
    model = ClusteredAO(2, 1).fit(np.random.default_rng(0).normal(size=(9, 3)), np.zeros((9, 2)))
    with pytest.raises(AomitsubaError, match="expects"):
        model.predict(np.zeros((3, 4)))


def test_reduced_coordinates_are_clamped_to_the_training_range():
    x, ao, _ = smooth()
    model = ClusteredAO(4, 3, y_margin=0.1).fit(x, ao)
    k, d = model.y_lo_.shape
    assert (k, d) == (4, 3) and (model.y_lo_ <= model.y_hi_).all()
    idx, _, y = blend_weights(model, x)
    own = y[:, 0]                               # training frames in their nearest cluster
    lo, hi = model.y_lo_[idx[:, 0]], model.y_hi_[idx[:, 0]]
    assert ((own >= lo) & (own <= hi)).all()
    width = model.y_hi_ - model.y_lo_
    assert (width[model.n_dims_ > 0] > 0).all()
    # a pose far outside: its coordinates sit on the range's faces, AO stays bounded like
    # the prediction at the clamped pose, while the unclamped model extrapolates
    far = (x[:5] + 50.0 * (x[:5] - x.mean(0))).astype(np.float32)
    idx_f, _, y_f = blend_weights(model, far)
    assert ((y_f >= model.y_lo_[idx_f]) & (y_f <= model.y_hi_[idx_f])).all()
    free = ClusteredAO(4, 3, y_margin=None).fit(x, ao)
    np.testing.assert_array_equal(free.coef_, model.coef_)
    y_free = blend_weights(free, far)[2]
    assert np.abs(y_free).max() > 10 * np.abs(y_f).max()


def test_clamp_margin_widens_the_range():
    x, ao, _ = smooth()
    tight = ClusteredAO(3, 2, y_margin=0.0).fit(x, ao)
    wide = ClusteredAO(3, 2, y_margin=0.5).fit(x, ao)
    np.testing.assert_allclose(wide.y_hi_ - wide.y_lo_, 2.0 * (tight.y_hi_ - tight.y_lo_), rtol=1e-5, atol=1e-6)
    with pytest.raises(AomitsubaError, match="y_margin"):
        ClusteredAO(3, 2, y_margin=-0.1).fit(x, ao)


def test_feature_scaling_none_centres_only_and_std_zscores():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(200, 4)) * np.array([1.0, 0.01, 3.0, 0.0])
    ao = 0.5 + 0.1 * np.tanh(x[:, :1]) + np.zeros((1, 6))
    plain = ClusteredAO(n_clusters=2, n_dims=2).fit(x, ao)
    assert np.array_equal(plain.feature_scale_, np.ones(4, np.float32))
    np.testing.assert_allclose(plain.feature_mean_, x.mean(0), atol=1e-6)
    z = ClusteredAO(n_clusters=2, n_dims=2, feature_scaling="std").fit(x, ao)
    np.testing.assert_allclose(z.feature_scale_, [*x.std(0)[:3], 1.0], rtol=1e-5)


def test_rrr_finds_the_low_variance_direction_that_drives_ao():
    # AO depends only on feature 1 (small spread); feature 0 varies 30x more and is irrelevant.
    # PCA to 1 dim keeps feature 0 and loses the signal; reduced-rank regression keeps feature 1.
    rng = np.random.default_rng(4)
    x = rng.normal(size=(300, 3)) * np.array([3.0, 0.1, 1.0])
    ao = 0.5 + np.outer(x[:, 1], np.linspace(0.5, 1.5, 8))
    groups = np.repeat(np.arange(6), 50)
    pca = ClusteredAO(n_clusters=1, n_dims=1, y_margin=None).fit(x, ao, groups=groups)
    rrr = ClusteredAO(n_clusters=1, n_dims=1, y_margin=None, reduction="rrr").fit(x, ao, groups=groups)
    np.testing.assert_allclose(np.abs(rrr.pca_components_[0, 0]), [0, 1, 0], atol=1e-3)
    assert np.abs(rrr.predict(x) - ao).max() < 1e-3
    assert np.abs(pca.predict(x) - ao).mean() > 20 * np.abs(rrr.predict(x) - ao).mean()
    again = ClusteredAO(n_clusters=3, n_dims=2, reduction="rrr").fit(x, ao, groups=groups)
    comps = again.pca_components_.astype(np.float64)
    for k in range(3):   # orthonormal rows, as the state contract says
        dk = again.n_dims_[k]
        np.testing.assert_allclose(comps[k, :dk] @ comps[k, :dk].T, np.eye(dk), atol=1e-5)


def test_relevance_scaling_clusters_where_ao_changes():
    # Two pose blobs along feature 0 (AO a different linear function in each) and two along
    # feature 1 (10x wider, AO ignores it). Centred features: k-means splits feature 1 and
    # each cluster mixes both AO pieces; weighed by relevance it splits feature 0 and the
    # piecewise-linear AO is recovered.
    rng = np.random.default_rng(5)
    n = 400
    b0, b1 = rng.integers(0, 2, n), rng.integers(0, 2, n)
    x = np.stack([np.where(b0, 1.0, -1.0) + 0.1 * rng.normal(size=n),
                  np.where(b1, 10.0, -10.0) + rng.normal(size=n)], axis=1)
    ao = np.where(b0, 0.3 + 0.1 * (x[:, 0] - 1), 0.7 - 0.2 * (x[:, 0] + 1))[:, None] * np.ones((1, 5))
    params = dict(n_clusters=2, n_dims=2, ridge=0.0, n_blend=1, y_margin=None)
    rel = ClusteredAO(feature_scaling="relevance", **params).fit(x, ao)
    plain = ClusteredAO(**params).fit(x, ao)
    assert rel.feature_scale_[0] == 1.0 and rel.feature_scale_[1] > 100
    assert np.abs(rel.predict(x) - ao).max() < 1e-5
    assert np.abs(plain.predict(x) - ao).mean() > 1e-2


def test_rrr_ignores_directions_along_which_the_poses_barely_vary():
    # Feature 1 barely varies (1e-7, a joint that never moves) and AO ignores it. With lambda
    # 0 the regression coefficient along it is noise / 1e-7; the RRR direction must still be
    # feature 0, which drives AO, not the near-null feature 1.
    rng = np.random.default_rng(6)
    x = np.stack([rng.normal(size=300), 1e-7 * rng.normal(size=300), rng.normal(size=300)], axis=1)
    ao = 0.5 + np.outer(0.1 * np.tanh(x[:, 0]), np.linspace(0.5, 1.5, 8))
    ao += 0.01 * rng.normal(size=ao.shape)
    m = ClusteredAO(n_clusters=1, n_dims=1, ridge=0.0, reduction="rrr", y_margin=None).fit(x, ao)
    np.testing.assert_allclose(np.abs(m.pca_components_[0, 0]), [1, 0, 0], atol=0.05)
    assert np.abs(m.coef_).max() < 10


def test_nearest_cluster_of_a_fitted_model_is_the_unblended_refit():
    """NearestClusterAO.of(fitted) predicts what NearestClusterAO fitted alike predicts."""
    from model_data import smooth

    from aomitsuba.model import ClusteredAO, NearestClusterAO
    x, ao, seq = smooth(f=300, v=30)
    m = ClusteredAO(n_clusters=3, n_dims=2).fit(x, ao, groups=seq)
    near = NearestClusterAO.of(m)
    assert near.n_blend == 1 and m.n_blend != 1
    ref = NearestClusterAO(n_clusters=3, n_dims=2).fit(x, ao, groups=seq)
    assert np.allclose(near.predict(x), ref.predict(x), atol=1e-6)
    assert not np.allclose(near.predict(x), m.predict(x), atol=1e-4)


@pytest.mark.parametrize("make", [lambda: ClusteredAO(n_clusters=3, n_dims=2),
                                  lambda: NearestClusterAO(n_clusters=3, n_dims=2),
                                  lambda: RegionalAO(regions=np.arange(30) % 2, n_clusters=3, n_dims=2)])
def test_without_blending_is_the_model_with_n_blend_1(make):
    """model.baselines.without_blending (the validation's pop without blending) predicts what
    the fitted model with ``n_blend = 1`` set on a copy predicted, and leaves the model as it was."""
    import copy

    from model_data import smooth

    from aomitsuba.model.baselines import without_blending
    x, ao, seq = smooth(f=300, v=30)
    m = make().fit(x, ao, groups=seq)
    before = m.predict(x)
    old = copy.copy(m)
    old.n_blend = 1
    near = without_blending(m)
    assert near.n_blend == 1 and type(near) is (RegionalAO if isinstance(m, RegionalAO) else NearestClusterAO)
    np.testing.assert_array_equal(near.predict(x), old.predict(x))
    np.testing.assert_array_equal(m.predict(x), before)


@pytest.mark.parametrize("make", [
    lambda: ClusteredAO(n_clusters=0), lambda: ClusteredAO(ridge="often"),
    lambda: NearestClusterAO(n_blend=2), lambda: RegionalAO(regions=[0, 1])])
def test_bad_parameters_are_value_errors(make):
    """scikit-learn raises ValueError for impossible parameters; so do these (and the CLI,
    catching AomitsubaError, still prints them as one line)."""
    x = np.random.default_rng(0).normal(size=(12, 4)).astype(np.float32)
    a = np.random.default_rng(1).uniform(size=(12, 5)).astype(np.float32)
    with pytest.raises(ValueError) as e:
        make().fit(x, a)
    assert isinstance(e.value, ParameterError) and isinstance(e.value, AomitsubaError)
