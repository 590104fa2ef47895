import numpy as np
import pytest
from model_data import piecewise_linear

from aomitsuba.errors import AomitsubaError
from aomitsuba.model.io import model_bytes
from aomitsuba.model.select import select_model


@pytest.fixture(scope="module")
def data():
    # 3 linear pieces, each in a 2-D subspace: (3 clusters, 2 dims) is the smallest exact model
    x, ao, blob, _ = piecewise_linear(n_per=60, k=3, p=6, sub=2, v=20, noise=0.001)
    sequence = np.random.default_rng(0).integers(0, 6, len(x))
    return x, ao, sequence


def test_auto_returns_the_smallest_model_meeting_the_budget(data):
    x, ao, seq = data
    sel = select_model(x, ao, seq, max_error=0.004, clusters=(1, 2, 3, 4), dims=(1, 2, 3))
    assert (sel.best["clusters"], sel.best["dims"]) == (3, 2)
    assert sel.model.n_clusters == 3 and sel.model.n_dims == 2
    assert model_bytes(sel.model) == sel.best["bytes"]
    # everything tried before it is smaller and misses the budget; the table is size-ordered
    tried = [r for r in sel.table if r["cv_mean_abs_error"] is not None]
    assert tried[-1] is sel.best and all(r["cv_mean_abs_error"] > 0.004 for r in tried[:-1])
    assert [r["bytes"] for r in sel.table] == sorted(r["bytes"] for r in sel.table)
    assert len(tried) >= 5


def test_byte_budget_can_rule_everything_out(data):
    x, ao, seq = data
    sel = select_model(x, ao, seq, max_error=0.004, max_bytes=900, clusters=(1, 2, 3, 4), dims=(1, 2, 3))
    assert sel.model is None and sel.best is None
    assert all(r["status"] in ("over max_bytes", "over max_error") for r in sel.table)


def test_one_sequence_cannot_be_cross_validated(data):
    x, ao, _ = data
    with pytest.raises(AomitsubaError, match="at least 2 sequences"):
        select_model(x, ao, np.zeros(len(x)), max_error=0.01)


def test_folds_by_class_never_hold_out_a_whole_class():
    from aomitsuba.model.select import cv_folds
    labels = np.repeat(np.array(["walk", "run", "skip", "reach", "crouch"]), 2 * 30)
    sequence = np.repeat(np.arange(10), 30)
    for tr, te in cv_folds(sequence, labels, n_folds=3):
        assert not set(sequence[tr]) & set(sequence[te])           # whole sequences
        assert set(labels[tr]) == set(labels)                     # every class still trained
    plain = cv_folds(sequence, None, n_folds=3)
    assert len(plain) == 3 and sorted(np.concatenate([te for _, te in plain])) == list(range(300))


def test_regional_family_is_searched_and_scored_like_its_refits(data):
    """With regions the candidates are RegionalAO fits: the chosen one is a RegionalAO with the
    winning shape, and its table entry's CV error is what a RegionalAO of that shape scores on
    the same folds."""
    from aomitsuba.model import RegionalAO
    from aomitsuba.model.select import cv_folds
    x, ao, seq = data
    regions = np.arange(ao.shape[1]) % 2
    sel = select_model(x, ao, seq, max_error=1.0, clusters=(2,), dims=(2,), regions=regions)
    assert isinstance(sel.model, RegionalAO) and np.array_equal(sel.model.regions, regions)
    assert (sel.model.n_clusters, sel.model.n_dims) == (2, 2)
    total = 0.0
    for tr, te in cv_folds(seq, None, 3):
        m = RegionalAO(regions, n_clusters=2, n_dims=2).fit(x[tr], ao[tr], groups=seq[tr])
        total += np.abs(m.predict(x[te]).astype(np.float64) - ao[te]).sum()
    assert sel.best["cv_mean_abs_error"] == pytest.approx(total / ao.size, rel=1e-6)
