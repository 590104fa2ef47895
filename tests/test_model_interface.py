"""What every estimator offers its consumers (the CLI, the demo, validation) without a switch on
its type: ``input_kind`` (what ``predict`` takes) and ``summary()`` (its fitted shape, one line)."""

import numpy as np
import pytest

from aomitsuba.model import ClusteredAO, GlobalLinearAO, NearestClusterAO, ProxyAO, StaticAO


@pytest.mark.parametrize("make, want", [
    (lambda: ClusteredAO(2, 1), "K=2 D=1"), (lambda: StaticAO(), "K=1 D=0"),
    (lambda: GlobalLinearAO(), "K=1 D=3"), (lambda: NearestClusterAO(2, 2), "K=2 D=2")])
def test_pose_models_say_what_they_take_and_their_shape(make, want):
    rng = np.random.default_rng(0)
    x, ao = rng.normal(size=(40, 3)), rng.uniform(size=(40, 5))
    m = make().fit(x, ao)
    assert m.input_kind == "pose" and m.summary() == want


def test_the_proxy_model_takes_skinning_matrices():
    assert ProxyAO.input_kind == "skin" and ProxyAO.input_kind != ClusteredAO.input_kind
