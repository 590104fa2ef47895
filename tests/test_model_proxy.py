"""Proxy-sphere AO (aomitsuba.model.spheres, aomitsuba.model.proxy)."""

from dataclasses import replace

import numpy as np
import pytest
from sklearn.base import clone

from aomitsuba.character.procedural import build_procedural
from aomitsuba.errors import AomitsubaError
from aomitsuba.export import load_model_file as load_model
from aomitsuba.model import ProxyAO
from aomitsuba.model.io import model_bytes, save_model
from aomitsuba.model.proxy import SIGNED, monotone_coef, ridge_coef
from aomitsuba.model.select import select_model
from aomitsuba.model.spheres import FEATURES, GROUPS, IGNORED, ProxyRig, design, features, skin_inputs, sphere_occlusion
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def rig_and_inputs():
    ch = build_procedural()
    motion = synthesize(frames=60, seed=3)
    return ch, ProxyRig.of(ch, vertices_per_sphere=60), skin_inputs(ch, motion), motion


def _mc_occlusion(cos, s, n=400_000, seed=0):
    """Monte Carlo: cosine-weighted directions hitting a sphere at angle acos(cos), sin^2 = s."""
    rng = np.random.default_rng(seed)
    u1, u2 = rng.random(n), rng.random(n)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    d = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)], 1)   # around +z
    axis = np.array([np.sqrt(1 - cos * cos), 0.0, cos])
    return float((d @ axis >= np.sqrt(1 - s)).mean())


@pytest.mark.parametrize("cos,s", [(0.9, 0.1), (0.2, 0.3), (0.0, 0.2), (-0.3, 0.25), (0.5, 0.6),
                                   (-0.8, 0.1)])
def test_sphere_occlusion_is_the_cosine_weighted_covered_share(cos, s):
    exact = sphere_occlusion(np.array(cos), np.array(s))
    assert exact == pytest.approx(_mc_occlusion(cos, s), abs=3e-3)


def test_sphere_occlusion_is_continuous_across_the_horizon():
    s = 0.2
    edge = np.sqrt(s)
    for c in (edge, -edge):
        lo, hi = sphere_occlusion(np.array([c - 1e-6, c + 1e-6]), np.array([s, s]))
        assert abs(lo - hi) < 1e-4


def test_rig_groups_leave_out_the_own_bone(rig_and_inputs):
    ch, rig, _, _ = rig_and_inputs
    g = rig.sphere_group[rig.vertex_bone]                       # [V,S]
    own = rig.vertex_bone[:, None] == rig.sphere_bone[None]
    assert (g[own] == IGNORED).all() and (g[~own] < len(GROUPS)).all()
    assert (rig.vertex_bone == np.asarray(ch.weights).argmax(1)).all()
    np.testing.assert_allclose(rig.weights.sum(1), 1, atol=1e-6)
    # bone_parent: the nearest ancestor with skin (bones without skin skipped), itself where none
    parents, skinned = list(ch.skeleton.parents), set(rig.vertex_bone.tolist())
    for j in range(rig.n_joints):
        p = parents[j]
        while p >= 0 and p not in skinned:
            p = parents[p]
        assert rig.bone_parent[j] == (p if p >= 0 else j)


def test_skin_inputs_ignore_a_rigid_move_of_the_whole_body(rig_and_inputs):
    ch, _, x, motion = rig_and_inputs
    moved = motion.subset(slice(0, 10))
    moved.root_translation = moved.root_translation + np.array([0.3, -1.0, 0.2], np.float32)
    np.testing.assert_allclose(skin_inputs(ch, moved), x[:10], atol=1e-5)


def test_drjit_and_numpy_agree(rig_and_inputs):
    _, rig, x, _ = rig_and_inputs
    a, b = features(rig, x[:6], "numpy"), features(rig, x[:6], "drjit")
    assert a.shape == (6, len(rig.vertices), len(FEATURES)) and a.max() > 0.01
    n = len(GROUPS)
    assert a[..., n:n + 3].max() > 0.01 and np.abs(a[..., n + 3:]).max() > 0.05   # every block is used
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_penetration_and_bend_features_on_a_built_case(rig_and_inputs):
    """The rest pose bends nothing; turning one bone by R (its parent fixed) bends its vertices
    by R - I; a vertex at a listed sphere's centre adds 1 to h_in (0.75 of it within 2 radii)."""
    from aomitsuba.model.spheres import PENETRATION
    _, rig, _, _ = rig_and_inputs
    j = rig.n_joints
    rest = np.tile(np.eye(3, 4, dtype=np.float32)[None], (1, j, 1, 1))
    f = features(rig, rest.reshape(1, -1), "numpy")[0]
    n = len(GROUPS)
    assert np.abs(f[:, n + 3:]).max() < 1e-6
    b = int(np.bincount(rig.vertex_bone).argmax())
    assert rig.bone_parent[b] != b
    c, s = np.cos(0.4), np.sin(0.4)
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    posed = rest.copy()
    posed[0, b, :, :3] = turn
    for backend in ("numpy", "drjit"):
        g = features(rig, posed.reshape(1, -1), backend)[0]
        np.testing.assert_allclose(g[rig.vertex_bone == b, n + 3:], np.tile((turn - np.eye(3)).ravel(),
                                   ((rig.vertex_bone == b).sum(), 1)), atol=1e-5)
    # one vertex moved onto a sphere its bone lists in a body part group: h_in gains 1, h_near 0.75
    v = int(np.flatnonzero(rig.vertex_bone == b)[0])
    sph = int(np.flatnonzero(rig.sphere_group[b] < GROUPS.index("adjacent"))[0])
    moved = replace(rig, vertices=rig.vertices.copy())
    moved.vertices[v] = rig.sphere_center[sph]
    before = features(rig, rest.reshape(1, -1), "numpy")[0, v, n:n + 2]
    after = features(moved, rest.reshape(1, -1), "numpy")[0, v, n:n + 2]
    kernel = features(moved, rest.reshape(1, -1), "drjit")[0, v, n:n + 2]
    assert PENETRATION[:2] == ("h_in", "h_near")
    assert after[0] >= 1.0 - 1e-6 and after[1] >= 0.75 - 1e-6 and (after >= before).all()
    np.testing.assert_allclose(kernel, after, atol=1e-5)


def test_fit_recovers_a_planted_linear_model_and_round_trips(rig_and_inputs, tmp_path):
    _, rig, x, _ = rig_and_inputs
    d = design(features(rig, x)).astype(np.float64)
    rng = np.random.default_rng(0)
    coef = np.zeros((len(rig.vertices), d.shape[-1]))
    coef[:, 0] = rng.uniform(0.7, 0.9, len(coef))
    coef[:, 1:] = rng.uniform(-0.5, 0.0, (len(coef), d.shape[-1] - 1))
    ao = np.clip(np.einsum("fvi,vi->fv", d, coef), 0, 1).astype(np.float32)
    # the planted coefficients are not left-right symmetric: no mirror frames
    m = ProxyAO(rig, ridge=0.0, sphere_share=1.0, monotone=False, mirror=False).fit(x, ao)
    pred = m.predict(x)
    assert np.abs(pred - ao).mean() < 1e-3
    held = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(x, ao)      # the default ridge 1e-5, monotone
    assert (held.coef_[:, SIGNED] <= 0).all() and np.abs(held.predict(x) - ao).mean() < 3e-3
    tame = ProxyAO(rig, ridge=1e-4, mirror=False).fit(x, ao)     # moderate coefficients: backends to 1e-5
    np.testing.assert_allclose(tame.predict(x[:5], backend="numpy"), tame.predict(x[:5]), atol=2e-5)
    path = save_model(m, tmp_path / "p.npz")
    back = load_model(path)
    np.testing.assert_array_equal(back.predict(x[:5]), pred[:5])
    assert model_bytes(back) == 84 * len(rig.vertices) + 20 * len(rig.sphere_bone) + rig.sphere_group.size + rig.n_joints
    again = clone(back).fit(x, ao)
    np.testing.assert_allclose(again.coef_, m.coef_, atol=1e-6)


def test_auto_ridge_cross_validates_over_sequences(rig_and_inputs):
    _, rig, x, _ = rig_and_inputs
    rng = np.random.default_rng(1)
    g = design(features(rig, x))
    ao = np.clip(0.8 - 0.4 * g[..., 1:8].sum(-1) + 0.05 * rng.normal(size=g.shape[:2]), 0, 1)
    m = ProxyAO(rig, ridge="auto").fit(x, ao.astype(np.float32), groups=np.arange(len(x)) // 10)
    from aomitsuba.model.proxy import DEFAULT_RIDGE, RIDGE_GRID
    assert np.isin(m.ridge_, np.float32(RIDGE_GRID)).all() and len(np.unique(m.ridge_)) > 1
    fixed = ProxyAO(rig).fit(x, ao.astype(np.float32), groups=np.arange(len(x)) // 10)
    assert (fixed.ridge_ == np.float32(DEFAULT_RIDGE)).all()


def test_bad_input_is_refused(rig_and_inputs, tmp_path):
    _, rig, x, _ = rig_and_inputs
    ao = np.full((len(x), len(rig.vertices)), 0.5, np.float32)
    with pytest.raises(AomitsubaError, match="needs a rig"):
        ProxyAO().fit(x, ao)
    with pytest.raises(AomitsubaError, match="do not match"):
        ProxyAO(rig).fit(x, ao[:, :-1])
    with pytest.raises(AomitsubaError, match="inputs have shape"):
        ProxyAO(rig).fit(x[:, :-1], ao)
    with pytest.raises(AomitsubaError, match="ridge"):
        ProxyAO(rig, ridge=-1).fit(x, ao)
    m = ProxyAO(rig).fit(x, ao)
    path = save_model(m, tmp_path / "p.npz")
    with np.load(path) as z:
        arrays = dict(z)
    from aomitsuba.model.io import _checksum
    arrays["rig_sphere_radius"] = -arrays["rig_sphere_radius"]
    arrays["checksum"] = np.array(_checksum({k: v for k, v in arrays.items() if k != "checksum"}))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(AomitsubaError, match="inconsistent proxy spheres"):
        load_model(bad)


def test_select_model_can_choose_the_proxy_model(rig_and_inputs):
    _, rig, x, motion = rig_and_inputs
    from aomitsuba.motion.features import pose_features
    feats = pose_features(motion)
    g = design(features(rig, x))
    ao = np.clip(0.9 - 0.6 * g[..., 1:8].sum(-1), 0, 1).astype(np.float32)
    seq = np.arange(len(x)) // 10
    sel = select_model(feats, ao, seq, max_error=0.01, clusters=(2,), dims=(2,), proxy=(rig, x))
    assert sel.best["method"] == "proxy" and isinstance(sel.model, ProxyAO)
    assert [(r["method"], r["status"]) for r in sel.table] == [("clustered", "over max_error"),
                                                               ("proxy", "meets")]


def test_restrict_keeps_the_fewest_spheres_that_carry_the_share(rig_and_inputs):
    from aomitsuba.model.spheres import restrict, sphere_relevance
    _, rig, x, _ = rig_and_inputs
    sums = sphere_relevance(rig, x[::6])
    assert sums.shape == rig.sphere_group.shape and (sums[rig.sphere_group == IGNORED] == 0).all()
    cut = restrict(rig, sums, 0.9)
    assert restrict(rig, sums, 1.0) is rig
    for j in np.unique(rig.vertex_bone):
        kept = cut.sphere_group[j] != IGNORED
        assert (cut.sphere_group[j][kept] == rig.sphere_group[j][kept]).all()
        total = sums[j].sum()
        assert sums[j][kept].sum() >= 0.9 * total * (1 - 1e-9)
        # one sphere fewer (the smallest kept) falls short: the fewest that carry the share
        assert sums[j][kept].sum() - sums[j][kept].min() < 0.9 * total
        assert sums[j][~kept].max(initial=0) <= sums[j][kept].min()
    with pytest.raises(AomitsubaError, match="share"):
        restrict(rig, sums, 0.0)
    ref = sphere_relevance(rig, x[::6], "numpy")                  # the Dr.Jit moments = numpy's
    np.testing.assert_allclose(sums, ref, rtol=1e-3, atol=1e-6 * ref.max())   # float32 occlusion
    assert np.array_equal(restrict(rig, ref, 0.9).sphere_group, restrict(rig, sums, 0.9).sphere_group)
    with pytest.raises(AomitsubaError, match="backend"):
        sphere_relevance(rig, x[:2], "cuda")


def test_cells_partition_the_vertices_and_cover_each_bones_list(rig_and_inputs):
    from aomitsuba.model.sphere_kernel import cells, pairs_per_vertex
    from aomitsuba.model.spheres import restrict, sphere_relevance
    _, rig, x, _ = rig_and_inputs
    assert len(cells(rig.sphere_group, rig.vertex_bone, IGNORED)) == 1     # the full rig: one kernel
    cut = restrict(rig, sphere_relevance(rig, x[::6]), 0.7)
    parts = cells(cut.sphere_group, cut.vertex_bone, IGNORED)
    seen = np.concatenate([v for v, _ in parts])
    assert np.array_equal(np.sort(seen), np.arange(len(rig.vertices)))
    pairs = 0
    for verts, spheres in parts:
        for j in np.unique(cut.vertex_bone[verts]):
            assert set(np.flatnonzero(cut.sphere_group[j] != IGNORED)) <= set(spheres.tolist())
        pairs += len(verts) * len(spheres)
    assert pairs < 0.8 * len(rig.vertices) * len(rig.sphere_bone)       # fewer pairs than every sphere
    assert pairs_per_vertex(cut, IGNORED) == pytest.approx(pairs / len(rig.vertices))


def test_a_cut_model_evaluates_as_its_numpy_reference_and_round_trips(rig_and_inputs, tmp_path):
    from aomitsuba.export.aoz import load_aoz, save_aoz
    _, rig, x, _ = rig_and_inputs
    g = design(features(rig, x))
    ao = np.clip(0.9 - 0.6 * g[..., 1:8].sum(-1), 0, 1).astype(np.float32)
    m = ProxyAO(rig, ridge=1e-4, sphere_share=0.8).fit(x, ao)
    assert m.rig is rig and (m.rig_.sphere_group == IGNORED).sum() > (rig.sphere_group == IGNORED).sum()
    full = ProxyAO(rig, ridge=1e-4, sphere_share=1.0).fit(x, ao)
    assert full.rig_ is rig
    a, b = features(m.rig_, x[:5], "numpy"), features(m.rig_, x[:5], "drjit")
    np.testing.assert_allclose(a, b, atol=2e-5)
    pred = m.predict(x)
    np.testing.assert_allclose(m.predict(x[:5], backend="numpy"), pred[:5], atol=2e-5)
    assert np.abs(pred - ao).mean() < np.abs(ao - ao.mean(0)).mean()
    back = load_model(save_model(m, tmp_path / "cut.npz"))
    assert back.sphere_share == 0.8 and np.array_equal(back.rig_.sphere_group, m.rig_.sphere_group)
    assert np.array_equal(back.rig.sphere_group, rig.sphere_group)        # the parameter: uncut
    np.testing.assert_array_equal(back.predict(x[:5]), pred[:5])
    save_aoz(m, tmp_path / "cut.aoz", "f32")
    z = load_aoz(tmp_path / "cut.aoz")
    assert z.sphere_share == 0.8 and np.array_equal(z.rig_.sphere_group, m.rig_.sphere_group)
    assert np.array_equal(z.rig.sphere_group, rig.sphere_group)
    np.testing.assert_allclose(z.predict(x[:5]), pred[:5], atol=1e-6)
    with pytest.raises(AomitsubaError, match="sphere_share"):
        ProxyAO(rig, sphere_share=1.5).fit(x, ao)


def test_monotone_coef_is_the_bounded_least_squares_minimizer():
    """Against scipy's bounded least squares on the ridge-augmented system, per vertex; the
    planted slopes are partly positive so the bounds bind."""
    from scipy.optimize import lsq_linear
    rng = np.random.default_rng(4)
    v, f, c = 12, 80, 21
    x = rng.normal(size=(v, f, c)) + 0.8 * rng.normal(size=(v, f, 1))     # correlated columns
    x[..., 0] = 1.0
    true = rng.normal(0.0, 0.5, (v, c))
    y = np.einsum("vfi,vi->vf", x, true) + 0.1 * rng.normal(size=(v, f))
    lam = 1e-3
    xtx, xty = np.einsum("vfi,vfj->vij", x, x), np.einsum("vfi,vf->vi", x, y)
    got = monotone_coef(xtx, xty, lam, f)
    upper = np.full(c, np.inf)
    upper[SIGNED] = 0.0
    pen = np.sqrt(lam * f) * np.eye(c)[1:]
    bound = 0
    for i in range(v):
        ref = lsq_linear(np.vstack([x[i], pen]), np.r_[y[i], np.zeros(c - 1)], bounds=(-np.inf, upper),
                         tol=1e-12, lsmr_tol="auto").x
        np.testing.assert_allclose(got[i], ref, atol=1e-6)
        bound += int((ref[SIGNED] > -1e-9).sum())
    assert bound >= v                                    # the bounds bind on most vertices
    free = ridge_coef(xtx, xty, lam, f)
    assert (free[:, SIGNED] > 1e-3).any() and (got[:, SIGNED] <= 0).all()


def test_absolute_loss_resists_buried_frames_and_is_kept_in_the_file(rig_and_inputs, tmp_path):
    _, rig, x, _ = rig_and_inputs
    d = design(features(rig, x)).astype(np.float64)
    rng = np.random.default_rng(3)
    coef = np.zeros((len(rig.vertices), d.shape[-1]))
    coef[:, 0] = 0.8
    coef[:, SIGNED] = -rng.uniform(0.0, 0.3, (len(coef), len(SIGNED)))
    clean = np.clip(np.einsum("fvi,vi->fv", d, coef), 0, 1)
    ao = clean.copy()
    ao[rng.random(ao.shape) < 0.05] = 0.0                      # a few frames' skin buried: AO 0
    ao = ao.astype(np.float32)
    sq = ProxyAO(rig, sphere_share=1.0, mirror=False, loss="squared").fit(x, ao)
    ab = ProxyAO(rig, sphere_share=1.0, mirror=False).fit(x, ao)          # the default: absolute
    assert ab.loss == "absolute"
    assert np.abs(ab.predict(x) - clean).mean() < 0.5 * np.abs(sq.predict(x) - clean).mean()
    back = load_model(save_model(ab, tmp_path / "a.npz"))
    assert back.loss == "absolute"
    np.testing.assert_array_equal(back.predict(x[:3]), ab.predict(x[:3]))
