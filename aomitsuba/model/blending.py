"""The pose clusters of a clustered model and the moving-least-squares blend over them.

:class:`~aomitsuba.model.clustered.ClusteredAO` (and every estimator built on it) places K
clusters in the standardized pose space ``z = (x - feature_mean_) / feature_scale_``
(:func:`standardize`) with :func:`pose_clusters` (its fit's step 2), measures a pose's
distance to each cluster in units of the cluster's radius (:func:`cluster_distances`) and
blends the nearest clusters' linear models (:func:`blend_weights`, the one statement of the
formula below, which the Dr.Jit evaluator and the GLSL export implement too).

Prediction (MLS blending). With the distances ``d_k = |z - centers_[k]| / cluster_scale_[k]``
sorted ``d_(1) <= d_(2) <= ...`` and ``m = min(n_blend, K)``, the m nearest clusters blend with

    b    = max(min(d_(m+1) - d_(1), 1), 1e-12)        (d_(m+1) = +inf when K <= m)
    r_k  = (d_k - d_(1)) / b
    phi(r) = (1 - r^2)^2 for r < 1, else 0
    w_k  = phi(r_k) / sum_j phi(r_j)                   (the nearest has phi = 1: sum >= 1)
    y_k  = clip(pca_components_[k] @ (z - pca_mean_[k]), y_lo_[k], y_hi_[k])
    AO   = clamp(sum_k w_k (coef_[k,v,0] + coef_[k,v,1:] . y_k), 0, 1)

Why this form: every term is continuous in the pose (the clip too). Where the nearest cluster changes,
``d_(1)`` is a continuous minimum and the two clusters trade places smoothly; where the
m-nearest set changes (``d_(m) = d_(m+1)``), the leaving cluster has ``r >= 1`` so its
weight is already 0. The cap ``b <= 1`` makes the support compact in absolute terms: a
cluster more than one ``cluster_scale_`` unit (= ``blend_width`` cluster radii) farther
than the nearest has weight exactly 0, so deep inside a cluster its own model is used
alone and a piecewise-linear truth is reproduced exactly. ``n_blend = 1`` is
nearest-cluster prediction (:class:`~aomitsuba.model.baselines.NearestClusterAO`).
The only discontinuity is at exact ties of ``m + 1`` clusters (measure zero).
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning

from ..errors import AomitsubaError


def pose_clusters(z: np.ndarray, w: np.ndarray, n_clusters: int, blend_width: float, n_init: int,
                  random_state: int) -> tuple[np.ndarray, np.ndarray]:
    """The clusters of the standardized training poses (the fit's step 2).

    Args:
        z: [F,P] standardized poses; w: [F] frame weights (> 0 somewhere).
        n_clusters: K; blend_width: the blending band in cluster radii; n_init,
            random_state: k-means restarts and seed (K = 1: the weighted mean, no k-means).

    Returns:
        centers [K,P] float32 (weighted k-means in z-space) and cluster_scale [K] float32
        (``blend_width`` times the weighted RMS distance of the cluster's k-means frames to
        its centre; a cluster whose frames all sit on the centre borrows the median radius of
        the others, 1 if there is none).
    """
    k = n_clusters
    if k == 1:
        centers, labels = ((w @ z) / w.sum())[None], np.zeros(len(z), np.int64)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            try:
                km = KMeans(n_clusters=k, n_init=n_init, random_state=random_state)
                km.fit(z, sample_weight=w)
            except ConvergenceWarning as e:
                raise AomitsubaError(f"n_clusters={k} is more than the distinct training "
                                     f"poses ({e})") from None
        centers, labels = km.cluster_centers_, km.labels_
    sq = ((z - centers[labels]) ** 2).sum(axis=1)
    rms = np.array([np.sqrt((w[labels == j] @ sq[labels == j]) / max(w[labels == j].sum(), 1e-300))
                    if (labels == j).any() else 0.0 for j in range(k)])
    good = rms > 1e-9 * max(1.0, rms.max(initial=0.0))
    rms[~good] = np.median(rms[good]) if good.any() else 1.0
    return centers.astype(np.float32), (blend_width * rms).astype(np.float32)


def standardize(model, features) -> np.ndarray:
    """z [F,P] float64 = (features - feature_mean_) / feature_scale_."""
    x = np.asarray(features, np.float64)
    p = model.feature_mean_.shape[0]
    if x.ndim != 2 or x.shape[1] != p:
        raise AomitsubaError(f"features have shape {x.shape}, the model expects [F,{p}]")
    return (x - model.feature_mean_) / model.feature_scale_


def cluster_distances(model, z: np.ndarray) -> np.ndarray:
    """d [F,K] = |z - centers_[k]| / cluster_scale_[k] for standardized poses z [F,P]."""
    c = model.centers_.astype(np.float64)
    sq = (z ** 2).sum(1)[:, None] - 2 * z @ c.T + (c ** 2).sum(1)[None, :]
    return np.sqrt(np.maximum(sq, 0.0)) / model.cluster_scale_.astype(np.float64)


def blend_weights(model, features):
    """The per-frame blending state of a fitted model (the shader's uniforms).

    Args:
        model: a fitted ClusteredAO (or baseline).
        features: [F,P] pose features.

    Returns:
        idx [F,m] int32 active clusters (nearest first), w [F,m] float32 weights (sum 1),
        y [F,m,D] float32 reduced coordinates of the pose in each active cluster, clamped
        to ``[y_lo_[k], y_hi_[k]]`` (m = min(n_blend, K); D = the model's padded dims,
        zeros past ``n_dims_[k]``).
    """
    z = standardize(model, features)
    dist = cluster_distances(model, z)
    k = dist.shape[1]
    m = min(int(getattr(model, "n_blend", 1)), k)
    order = np.argsort(dist, axis=1, kind="stable")
    idx = order[:, :m]
    ds = np.take_along_axis(dist, order, axis=1)
    nxt = ds[:, m] if k > m else np.full(len(z), np.inf)
    b = np.maximum(np.minimum(nxt - ds[:, 0], 1.0), 1e-12)
    r = (ds[:, :m] - ds[:, :1]) / b[:, None]
    phi = np.where(r < 1.0, (1.0 - r ** 2) ** 2, 0.0)
    w = phi / phi.sum(axis=1, keepdims=True)

    comps = model.pca_components_.astype(np.float64)
    y = np.zeros((len(z), m, comps.shape[1]))
    for j in range(k):   # only the active (frame, cluster) pairs: O(F m P D)
        f, slot = np.nonzero(idx == j)
        if len(f):
            y[f, slot] = np.clip((z[f] - model.pca_mean_[j]) @ comps[j].T,
                                 model.y_lo_[j], model.y_hi_[j])
    return idx.astype(np.int32), w.astype(np.float32), y.astype(np.float32)
