"""The squared-against-absolute fit (experiments.proxy_loss): the reweighted fit and the page."""

import numpy as np
import pytest

from aomitsuba.model.proxy import SIGNED
from aomitsuba.model.spheres import N_COEF
from experiments import proxy_loss as pl


def _problem(outliers: float, seed=0):
    rng = np.random.default_rng(seed)
    f, v = 400, 6
    d = rng.uniform(0.0, 0.3, size=(f, v, N_COEF)).astype(np.float32)
    d[..., 0] = 1.0
    c = rng.uniform(0.1, 0.3, size=(v, N_COEF))
    c[:, SIGNED] *= -1.0                         # within the sign constraint
    c[:, 0] = 0.9
    a = np.einsum("fvi,vi->fv", d.astype(np.float64), c) + rng.normal(0, 0.002, (f, v))
    bad = rng.random((f, v)) < outliers
    a[bad] -= 0.5                                # skin buried in the body: far darker
    return d, a.astype(np.float32), c


def test_absolute_fit_ignores_outliers_that_pull_the_squared_one():
    d, a, c = _problem(0.05)
    rows = np.arange(len(d))
    sq, ab = pl.fit(d, a, rows, "squared"), pl.fit(d, a, rows, "absolute")
    assert np.abs(ab - c).mean() < 0.3 * np.abs(sq - c).mean()


def test_on_clean_data_both_fits_agree():
    d, a, c = _problem(0.0)
    rows = np.arange(len(d))
    np.testing.assert_allclose(pl.fit(d, a, rows, "absolute"), pl.fit(d, a, rows, "squared"), atol=0.02)


def test_unknown_loss_is_refused():
    d, a, _ = _problem(0.0)
    with pytest.raises(ValueError, match="unknown loss"):
        pl.fit(d, a, np.arange(10), "huber")


def test_run_scores_both_fits_and_writes_its_page(three_subjects):
    res = pl.run(three_subjects[0], log=lambda s: None, test_path=three_subjects[1])
    assert set(res["rows"]) == set(pl.CANDIDATES) and res["chosen"] in pl.CANDIDATES
    held = res["held_out"]["rows"]
    assert set(held) == set(pl.CANDIDATES) and all(0 < r["inner"] < 0.5 for r in held.values())
    assert held["squared"]["inner"] != res["rows"]["squared"]["inner"]       # other frames
    page = pl.markdown(res, "python scripts/proxy_loss_cmu.py --train t.zarr")
    assert "## Protocol" in page and f"**Chosen: {res['chosen']}.**" in page and "## Held out" in page
    assert "Regenerate: `python scripts/proxy_loss_cmu.py --train t.zarr`." in page


def test_squared_is_proxyao_default_solve():
    from aomitsuba.model.proxy import normal_equations
    from experiments.proxy_data import fit_cells
    d, a, _ = _problem(0.05)
    xtx, xty, yty, n = normal_equations(d.astype(np.float64), a.astype(np.float64))
    np.testing.assert_allclose(pl.fit(d, a, np.arange(len(d)), "squared"), fit_cells([(xtx, xty, yty, n)]), atol=1e-5)


def test_proxyao_absolute_loss_is_this_reports_fit():
    from aomitsuba.character import load_character
    from aomitsuba.model.proxy import ProxyAO
    from aomitsuba.model.spheres import ProxyRig, design, features, skin_inputs
    from aomitsuba.motion.synth import synthesize
    ch = load_character("procedural")
    rig = ProxyRig.of(ch)
    x = skin_inputs(ch, synthesize(frames=40, seed=2, classes=("walk", "reach")))
    d = design(features(rig, x))
    rng = np.random.default_rng(1)
    ao = np.clip(0.8 - 2.0 * d[..., 1:8].sum(-1) + rng.normal(0, 0.01, d.shape[:2]), 0, 1).astype(np.float32)
    ao[rng.random(ao.shape) < 0.05] = 0.0                      # outliers
    rows = np.arange(len(x))
    for loss in pl.CANDIDATES:
        m = ProxyAO(rig, sphere_share=1.0, mirror=False, loss=loss).fit(x, ao)
        np.testing.assert_allclose(m.coef_, pl.fit(d, ao, rows, loss), atol=2e-4)
    with pytest.raises(Exception, match="loss must be one of"):
        ProxyAO(rig, loss="huber").fit(x, ao)
