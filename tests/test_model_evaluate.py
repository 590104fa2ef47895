import numpy as np
import pytest
from model_data import smooth

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import ClusteredAO, GlobalLinearAO, NearestClusterAO, StaticAO, blend_weights
from aomitsuba.model.evaluate import error_report, predict, predict_drjit, predict_numpy


@pytest.mark.parametrize("model", [ClusteredAO(5, 4), ClusteredAO(4, 3, n_blend=4),
                                   NearestClusterAO(5, 4), GlobalLinearAO(), StaticAO()],
                         ids=lambda m: type(m).__name__)
def test_drjit_matches_numpy(model):
    x, ao, _ = smooth()
    model.fit(x, ao)
    rng = np.random.default_rng(3)
    query = np.concatenate([x[::7], x[:50] + 0.3 * rng.normal(size=(50, x.shape[1]))]).astype(np.float32)
    ref, fast = predict_numpy(model, query), predict_drjit(model, query)
    assert fast.shape == ref.shape == (len(query), ao.shape[1]) and fast.dtype == np.float32
    assert np.abs(fast - ref).max() < 1e-5
    # some outputs are clamped, some are not: the check covers both branches
    assert (ref == 1.0).any() and ((ref > 0) & (ref < 1)).any()
    w = blend_weights(model, query)[1]
    if w.shape[1] > 1:   # the kernel skips zero-weight clusters: both cases occur
        assert (w[:, 1:] == 0).any() and (w[:, 1:] > 0).any()


def test_drjit_chunks_frames(monkeypatch):
    import aomitsuba.model.evaluate as ev
    x, ao, _ = smooth()
    model = ClusteredAO(3, 2).fit(x, ao)
    monkeypatch.setattr(ev, "_DRJIT_LANES", 7 * ao.shape[1])       # 7 frames per launch
    assert np.abs(ev.predict_drjit(model, x[:50]) - predict_numpy(model, x[:50])).max() < 1e-5


def test_unknown_backend_is_an_error():
    x, ao, _ = smooth()
    with pytest.raises(AomitsubaError, match="backend"):
        predict(StaticAO().fit(x, ao), x, backend="cuda")


def test_error_report():
    pred = np.array([[0.5, 0.5], [0.0, 1.0]], np.float32)
    ao = np.array([[0.5, 0.7], [0.1, 1.0]], np.float32)
    rep = error_report(pred, ao, labels=["walk", "run"])
    assert rep["mean_abs_error"] == pytest.approx(0.075)
    assert rep["max_abs_error"] == pytest.approx(0.2)
    assert rep["per_class"] == pytest.approx({"walk": 0.1, "run": 0.05})
