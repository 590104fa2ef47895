"""The estimators as scikit-learn expects: every hyper-parameter through ``__init__`` (so
``get_params``/``set_params``/``clone`` see them), fitted state only with a trailing
underscore, and loaders that rebuild an estimator from its saved parameters."""

import numpy as np
import pytest
from sklearn.base import clone

from aomitsuba.errors import ParameterError
from aomitsuba.model import METHODS, ESTIMATORS, ClusteredAO, GlobalLinearAO, NearestClusterAO, StaticAO, make_estimator
from aomitsuba.model.spheres import ProxyRig


def same_params(a, b) -> bool:
    """get_params equal, arrays (``regions``) by value and a rig by its arrays."""
    pa, pb = a.get_params(), b.get_params()
    if pa.keys() != pb.keys():
        return False
    for k, x in pa.items():
        y = pb[k]
        if isinstance(x, ProxyRig) or isinstance(y, ProxyRig):
            ok = isinstance(x, ProxyRig) and isinstance(y, ProxyRig) and all(
                np.array_equal(u, v) for u, v in zip(x.arrays().values(), y.arrays().values()))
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
