import numpy as np
import pytest
from model_data import cycles
from sklearn.model_selection import GroupKFold

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import ClusteredAO, GlobalLinearAO
from aomitsuba.model.ridge import ridge_fit


def _brute_force_sse(x, a, w, groups, lam):
    """Held-out SSE of explicit ridge fits per group fold (per-frame lambda)."""
    total = 0.0
    for tr, te in GroupKFold(n_splits=len(np.unique(groups))).split(x, groups=groups):
        b, beta, _ = ridge_fit(x[tr], a[tr], w[tr], lam)
        total += float((w[te][:, None] * (a[te] - b - x[te] @ beta) ** 2).sum())
    return total


def test_group_cv_closed_form_matches_explicit_fold_fits(monkeypatch):
    import aomitsuba.model.ridge as rm
    rng = np.random.default_rng(0)
    x = rng.normal(size=(90, 4))
    x[:, 3] = x[:, 2] + 1e-3 * rng.normal(size=90)        # nearly collinear: lambda matters
    a = x @ rng.normal(size=(4, 7)) + 0.3 * rng.normal(size=(90, 7))
    w = rng.uniform(0.5, 2.0, 90)
    w *= len(w) / w.sum()
    groups = np.repeat(np.arange(6), 15)
    lams = np.array([0.0, 1e-4, 1e-2, 1.0, 10.0])
    seen = {}
    monkeypatch.setattr(rm, "_CHUNK", 3)                   # several vertex blocks per fold
    for lam in lams:
        seen[lam] = rm.group_cv_lambda(x, a, w, groups, np.array([lam, 1e9]))
    brute = {lam: _brute_force_sse(x, a, w, groups, lam) for lam in lams}
    assert rm.group_cv_lambda(x, a, w, groups, lams) == min(brute, key=brute.get)
    # each candidate beats lambda = 1e9 (predict the mean) exactly when its brute SSE does
    mean_sse = _brute_force_sse(x, a, w, groups, 1e9)
    for lam in lams:
        assert (seen[lam] == lam) == (brute[lam] < mean_sse)


def test_group_cv_regularizes_where_gcv_overfits_correlated_frames():
    x, ao, seq = cycles()
    tr, te = seq < 7, seq >= 7
    # the ridge choice alone: no coordinate clamp (which also tames GCV's overfit)
    gcv = GlobalLinearAO(ridge="gcv", y_margin=None).fit(x[tr], ao[tr])
    grp = GlobalLinearAO(y_margin=None).fit(x[tr], ao[tr], groups=seq[tr])   # "auto": group CV
    assert grp.ridge_[0] > 3 * gcv.ridge_[0]
    e_gcv = np.abs(gcv.predict(x[te]) - ao[te]).mean()
    e_grp = np.abs(grp.predict(x[te]) - ao[te]).mean()
    assert e_grp < 0.95 * e_gcv, (e_grp, e_gcv)


def test_group_cv_needs_groups():
    x, ao, seq = cycles(n_seq=3, n_frames=20)
    with pytest.raises(AomitsubaError, match="needs fit"):
        ClusteredAO(2, 2, ridge="group-cv").fit(x, ao)
    with pytest.raises(AomitsubaError, match="groups must be"):
        ClusteredAO(2, 2).fit(x, ao, groups=seq[:-1])
    with pytest.raises(AomitsubaError, match="ridge must be"):
        ClusteredAO(2, 2, ridge="loo").fit(x, ao)


def test_a_cluster_from_one_sequence_borrows_the_others_lambda():
    x, ao, seq = cycles(n_seq=4, n_frames=50)
    x[seq == 3] += 1000.0                                   # sequence 3 alone in its cluster
    m = ClusteredAO(n_clusters=2, n_dims=2).fit(x, ao, groups=seq)
    alone = int(np.argmax(m.centers_[:, 0]))
    assert m.ridge_[alone] == m.ridge_[1 - alone]
    assert np.isfinite(m.coef_).all()
