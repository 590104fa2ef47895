"""Stability suite: where and how a fitted AO model fails, on in-memory arrays.

Every function takes plain arrays (features [F,P], ao [F,V], labels [F], sequence [F], ...)
and an unfitted estimator *template* on the ClusteredAO API (``fit(features, ao, groups=)``,
``predict(features)``); it clones the template (scikit-learn ``clone``) for each fit, so
the suite runs on small synthetic data as well as on a baked dataset. Every fit gets the
training frames' sequence ids as ``groups`` when the caller passes them, so ``ridge="auto"``
cross-validates its lambdas over whole sequences as ``aomitsuba fit`` does (without them it
falls back to GCV, which picks lambda ~ 0 on temporally correlated frames).
Errors are per-vertex absolute AO errors, averaged as stated in each function.

The hold-out split is by sequence (a clip or cycle): frames of one sequence are strongly
correlated, so testing on frames of a training sequence would measure interpolation
between neighbouring frames, not generalization to a new motion. :func:`label_holdout` is
the explicit alternative: the test frames are those whose label matches given glob patterns
(e.g. ``"*:s3"``, one subject of motion capture labelled ``<class>:s<subject>``).
"""

from __future__ import annotations

import fnmatch
import math
import time
import warnings

import numpy as np
from scipy.stats import spearmanr
from sklearn.base import clone

from ..errors import AomitsubaError
from ..model.blending import cluster_distances, standardize


def holdout_split(labels: np.ndarray, sequence: np.ndarray, test_fraction: float = 0.25) -> np.ndarray:
    """[F] bool test mask: per class, its last ``ceil(test_fraction * n)`` sequences by id.

    A class with a single sequence stays entirely in training. Deterministic.
    """
    labels, sequence = np.asarray(labels).astype(str), np.asarray(sequence)
    if not 0 < test_fraction < 1:
        raise AomitsubaError(f"test_fraction must be in (0, 1), got {test_fraction}")
    test = np.zeros(len(labels), bool)
    for c in np.unique(labels):
        seqs = np.unique(sequence[labels == c])
        if len(seqs) < 2:
            continue
        n = min(len(seqs) - 1, max(1, math.ceil(test_fraction * len(seqs))))
        test |= (labels == c) & np.isin(sequence, seqs[-n:])
    return test


def label_holdout(labels: np.ndarray, patterns) -> np.ndarray:
    """[F] bool test mask: the frames whose label matches any of the fnmatch-style glob
    ``patterns`` (case-sensitive, e.g. ``("*:s3",)``, ``("walk:*", "run:s5")``).

    Raises AomitsubaError when there is no pattern, when a pattern matches no label, or when
    the patterns match every frame (nothing left to train on).
    """
    labels = np.asarray(labels).astype(str)
    patterns = tuple(patterns)
    if not patterns:
        raise AomitsubaError("hold-out: no label pattern given")
    names = np.unique(labels)
    test = np.zeros(len(labels), bool)
    for pat in patterns:
        hit = [n for n in names if fnmatch.fnmatchcase(n, pat)]
        if not hit:
            shown = ", ".join(names[:8]) + (f", ... ({len(names)} labels)" if len(names) > 8 else "")
            raise AomitsubaError(f"hold-out pattern {pat!r} matches no frame label (labels: {shown})")
        test |= np.isin(labels, hit)
    if test.all():
        raise AomitsubaError(f"hold-out patterns {', '.join(patterns)} match all {len(labels)} frames: "
                             "nothing is left to train on")
    return test


def frame_errors(pred: np.ndarray, ao: np.ndarray) -> np.ndarray:
    """[F] mean over vertices of |pred - ao| for pred, ao [F,V]."""
    return np.abs(np.asarray(pred, np.float64) - np.asarray(ao, np.float64)).mean(axis=1)


def fit_predict(template, features_train, ao_train, features_test, groups=None,
                **params) -> tuple[object, np.ndarray]:
    """Clone ``template`` with ``params``, fit (``groups`` [F_train] sequence ids or None),
    predict: (model, pred [F_test,V])."""
    model = clone(template).set_params(**params) if params else clone(template)
    model.fit(features_train, ao_train, groups=groups)
    return model, model.predict(features_test)


def nearest_cluster(model, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(nearest cluster [F] int, its distance d_(1) [F]) in the model's own metric.

    A RegionalAO has a nearest cluster per region: the id then numbers the combinations of
    the regions' nearest clusters (it changes when any region's does) and the distance is
    the mean over regions of each region's d_(1)."""
    models = model.region_models()
    if len(models) > 1:
        parts = [nearest_cluster(m, features) for m in models]
        ids = np.stack([k for k, _ in parts], axis=1)
        return (np.unique(ids, axis=0, return_inverse=True)[1].reshape(-1),
                np.mean([d for _, d in parts], axis=0))
    d = cluster_distances(model, standardize(model, features))
    k = d.argmin(axis=1)
    return k, d[np.arange(len(d)), k]


# -- held-out motion class --------------------------------------------------------------------

def held_out_class(template, features, ao, labels, test, groups=None) -> dict:
    """Train without one motion class, test on it; compare with training on every class.

    For each class c with test frames: ``in_class`` = error on c's test frames of the model
    fitted on all training frames; ``held_out`` = error on the same frames of the model fitted
    on the training frames of the other classes. ``ratio = held_out / in_class``.
    ``groups``: [F] sequence ids (or None), subset like the frames for each fit.

    Returns:
        {"classes": {c: {"in_class", "held_out", "ratio", "frames"}}, "max_ratio", "worst_class"}
    """
    labels, test = np.asarray(labels).astype(str), np.asarray(test, bool)
    train = ~test
    g = None if groups is None else np.asarray(groups)
    _, pred_all = fit_predict(template, features[train], ao[train], features[test],
                              None if g is None else g[train])
    err_all = frame_errors(pred_all, ao[test])
    out = {}
    for c in np.unique(labels[test]):
        sel = labels[test] == c
        keep = train & (labels != c)
        if not keep.any():
            continue
        _, pred = fit_predict(template, features[keep], ao[keep], features[test][sel],
                              None if g is None else g[keep])
        held = float(frame_errors(pred, ao[test][sel]).mean())
        inc = float(err_all[sel].mean())
        out[c] = {"in_class": inc, "held_out": held, "ratio": held / max(inc, 1e-12), "frames": int(sel.sum())}
    if not out:
        raise AomitsubaError("held-out class test needs test frames of at least two classes")
    worst = max(out, key=lambda c: out[c]["ratio"])
    return {"classes": out, "max_ratio": out[worst]["ratio"], "worst_class": worst}


# -- cluster transitions ----------------------------------------------------------------------

def transition_pops(pred, gt, nearest, sequence, frame_index) -> dict:
    """Frame-to-frame AO change at the model's cluster switches, relative to elsewhere.

    For consecutive rows of one sequence (frame_index increasing; a dataset baked at a frame
    stride has larger steps, and normalizing by GT's change keeps that fair), ``dm[t] = mean_v |pred[t+1] -
    pred[t]|`` and ``dg[t]`` the same for ground truth. A switch is a transition where the
    nearest cluster changes. The pop metric is

        pop = (sum_S dm / sum_S dg) / (sum_~S dm / sum_~S dg)

    the model's change relative to the truth's at switches, over the same ratio elsewhere:
    about 1 for a model continuous across switches, larger where it jumps. Normalizing by
    ``dg`` cancels the speed of the motion; GT noise enters both sums alike.

    Args:
        pred, gt: [F,V] AO; nearest: [F] nearest cluster; sequence, frame_index: [F].

    Returns:
        {"pop", "switches", "transitions", "dm" [T], "dg" [T], "switch" [T] bool, "t" [T] frame
        of each transition's first frame}
    """
    seq, fi, k = np.asarray(sequence), np.asarray(frame_index), np.asarray(nearest)
    cons = np.flatnonzero((seq[1:] == seq[:-1]) & (fi[1:] > fi[:-1]))
    p, g = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    dm = np.abs(p[cons + 1] - p[cons]).mean(axis=1)
    dg = np.abs(g[cons + 1] - g[cons]).mean(axis=1)
    sw = k[cons + 1] != k[cons]
    pop = math.nan
    if sw.any() and (~sw).any():
        pop = float((dm[sw].sum() / max(dg[sw].sum(), 1e-12)) / max(dm[~sw].sum() / max(dg[~sw].sum(), 1e-12), 1e-12))
    return {"pop": pop, "switches": int(sw.sum()), "transitions": int(len(cons)),
            "dm": dm, "dg": dg, "switch": sw, "t": cons}


# -- noisy ground truth -----------------------------------------------------------------------

def noise_robustness(template, features_train, ao_train_by_spp: dict, features_test, reference_test,
                     ao_test_by_spp: dict | None = None, groups=None) -> dict:
    """Fit on ground truth baked at several sample counts, test against a high-spp reference.

    Args:
        ao_train_by_spp: {spp: ao [F_train,V]} the training frames baked at each spp.
        reference_test: [F_test,V] the test frames at a much higher spp (>= 4096).
        ao_test_by_spp: optional {spp: [F_test,V]}: the test frames at the same spp, to show the
            noise of the training data itself next to the model's error.
        groups: [F_train] sequence ids of the training frames (or None).

    Returns:
        {"spp": [...], "model_error": [...], "gt_noise": [...] (or None), "degradation":
        model_error at the lowest spp / at the highest}
    """
    spps = sorted(ao_train_by_spp)
    errs, noise = [], []
    for s in spps:
        _, pred = fit_predict(template, features_train, ao_train_by_spp[s], features_test, groups)
        errs.append(float(frame_errors(pred, reference_test).mean()))
        if ao_test_by_spp is not None and s in ao_test_by_spp:
            noise.append(float(frame_errors(ao_test_by_spp[s], reference_test).mean()))
    return {"spp": spps, "model_error": errs, "gt_noise": noise if len(noise) == len(spps) else None,
            "degradation": errs[0] / max(errs[-1], 1e-12)}


# -- extrapolation ----------------------------------------------------------------------------

def extrapolation(model, features_test, errors_test, n_bins: int = 6) -> dict:
    """Per-frame error against the pose's distance to its nearest cluster (model metric).

    ``far_near_ratio``: mean error of the farthest 10 % of test poses over that of the nearest
    50 %. ``spearman``: rank correlation of distance and error.

    Returns:
        {"distance" [F], "error" [F], "bin_edges" [B+1], "bin_error" [B], "bin_count" [B],
         "far_near_ratio", "spearman"}
    """
    _, dist = nearest_cluster(model, features_test)
    e = np.asarray(errors_test, np.float64)
    edges = np.quantile(dist, np.linspace(0, 1, n_bins + 1))
    which = np.clip(np.searchsorted(edges, dist, side="right") - 1, 0, n_bins - 1)
    bin_err = np.array([e[which == b].mean() if (which == b).any() else np.nan for b in range(n_bins)])
    near, far = dist <= np.quantile(dist, 0.5), dist >= np.quantile(dist, 0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rho = float(spearmanr(dist, e).statistic) if len(e) > 2 else math.nan
    return {"distance": dist, "error": e, "bin_edges": edges, "bin_error": bin_err,
            "bin_count": np.bincount(which, minlength=n_bins),
            "far_near_ratio": float(e[far].mean() / max(e[near].mean(), 1e-12)), "spearman": rho}


# -- clusters x dims ------------------------------------------------------------------------

def grid_sensitivity(template, features_train, ao_train, features_test, ao_test,
                     clusters=(1, 2, 4, 8, 16), dims=(0, 1, 2, 4, 8), groups=None) -> dict:
    """Test error of the template over a clusters x dims grid (a failed fit -- e.g. more
    clusters than distinct poses -- is NaN, with its message in ``failures``). ``groups``:
    [F_train] sequence ids of the training frames (or None).

    Returns:
        {"clusters", "dims", "error" [nK,nD], "models" {(k,d): fitted model},
         "fit_seconds" {(k,d): s}, "failures"}
    """
    err = np.full((len(clusters), len(dims)), np.nan)
    models, failures, fit_s = {}, {}, {}
    for i, k in enumerate(clusters):
        for j, d in enumerate(dims):
            m = clone(template).set_params(n_clusters=int(k), n_dims=int(d))
            t0 = time.perf_counter()
            try:
                m.fit(features_train, ao_train, groups=groups)
            except AomitsubaError as e:
                failures[f"{k}x{d}"] = str(e)
                continue
            fit_s[(int(k), int(d))] = time.perf_counter() - t0
            pred = m.predict(features_test)
            err[i, j] = frame_errors(pred, ao_test).mean()
            models[(int(k), int(d))] = m
    return {"clusters": list(map(int, clusters)), "dims": list(map(int, dims)), "error": err,
            "models": models, "fit_seconds": fit_s, "failures": failures}


def tiny_clusters(template, features_train, ao_train, labels_train, features_test, ao_test,
                  multiples=(1, 2, 4, 8), groups=None) -> dict:
    """More clusters than distinct motions: K = multiple x (number of motion classes).
    ``groups``: [F_train] sequence ids of the training frames (or None).

    Reports the test error and the smallest cluster's training-frame count for each K;
    ``ratio`` = error at the largest K that fitted / error at K = number of classes.
    """
    n_classes = len(np.unique(np.asarray(labels_train).astype(str)))
    rows = []
    for mlt in multiples:
        k = int(mlt * n_classes)
        if k > len(features_train):
            rows.append({"k": k, "error": math.nan, "min_size": 0, "failure": "more clusters than frames"})
            continue
        try:
            m, pred = fit_predict(template, features_train, ao_train, features_test, groups, n_clusters=k)
        except AomitsubaError as e:
            rows.append({"k": k, "error": math.nan, "min_size": 0, "failure": str(e)})
            continue
        near, _ = nearest_cluster(m, features_train)
        sizes = np.bincount(near, minlength=k)
        rows.append({"k": k, "error": float(frame_errors(pred, ao_test).mean()),
                     "min_size": int(sizes.min()), "failure": None})
    ok = [r for r in rows if r["failure"] is None]
    ratio = ok[-1]["error"] / max(ok[0]["error"], 1e-12) if len(ok) >= 2 and ok[0]["k"] == n_classes else math.nan
    return {"n_classes": n_classes, "rows": rows, "ratio": float(ratio)}
