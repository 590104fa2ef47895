"""What every estimator offers its consumers (files, exporters, the CLI, the demo, validation) without
a switch on its type: the model protocol of :mod:`aomitsuba.model.protocol`."""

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


def test_every_estimator_follows_the_model_protocol():
    from aomitsuba.model import ESTIMATORS
    from aomitsuba.model.protocol import missing
    assert {n: missing(c) for n, c in ESTIMATORS.items()} == {n: [] for n in ESTIMATORS}
    assert {c.family for c in ESTIMATORS.values()} == {"clustered", "proxy"}

    class Half:                       # the check sees what a class lacks
        family, input_kind = "clustered", "pose"

        def fit(self):
            return self
    assert "predict" in missing(Half) and "file_state" in missing(Half) and "fit" not in missing(Half)
    Half.family = "other"
    assert any(m.startswith("family") for m in missing(Half))


@pytest.mark.parametrize("make, grid", [(lambda: ClusteredAO(2, 1), (2, 1)), (lambda: StaticAO(), (1, 0))])
def test_a_model_file_holds_what_the_protocol_says(tmp_path, make, grid):
    from aomitsuba.model.io import load_model, save_model
    rng = np.random.default_rng(1)
    x, ao = rng.normal(size=(40, 3)), rng.uniform(size=(40, 5))
    m = make().fit(x, ao)
    assert m.grid() == grid and m.n_bytes() > 0
    back = load_model(save_model(m, tmp_path / "m.npz"))
    with np.load(tmp_path / "m.npz") as z:
        assert set(z.files) - {"format", "version", "estimator", "params", "meta", "checksum"} == set(m.file_state())
    assert type(back) is type(m) and back.n_bytes() == m.n_bytes()
    np.testing.assert_array_equal(back.predict(x), m.predict(x))
