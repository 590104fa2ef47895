"""Stability suite on small synthetic data with known structure.

Poses: per class, closed loops in a 3-D latent space lifted to P features; AO: a smooth,
nonlinear (tanh) function of the pose per vertex, so a single linear model cannot fit it but
local linear models can.
"""

import math

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.model.baselines import NearestClusterAO
from aomitsuba.model.clustered import ClusteredAO
from aomitsuba.validate import stability as st


def synthetic(n_classes=4, seqs=4, frames=40, p=10, v=300, seed=0):
    rng = np.random.default_rng(seed)
    lift = rng.normal(size=(3, p))
    centres = rng.normal(scale=2.0, size=(n_classes, 3))
    axes = rng.normal(size=(n_classes, 2, 3))
    wv, bv = rng.normal(size=(p, v)) / np.sqrt(p), rng.normal(scale=0.5, size=v)
    x, lab, seq, fi = [], [], [], []
    for c in range(n_classes):
        for s in range(seqs):
            t = np.linspace(0, 2 * np.pi, frames) + rng.uniform(0, 2 * np.pi)
            lat = centres[c] + np.cos(t)[:, None] * axes[c, 0] + np.sin(t)[:, None] * axes[c, 1] * (1 + 0.2 * s)
            x.append(lat @ lift)
            lab += [f"c{c}"] * frames
            seq += [c * seqs + s] * frames
            fi.append(np.arange(frames))
    x = np.concatenate(x).astype(np.float32)
    ao = (0.5 + 0.4 * np.tanh(0.5 * x @ wv + bv)).astype(np.float32)
    return x, ao, np.array(lab), np.array(seq, np.int32), np.concatenate(fi).astype(np.int32)


@pytest.fixture(scope="module")
def data():
    x, ao, lab, seq, fi = synthetic()
    return {"x": x, "ao": ao, "labels": lab, "sequence": seq, "frame_index": fi,
            "test": st.holdout_split(lab, seq)}


def test_holdout_split_keeps_sequences_whole(data):
    test, seq, lab = data["test"], data["sequence"], data["labels"]
    for s in np.unique(seq):
        assert len(np.unique(test[seq == s])) == 1  # a sequence is all train or all test
    for c in np.unique(lab):
        assert test[lab == c].any() and (~test[lab == c]).any()
    assert np.array_equal(test, st.holdout_split(lab, seq))
    one = st.holdout_split(np.array(["a"] * 5), np.zeros(5, int))
    assert not one.any()  # a single sequence cannot be held out
    with pytest.raises(AomitsubaError):
        st.holdout_split(lab, seq, 1.5)


def test_label_holdout_selects_exactly_the_matching_labels():
    labels = np.array(["walk:s1", "walk:s3", "dance:s3", "dance:s5", "walk:s13", "run:s3"])
    np.testing.assert_array_equal(st.label_holdout(labels, ("*:s3",)), [0, 1, 1, 0, 0, 1])  # not walk:s13
    np.testing.assert_array_equal(st.label_holdout(labels, ["walk:*", "dance:s5"]), [1, 1, 0, 1, 1, 0])
    np.testing.assert_array_equal(st.label_holdout(labels, ("run:s[0-4]",)), [0, 0, 0, 0, 0, 1])
    with pytest.raises(AomitsubaError, match=r"pattern '\*:s9' matches no frame label"):
        st.label_holdout(labels, ("*:s3", "*:s9"))
    with pytest.raises(AomitsubaError, match="Walk:s1"):  # case-sensitive
        st.label_holdout(labels, ("Walk:s1",))
    with pytest.raises(AomitsubaError, match="nothing is left to train on"):
        st.label_holdout(labels, ("*:s*",))
    with pytest.raises(AomitsubaError, match="no label pattern"):
        st.label_holdout(labels, ())


def test_transition_pop_metric_known_cases():
    rng = np.random.default_rng(0)
    f, v = 60, 50
    gt = np.cumsum(rng.normal(scale=0.01, size=(f, v)), axis=0) + 0.5
    nearest = (np.arange(f) >= 30).astype(int)
    seq, fi = np.zeros(f, int), np.arange(f)
    same = st.transition_pops(gt, gt, nearest, seq, fi)
    assert same["pop"] == pytest.approx(1.0) and same["switches"] == 1 and same["transitions"] == f - 1
    jump = gt.copy()
    jump[30:] += 0.05  # a pop of 5x the typical per-frame change at the switch
    assert st.transition_pops(jump, gt, nearest, seq, fi)["pop"] > 4
    # a sequence break is not a transition
    seq2 = (np.arange(f) >= 30).astype(int)
    r = st.transition_pops(jump, gt, nearest, seq2, fi)
    assert r["switches"] == 0 and math.isnan(r["pop"])


def test_mls_blending_pops_less_than_nearest_cluster(data):
    x, ao, test = data["x"], data["ao"], data["test"]
    pops = {}
    for name, tmpl in (("mls", ClusteredAO(8, 3)), ("nearest", NearestClusterAO(8, 3))):
        m, pred = st.fit_predict(tmpl, x[~test], ao[~test], x[test])
        k, _ = st.nearest_cluster(m, x[test])
        pops[name] = st.transition_pops(pred, ao[test], k, data["sequence"][test],
                                        data["frame_index"][test])
    assert pops["mls"]["switches"] > 5
    assert pops["nearest"]["pop"] > pops["mls"]["pop"]


def test_held_out_class_is_harder(data):
    r = st.held_out_class(ClusteredAO(8, 3), data["x"], data["ao"], data["labels"], data["test"])
    assert set(r["classes"]) == set(np.unique(data["labels"]))
    assert all(c["ratio"] > 1 for c in r["classes"].values())  # unseen poses: extrapolation
    assert r["max_ratio"] == max(c["ratio"] for c in r["classes"].values())


def test_noise_robustness_orders_by_noise(data):
    x, ao, test = data["x"], data["ao"], data["test"]
    rng = np.random.default_rng(1)
    noisy = {s: np.clip(ao + rng.normal(size=ao.shape) * 0.3 / math.sqrt(s), 0, 1) for s in (4, 16, 64)}
    r = st.noise_robustness(ClusteredAO(8, 3), x[~test], {s: a[~test] for s, a in noisy.items()}, x[test],
                            ao[test], {s: a[test] for s, a in noisy.items()})
    assert r["spp"] == [4, 16, 64]
    assert r["model_error"][0] > r["model_error"][1] > r["model_error"][2]
    assert r["degradation"] > 1
    # regression averages the noise: the model beats its own noisy training data
    assert all(m < n for m, n in zip(r["model_error"], r["gt_noise"]))


def test_extrapolation_error_grows_with_distance(data):
    x, ao, test = data["x"], data["ao"], data["test"]
    m, pred = st.fit_predict(ClusteredAO(8, 3), x[~test], ao[~test], x[test])
    far = x[test] * 1.6  # poses pushed away from the training set
    xs = np.concatenate([x[test], far])
    errs = st.frame_errors(m.predict(xs), np.concatenate([ao[test], _truth_like(data, far)]))
    r = st.extrapolation(m, xs, errs)
    assert r["spearman"] > 0.3 and r["far_near_ratio"] > 1.5
    assert r["bin_count"].sum() == len(xs) and len(r["bin_error"]) == 6


def _truth_like(data, x):
    """The synthetic AO function at new poses (same seed as ``synthetic``)."""
    rng = np.random.default_rng(0)
    p, v = data["x"].shape[1], data["ao"].shape[1]
    rng.normal(size=(3, p)); rng.normal(scale=2.0, size=(4, 3)); rng.normal(size=(4, 2, 3))
    wv, bv = rng.normal(size=(p, v)) / np.sqrt(p), rng.normal(scale=0.5, size=v)
    return (0.5 + 0.4 * np.tanh(0.5 * x @ wv + bv)).astype(np.float32)


def test_truth_like_reproduces_the_generator(data):
    assert np.allclose(_truth_like(data, data["x"]), data["ao"], atol=1e-6)


def test_grid_and_tiny_clusters(data):
    x, ao, test, lab = data["x"], data["ao"], data["test"], data["labels"]
    g = st.grid_sensitivity(ClusteredAO(), x[~test], ao[~test], x[test], ao[test],
                            clusters=(1, 4, 8), dims=(0, 3))
    assert g["error"].shape == (2 + 1, 2) and not np.isnan(g["error"]).any()
    assert g["error"][-1, -1] < 0.5 * g["error"][0, 0]  # static (1 x 0) is the worst corner
    assert (1, 0) in g["models"]
    r = st.tiny_clusters(ClusteredAO(n_dims=3), x[~test], ao[~test], lab[~test], x[test], ao[test],
                         multiples=(1, 4))
    assert [row["k"] for row in r["rows"]] == [4, 16] and r["n_classes"] == 4
    assert r["rows"][1]["min_size"] < r["rows"][0]["min_size"]
    assert np.isfinite(r["ratio"])


def test_grid_records_failed_fits(data):
    x, ao = data["x"][:6], data["ao"][:6]
    g = st.grid_sensitivity(ClusteredAO(), x, ao, x, ao, clusters=(1, 10), dims=(0,))
    assert np.isnan(g["error"][1, 0]) and "10x0" in g["failures"]


class _GroupsSeen(ClusteredAO):
    """ClusteredAO that records each fit's frame count and groups (clones share the log)."""

    log: list = []

    def fit(self, features, ao, sample_weight=None, groups=None):
        _GroupsSeen.log.append((len(features), None if groups is None else np.asarray(groups).copy()))
        return super().fit(features, ao, sample_weight, groups)


def test_every_refit_gets_the_training_sequences_as_groups(data):
    x, ao, test, lab, seq = data["x"], data["ao"], data["test"], data["labels"], data["sequence"]
    tr = ~test
    log = _GroupsSeen.log
    log.clear()
    tmpl = _GroupsSeen(4, 3)
    st.held_out_class(tmpl, x, ao, lab, test, groups=seq)
    # the all-class fit, then one per class without it: groups are those fits' own frames
    assert [(n, g.tolist()) for n, g in log[:2]] == [(tr.sum(), seq[tr].tolist()),
                                                      ((tr & (lab != "c0")).sum(), seq[tr & (lab != "c0")].tolist())]
    st.noise_robustness(tmpl, x[tr], {4: ao[tr]}, x[test], ao[test], groups=seq[tr])
    st.grid_sensitivity(tmpl, x[tr], ao[tr], x[test], ao[test], clusters=(2,), dims=(3,), groups=seq[tr])
    st.tiny_clusters(tmpl, x[tr], ao[tr], lab[tr], x[test], ao[test], multiples=(1,), groups=seq[tr])
    assert len(log) == 1 + 4 + 3
    assert all(g is not None and len(g) == n for n, g in log)
    assert all(np.array_equal(g, seq[tr]) for _, g in log[-3:])
    # what the groups change: group-CV lambdas, not GCV's (~0 on correlated frames)
    m, _ = st.fit_predict(ClusteredAO(4, 3), x[tr], ao[tr], x[test], seq[tr])
    np.testing.assert_array_equal(m.ridge_, ClusteredAO(4, 3).fit(x[tr], ao[tr], groups=seq[tr]).ridge_)
    assert not np.allclose(m.ridge_, ClusteredAO(4, 3).fit(x[tr], ao[tr]).ridge_)
