"""aomitsuba.model.make_estimator: the one factory from a method name to an estimator (the CLI's
`fit --method` and the experiments' tables)."""

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import (
    METHODS,
    ClusteredAO,
    GlobalLinearAO,
    NearestClusterAO,
    ProxyAO,
    RegionalAO,
    StaticAO,
    make_estimator,
)


def test_each_method_builds_its_estimator_with_the_knobs_that_apply():
    regions = np.arange(12) % 3
    got = make_estimator("clustered", 7, 4, blend=2, seed=3, reduction="rrr")
    assert type(got) is ClusteredAO
    assert got.get_params() == ClusteredAO(n_clusters=7, n_dims=4, n_blend=2, random_state=3,
                                           reduction="rrr").get_params()
    got = make_estimator("nearest-cluster", 7, 4, blend=2, seed=3)
    assert type(got) is NearestClusterAO and got.n_blend == 1 and (got.n_clusters, got.random_state) == (7, 3)
    got = make_estimator("regional", 6, 3, blend=2, seed=1, reduction="pca", regions=regions)
    assert type(got) is RegionalAO and got.reduction == "rrr"  # its own default, not --reduction's
    assert (got.n_clusters, got.n_dims, got.n_blend, got.random_state) == (6, 3, 2, 1)
    assert got.regions is regions
    assert make_estimator("global-linear", 7, 4).get_params() == GlobalLinearAO().get_params()
    assert make_estimator("static").get_params() == StaticAO().get_params()
    assert make_estimator("clustered", ridge="gcv", y_margin=None).get_params() == \
        ClusteredAO(ridge="gcv", y_margin=None).get_params()
    rig = object()
    assert type(make_estimator("proxy", rig=rig)) is ProxyAO and make_estimator("proxy", rig=rig).rig is rig
    assert set(METHODS) == {"clustered", "global-linear", "static", "nearest-cluster", "regional", "proxy"}


@pytest.mark.parametrize("method, kw, msg", [("kmeans", {}, "unknown --method 'kmeans'"),
                                             ("regional", {}, "body region"), ("proxy", {}, "proxy rig")])
def test_unusable_requests_are_one_line_errors(method, kw, msg):
    with pytest.raises(AomitsubaError, match=msg):
        make_estimator(method, **kw)
