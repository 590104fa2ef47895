"""The coefficient-fit choice (experiments.proxy_fit): the mesh pooling, the candidates' fits
from per-cell statistics, the choice rule."""

import numpy as np

from aomitsuba.model.proxy import SIGNED, ridge_coef
from experiments import proxy_fit as pf


def test_edge_mean_averages_the_one_ring():
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    m = pf.edge_mean(faces, 5).toarray()                    # vertex 4 is in no triangle
    np.testing.assert_allclose(m[0], [0, 0.5, 0.5, 0, 0])
    np.testing.assert_allclose(m[1], [1 / 3, 0, 1 / 3, 1 / 3, 0])
    np.testing.assert_allclose(m[4], [0, 0, 0, 0, 1])
    s = np.arange(5.0)[:, None, None] * np.ones((5, 2, 2))
    d = pf.diffuse(s, pf.edge_mean(faces, 5), 2)
    np.testing.assert_allclose(pf.diffuse(np.ones((5, 3)), pf.edge_mean(faces, 5), 3), 1.0)
    assert d.shape == s.shape and d[4, 0, 0] == 4.0 and 0 < d[0, 0, 0] < 3


def _cells(rng, v=6, c=21):
    out = {}
    for s in (1, 2, 3):
        for f in range(2):
            x = rng.normal(size=(40, v, c))
            x[..., 0] = 1
            a = rng.normal(size=(40, v))
            out[(s, f)] = (np.einsum("fvi,fvj->vij", x, x), np.einsum("fvi,fv->vi", x, a), (a * a).sum(0), 40)
    return out


def test_fit_candidates_leave_the_held_subject_out():
    rng = np.random.default_rng(0)
    cells = _cells(rng)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    got = pf.fit_candidates(cells, 2, pf.edge_mean(faces, 6))
    assert list(got) == list(pf.CANDIDATES)
    train = [v for k, v in cells.items() if k[0] != 2]
    xtx, xty, n = sum(t[0] for t in train), sum(t[1] for t in train), sum(t[3] for t in train)
    np.testing.assert_allclose(got["ridge(1e-05)"], ridge_coef(xtx, xty, 1e-5, n))
    assert (got["sign"][:, SIGNED] <= 0).all() and not np.allclose(got["sign"], got["ridge(1e-05)"])
    assert not np.allclose(got["pool(1)"], got["ridge(1e-05)"])


def test_choose_takes_the_simplest_within_the_tie():
    rows = {c: {"inner": 0.03} for c in pf.CANDIDATES}
    rows["sign"] = {"inner": 0.02995}
    rows["pool(3)"] = {"inner": 0.0290}
    assert pf.choose(rows) == "pool(3)"
    rows["pool(3)"] = {"inner": 0.02999}
    assert pf.choose(rows) == "ridge(1e-06)"


def test_the_trees_of_the_nonlinear_check_follow_a_nonlinear_function():
    """proxy_nonlinear's per-vertex trees: a step in one feature that a line cannot follow."""
    from experiments.proxy_nonlinear import _trees
    rng = np.random.default_rng(0)
    f = rng.uniform(size=(400, 2, 19))
    a = np.where(f[..., 3] > 0.5, 0.9, 0.2) + 0.01 * rng.normal(size=(400, 2))
    p = _trees(f[:300], a[:300], f[300:])
    assert p.shape == (100, 2) and (p >= 0).all() and (p <= 1).all()
    assert np.abs(p - a[300:]).mean() < 0.03
