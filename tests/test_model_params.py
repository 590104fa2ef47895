"""The estimators as scikit-learn expects: every hyper-parameter through ``__init__`` (so
``get_params``/``set_params``/``clone`` see them), fitted state only with a trailing
underscore, and loaders that rebuild an estimator from its saved parameters."""

import numpy as np
import pytest
from sklearn.base import clone

from aomitsuba.errors import ParameterError
from aomitsuba.model import ESTIMATORS, METHODS, ClusteredAO, GlobalLinearAO, NearestClusterAO, StaticAO, make_estimator
from aomitsuba.model.spheres import ProxyRig


def same_params(a, b, rig_atol=0.0) -> bool:
    """get_params equal, arrays (``regions``) by value and a rig by its arrays (to ``rig_atol``)."""
    pa, pb = a.get_params(), b.get_params()
    if pa.keys() != pb.keys():
        return False
    for k, x in pa.items():
        y = pb[k]
        if isinstance(x, ProxyRig) or isinstance(y, ProxyRig):
            ok = isinstance(x, ProxyRig) and isinstance(y, ProxyRig) and all(
                u.shape == v.shape and np.allclose(u, v, rtol=0, atol=rig_atol)
                for u, v in zip(x.arrays().values(), y.arrays().values()))
        elif isinstance(x, (np.ndarray, list)) or isinstance(y, (np.ndarray, list)):
            ok = np.array_equal(x, y)
        else:
            ok = type(x) is type(y) and x == y
        if not ok:
            return False
    return True


@pytest.fixture(scope="module")
def rig():
    from aomitsuba.character.procedural import build_procedural
    return ProxyRig.of(build_procedural(), vertices_per_sphere=60)


def estimator(method, rig):
    """make_estimator's estimator of ``method`` with non-default knobs where they apply."""
    return make_estimator(method, 3, 2, blend=2, seed=1, reduction="rrr", regions=np.arange(30) % 3,
                          rig=rig, ridge=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_clone_round_trips_get_params(method, rig):
    est = estimator(method, rig)
    twin = clone(est)
    assert type(twin) is type(est) and twin is not est
    assert same_params(twin, est)
    assert same_params(clone(est).set_params(**est.get_params()), est)
    assert not [k for k in vars(est) if k.endswith("_")]       # no fitted state before fit


@pytest.mark.parametrize("cls", list(ESTIMATORS.values()))
def test_init_sets_exactly_its_parameters(cls):
    """scikit-learn's rule: ``__init__`` stores its arguments and nothing else, and no value
    a baseline is fixed to hides as a class attribute (``get_params`` would not see it)."""
    est = cls()
    assert set(vars(est)) == set(est.get_params())
    names = set(cls._get_param_names()) | set(ClusteredAO._get_param_names() if issubclass(cls, ClusteredAO) else ())
    assert names <= set(est.get_params())
    assert not [(k.__name__, n) for k in cls.__mro__ for n in names & set(vars(k))]


@pytest.mark.parametrize("make, msg", [(lambda: StaticAO().set_params(n_clusters=2), "StaticAO is one cluster"),
                                       (lambda: StaticAO(n_dims=1), "StaticAO is one cluster"),
                                       (lambda: GlobalLinearAO(n_clusters=3), "GlobalLinearAO is one cluster"),
                                       (lambda: NearestClusterAO().set_params(n_blend=3), "blends nothing")])
def test_a_baseline_refuses_to_be_another_model(make, msg):
    from model_data import smooth
    x, ao, _ = smooth(f=60, v=10)
    with pytest.raises(ParameterError, match=msg):
        make().fit(x, ao)


def test_fixed_values_are_the_defaults_and_predict_as_before():
    """The baselines' fixed values, now parameters, are what they were as class attributes."""
    assert {k: StaticAO().get_params()[k] for k in ("n_clusters", "n_dims", "n_blend", "ridge", "y_margin")} == \
        {"n_clusters": 1, "n_dims": 0, "n_blend": 1, "ridge": "gcv", "y_margin": 0.0}
    assert (GlobalLinearAO().n_clusters, GlobalLinearAO().n_init, NearestClusterAO().blend_width) == (1, 1, 1.0)
    from model_data import smooth
    x, ao, seq = smooth(f=120, v=20)
    s = StaticAO().fit(x, ao)
    np.testing.assert_allclose(s.predict(x[:3]), np.broadcast_to(ao.mean(0), (3, 20)), atol=1e-6)


@pytest.fixture(scope="module")
def fitted_models(rig):
    """{method: (fitted estimator, its inputs)} on the procedural character's V vertices."""
    from aomitsuba.character.procedural import build_procedural
    from aomitsuba.model import body_regions
    from aomitsuba.model.spheres import skin_inputs
    from aomitsuba.motion.features import pose_features
    from aomitsuba.motion.synth import synthesize
    ch = build_procedural()
    motion = synthesize(frames=60, seed=2)
    x, skin = pose_features(motion), skin_inputs(ch, motion)
    rng = np.random.default_rng(0)
    ao = np.clip(0.6 + np.tanh(x @ rng.normal(size=(x.shape[1], 3)) / 4) @ rng.normal(size=(3, ch.n_vertices)) * 0.1,
                 0, 1).astype(np.float32)
    regions = np.unique(body_regions(ch), return_inverse=True)[1].reshape(-1)
    out = {}
    for method in METHODS:
        est = make_estimator(method, 3, 2, blend=2, seed=1, regions=regions, rig=rig, ridge=1e-4)
        inputs = skin if method == "proxy" else x
        out[method] = (est.fit(inputs, ao, groups=np.arange(60) // 12), inputs)
    return ch, out


@pytest.mark.parametrize("fmt", ["npz", "aoz", "glb"])
@pytest.mark.parametrize("method", METHODS)
def test_a_loaded_model_has_the_saved_models_parameters(method, fmt, fitted_models, tmp_path):
    """Every file format rebuilds the estimator with the saved one's get_params (a
    RegionalAO's ``regions`` from its fitted ``region_``; a ProxyAO's ``rig`` from its
    arrays) and predicts the same (a proxy ``.glb`` stores unit normals, renormalized in
    float32: its rig's normals and so its AO agree to 1e-5)."""
    from aomitsuba.export import load_model_file
    from aomitsuba.export.aoz import save_aoz
    from aomitsuba.export.gltf import read_glb, save_glb
    from aomitsuba.model.io import save_model
    ch, models = fitted_models
    model, x = models[method]
    path = tmp_path / f"m.{fmt}"
    if fmt == "npz":
        save_model(model, path)
        back = load_model_file(path)
    elif fmt == "aoz":
        save_aoz(model, path)
        back = load_model_file(path)
    else:
        save_glb(model, ch, path)
        back = read_glb(path)
    tol = 1e-5 if (method, fmt) == ("proxy", "glb") else 0.0
    assert type(back) is type(model) and same_params(back, model, tol)
    assert same_params(clone(back), model, tol)
    np.testing.assert_allclose(back.predict(x[:4]), model.predict(x[:4]), rtol=0, atol=tol)


def test_a_loaded_regional_model_refits_as_the_saved_one(tmp_path):
    """Region labels that are not 0..R-1 load as their relabelling (the fitted ``region_``):
    the same partition, so a refit of the loaded model's clone is the original model."""
    from model_data import smooth

    from aomitsuba.model import RegionalAO
    from aomitsuba.model.io import load_model, save_model
    x, ao, seq = smooth(f=120, v=30)
    labels = np.repeat([9, 2, 5], 10)
    model = RegionalAO(regions=labels, n_clusters=2, n_dims=2).fit(x, ao, groups=seq)
    back = load_model(save_model(model, tmp_path / "r.npz"))
    assert np.array_equal(back.regions, model.region_) and not np.array_equal(back.regions, labels)
    assert {k: v for k, v in back.get_params().items() if k != "regions"} == \
        {k: v for k, v in model.get_params().items() if k != "regions"}
    again = clone(back).fit(x, ao, groups=seq)
    np.testing.assert_array_equal(again.predict(x), model.predict(x))
