"""The feature-map choice (experiments.proxy_features): its features on hand-built
cases, its leave-one-subject-out fit and its choice rule."""

import numpy as np

from aomitsuba.character.regions import BODY_REGIONS
from aomitsuba.model.spheres import GROUPS, IGNORED, ProxyRig
from experiments import proxy_features as pf

ADJ = GROUPS.index("adjacent")


def _rot_z(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rig():
    """Two vertices at the origin and at x = 2 (dominant bone 0; the second weighted half on bone 1), four spheres
    of radius 1: on bone 1 at x = 0.5 and 1.5 (listed for bone 0, torso), on bone 2 at y = 0.5
    (adjacent to bone 0), on bone 0 at the origin (bone 0's own: not listed)."""
    table = np.full((3, 4), IGNORED, np.uint8)
    table[0] = [0, 0, ADJ, IGNORED]
    return ProxyRig(vertices=np.array([[0, 0, 0], [2, 0, 0]], np.float32), normals=np.zeros((2, 3), np.float32),
                    joints=np.array([[0, 0, 0, 0], [0, 1, 0, 0]], np.int32),
                    weights=np.array([[1, 0, 0, 0], [0.5, 0.5, 0, 0]], np.float32),
                    vertex_bone=np.array([0, 0], np.int32), sphere_bone=np.array([1, 1, 2, 0], np.int32),
                    sphere_center=np.array([[0.5, 0, 0], [1.5, 0, 0], [0, 0.5, 0], [0, 0, 0]], np.float32),
                    sphere_radius=np.ones(4, np.float32), sphere_group=table,
                    bone_parent=np.array([0, 0, 0], np.int32))


def _frames():
    """Frame 0 the rest pose; frame 1 bone 1 moved by +0.5 in x."""
    a = np.tile(np.eye(3, 4, dtype=np.float32), (2, 3, 1, 1))
    a[1, 1, 0, 3] = 0.5
    return a


def test_penetration_sums_on_a_hand_built_case():
    """The "inside" block is the model's penetration sums (aomitsuba.model.spheres.features)."""
    from aomitsuba.model.spheres import features
    frames = _frames()
    n = len(GROUPS)
    h = features(_rig(), frames.reshape(len(frames), -1), "numpy")[..., n:n + 3]
    # vertex 0, rest: q = 0.25, 2.25 (torso), 0.25 (adjacent); the own-bone sphere at q = 0 is not listed
    np.testing.assert_allclose(h[0, 0], [0.75, (1 - 0.0625) + (1 - 0.5625), 0.75], atol=1e-6)
    # bone 1 moved: its spheres at q = 1 and 4
    np.testing.assert_allclose(h[1, 0], [0.0, 0.75, 0.75], atol=1e-6)
    # vertex 1 (rest x = 2, weighted half on bone 1: x = 2.25 in frame 1): q = 2.25, 0.25 / 1.5625, 0.0625
    np.testing.assert_allclose(h[0, 1], [0.75, 0.4375 + 0.9375, 0.0], atol=1e-6)
    np.testing.assert_allclose(h[1, 1], [1 - 0.0625, (1 - 1.5625 / 4) + (1 - 0.0625 / 4), 0.0], atol=1e-6)


def test_region_table_of_fine():
    tab = pf.region_table(_rig(), ["Hips", "LeftArm", "Head"])     # spheres' bones: 1, 1, 2, 0
    regions = list(BODY_REGIONS)
    arm = regions.index("left upper arm")
    np.testing.assert_array_equal(tab[0], [arm, arm, pf.N_REGIONS, pf.N_REGIONS + 1])
    assert (tab[1:] == pf.N_REGIONS + 1).all()


def test_fine_group_sums_add_up_to_the_proxy_groups():
    from aomitsuba.character.procedural import build_procedural
    from aomitsuba.model.spheres import skin_inputs
    from aomitsuba.motion.synth import synthesize
    ch = build_procedural()
    rig = ProxyRig.of(ch, vertices_per_sphere=200)
    x = skin_inputs(ch, synthesize(frames=6, seed=1))
    f = pf.Features.of(rig, ch.skeleton, x.reshape(len(x), rig.n_joints, 3, 4))
    np.testing.assert_allclose(f.regions.sum(-1), f.groups.sum(-1), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(f.regions[..., -1], f.groups[..., -1], rtol=1e-5, atol=1e-7)   # adjacent
    d = f.design(np.arange(2))
    assert d.shape == (2, len(rig.vertices), sum(pf.BLOCKS.values())) and np.isfinite(d).all()
    # the chosen candidate is what ProxyAO fits: its columns are the model's design, reordered
    from aomitsuba.model.spheres import design, features
    chosen = d[..., pf.columns(pf.CANDIDATES["joint+in2"])]
    model = design(features(rig, x[:2]))
    np.testing.assert_allclose(model, np.concatenate([chosen[..., :9], chosen[..., 18:], chosen[..., 9:18]], -1),
                               atol=2e-5)


def test_relative_rotations():
    a = np.zeros((2, 3, 3, 4))
    for f, angles in enumerate([(0, 30, 75), (0, -10, 20)]):
        for j, deg in enumerate(angles):
            a[f, j, :, :3] = _rot_z(deg)
    rel = pf.relative_rotations(a, np.array([1, 0, 1, 1]), np.array([2, 0, 2, 1]))
    assert rel.shape == (2, 4, 9)
    np.testing.assert_allclose(rel[0, 0], (_rot_z(45) - np.eye(3)).ravel(), atol=1e-12)
    np.testing.assert_allclose(rel[1, 2], (_rot_z(30) - np.eye(3)).ravel(), atol=1e-12)
    np.testing.assert_allclose(rel[:, [1, 3]], 0.0, atol=1e-12)       # a bone against itself


def test_candidates_are_column_sets_of_the_full_design():
    widths = {c: len(pf.columns(b)) for c, b in pf.CANDIDATES.items()}
    assert widths == {"base": 9, "fine": 17, "sq": 15, "joint": 18, "base+in2": 12, "joint+in2": 21,
                      "pair+in2": 21, "joint2+in2": 30}
    assert sum(pf.BLOCKS.values()) == 52
    assert all(pf.columns(b)[0] == 0 for b in pf.CANDIDATES.values())


def _synthetic(f=60, v=4, k=5, seed=0):
    rng = np.random.default_rng(seed)
    x = np.concatenate([np.ones((f, v, 1)), rng.uniform(0, 1, (f, v, k - 1))], -1)
    coef = rng.uniform(-0.1, 0.1, (v, k))
    coef[:, 0] = 0.5
    return x, coef, np.repeat([1, 3, 5], f // 3)


def test_leave_one_subject_out_of_a_design_holding_the_truth_is_exact():
    x, coef, subjects = _synthetic()
    ao = np.einsum("fvi,vi->fv", x[..., :3], coef[:, :3]).astype(np.float32)   # the truth: columns 0-2
    stats = pf.subject_stats(lambda r: x[r], ao, subjects, chunk=7)
    cands = {"truth+": np.arange(5), "truth": np.arange(3), "short": np.arange(2)}
    coefs = pf.loso_coefs(stats, cands)
    errs = pf.loso_errors(lambda r: x[r], ao, subjects, {c: (cands[c], coefs[c]) for c in cands}, chunk=11)
    assert errs["truth"].mean() < 1e-4 and errs["truth+"].mean() < 1e-4
    assert errs["short"].mean() > 1e-3
    np.testing.assert_allclose(coefs["truth"][1], coef[:, :3], atol=1e-3)


def test_a_column_subset_fits_as_its_own_design():
    x, _, subjects = _synthetic(seed=1)
    ao = np.random.default_rng(2).uniform(0, 1, x.shape[:2]).astype(np.float32)
    cols = np.array([0, 3, 1])
    whole = pf.loso_coefs(pf.subject_stats(lambda r: x[r], ao, subjects), {"c": cols})["c"]
    own = pf.loso_coefs(pf.subject_stats(lambda r: x[r][..., cols], ao, subjects), {"c": np.arange(3)})["c"]
    for s in (1, 3, 5):
        np.testing.assert_allclose(whole[s], own[s], atol=1e-10)


def test_choice_prefers_the_smaller_design_within_the_tie():
    rows = {"a": {"K": 9, "inner": 0.03}, "b": {"K": 21, "inner": 0.02995}, "c": {"K": 18, "inner": 0.0301}}
    assert pf.choose(rows) == "a"
    rows["b"]["inner"] = 0.0298
    assert pf.choose(rows) == "b"


def test_the_page_marks_the_choice_and_states_the_protocol():
    def row(k, e):
        return {"K": k, "blocks": ["one", "groups"], "inner": e, "walk": e, "hands": e,
                "per_subject": {"1": e, "3": e}, "per_part": {p: e for p in BODY_REGIONS}}
    rows = {"base": row(9, 0.0305), "joint+in2": row(21, 0.0286)}
    res = {"train": {"frames": 10, "spp": 128, "frames_per_subject": {"1": 4, "3": 6}}, "vertices": 5,
           "spheres": 3, "listed_per_vertex": 2.0, "share": 0.9, "rows": rows, "chosen": pf.choose(rows)}
    page = pf.markdown(res, "python scripts/proxy_features_cmu.py --train t.zarr")
    assert "| **joint+in2** | 21 | **0.0286** | -6.2 % |" in page and "| base | 9 | 0.0305 | +0.0 % |" in page
    assert "Protocol (no test frame is read" in page and "2026-12-15" in page and "within 1e-4" in page
    assert "**Chosen: joint+in2**" in page and "| left hand |" in page
