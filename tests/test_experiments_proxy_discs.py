"""The disc-occluder probe (experiments.proxy_discs): disc construction, the Dr.Jit disc
sums against a numpy reference, the run and its page."""

import numpy as np
import pytest

from aomitsuba.model.spheres import IGNORED
from experiments import proxy_discs as pdisc


@pytest.fixture(scope="module")
def procedural():
    from aomitsuba.character import load_character
    from aomitsuba.model.spheres import ProxyRig, skin_inputs
    from aomitsuba.motion.synth import synthesize
    ch = load_character("procedural")
    x = skin_inputs(ch, synthesize(frames=6, seed=3, classes=("reach",)))
    full = ProxyRig.of(ch)
    return ch, full, pdisc.disc_rig(ch, full), x


def test_vertex_areas_sum_to_the_surface_area():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    a = pdisc.vertex_areas(v, f)
    assert a.sum() == pytest.approx(1.0)
    assert a[0] == pytest.approx(1 / 6) and a[1] == pytest.approx(1 / 3)


def test_discs_cover_each_bone_and_take_its_spheres_groups(procedural):
    ch, full, discs, _ = procedural
    dom = np.asarray(ch.weights).argmax(1)
    assert set(discs.bone.tolist()) == set(np.unique(dom).tolist())
    assert len(discs.bone) == sum(max(1, round((dom == b).sum() / pdisc.VERTICES_PER_DISC)) for b in np.unique(dom))
    for d, b in enumerate(discs.bone):
        assert (discs.group[b, d] == IGNORED)
        np.testing.assert_array_equal(discs.group[:, d], full.sphere_group[:, np.flatnonzero(full.sphere_bone == b)[0]])
    total = pdisc.vertex_areas(ch.vertices, ch.faces).sum()
    assert 0.3 * total < discs.area.sum() <= total * (1 + 1e-9)     # projected patch areas


def _reference(discs, rig, a):
    from aomitsuba.model.spheres import posed_skin
    p, n, _ = posed_skin(rig, a)
    rb = a[:, discs.bone].astype(np.float64)
    c = np.einsum("fdrc,dc->fdr", rb[..., :3], discs.centre) + rb[..., 3]
    m = np.einsum("fdrc,dc->fdr", rb[..., :3], discs.area_vector / discs.area[:, None])
    d = c[:, None] - p[:, :, None]
    dd = (d * d).sum(-1)
    u = d / np.sqrt(dd)[..., None]
    o = discs.area * np.maximum((u * n[:, :, None]).sum(-1), 0) * np.maximum(-(u * m[:, None]).sum(-1), 0) \
        / (np.pi * dd + discs.area)
    g = discs.group[rig.vertex_bone]                                    # [V,D]
    return np.stack([np.where(g == k, o, 0).sum(-1) for k in range(pdisc.N_GROUPS)], -1)


def test_disc_sums_match_the_numpy_reference(procedural):
    _, full, discs, x = procedural
    a = x.reshape(len(x), full.n_joints, 3, 4)
    got = pdisc.disc_sums(discs, full, a)
    want = _reference(discs, full, a)
    assert got.shape == want.shape == (len(x), len(full.vertices), pdisc.N_GROUPS)
    assert want.max() > 0.01
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=1e-3)


def test_candidates_share_the_constant_and_the_penetration_and_bend_columns():
    sp, di, both = (pdisc.CANDIDATES[c] for c in ("spheres", "discs", "spheres+discs"))
    assert len(sp) == len(di) == 21 and len(both) == 28 and sp[0] == di[0] == 0
    np.testing.assert_array_equal(sp[9:], di[9:])
    assert set(di[1:9]) == set(range(21, 29))


def test_run_scores_every_candidate_and_writes_its_page(three_subjects):
    res = pdisc.run(three_subjects[0], log=lambda s: None)
    assert set(res["rows"]) == set(pdisc.CANDIDATES) and res["chosen"] in pdisc.CANDIDATES
    for r in res["rows"].values():
        assert 0 < r["inner"] < 0.5 and set(r["per_subject"]) == {"1", "2", "3"}
    page = pdisc.markdown(res, "python scripts/proxy_discs_cmu.py --train t.zarr")
    assert "## Protocol" in page and f"**Chosen: {res['chosen']}.**" in page
    assert "Occluders evaluated per vertex: spheres listed" in page
    assert "Regenerate: `python scripts/proxy_discs_cmu.py --train t.zarr`." in page
