"""Ridge regression of many targets on a few inputs; lambda by group or generalized CV.

One SVD of the (small) design matrix serves all V right-hand sides and every lambda:
with the weighted, centred inputs ``Xc = U S Vt`` and targets ``Ac``,

    beta(lam) = Vt.T diag(s / (s^2 + lam)) U.T Ac                      [D,V]
    h_i(lam)  = s_i^2 / (s_i^2 + lam),    df(lam) = sum_i h_i
    RSS(lam)  = |Ac|^2 - sum_i (2 h_i - h_i^2) |(U.T Ac)_i|^2          (summed over targets)
    GCV(lam)  = n RSS(lam) / (n - 1 - df(lam))^2                       (the 1: the free intercept)

so a candidate lambda costs O(D V), not a new solve. One lambda is shared by all targets
(vertices): their noise level is alike and a shared lambda keeps the model file free of a
per-vertex number. The intercept is not penalized.

Choosing lambda (``ridge``):

- ``"group-cv"`` (needs ``groups``, e.g. sequence ids): cross-validation over whole groups.
  Neighbouring animation frames are nearly equal, so GCV -- an approximation of
  leave-one-*frame*-out -- sees every held-out frame's twin in the training set and picks
  lambda ~ 0, which overfits poses of unseen sequences. Here each fold leaves out whole
  groups (``GroupKFold``, at most ``MAX_FOLDS`` folds): one SVD per fold, and the held-out
  squared error summed over all frames (weighted) and vertices is, for every grid lambda,

      SSE(lam) = sum_t w_t (|R_t|^2 - 2 (Q_t * g) . C_t + (Q_t * g) G (Q_t * g))

  with ``g = s / (s^2 + lam)``, ``Q = (X_te - mean_tr) Vt.T`` [n_te,r], ``R = A_te - mean_tr``,
  ``B = U.T Ac_tr`` [r,V], ``C = R B.T`` [n_te,r] and ``G = B B.T`` [r,r]: O(n r V) per fold
  and O(n r^2) per lambda. The lambda of least total SSE wins. Lambdas are per frame (the
  penalty of the mean squared error), so folds of different sizes share one grid. With
  ``clip_margin`` the held-out inputs are first clipped to the fold's training range widened
  by that fraction of its width -- the clamp prediction applies (see
  :mod:`aomitsuba.model.blending`), so the CV scores the model as it will be used.
- ``"gcv"``: generalized cross-validation (fallback when groups are unknown).
- a number: that per-frame lambda.
"""

from __future__ import annotations

import numpy as np
from sklearn.model_selection import GroupKFold

# Candidate lambdas, relative to the largest squared singular value per frame (plus 0).
_GRID = np.concatenate([[0.0], np.logspace(-8, 2, 41)])
_CHUNK = 4096    # vertices per block: bounds the float64 temporaries to ~n x 4096
MAX_FOLDS = 10   # group-cv: leave-one-group-out up to this many groups, GroupKFold beyond
_SV_RTOL = 1e-9  # singular values below this (relative) are treated as zero in the folds


def n_groups(groups, weights) -> int:
    """Distinct groups among the frames of positive weight."""
    return len(np.unique(np.asarray(groups)[np.asarray(weights) > 0]))


def ridge_fit(x: np.ndarray, a: np.ndarray, weights: np.ndarray, ridge: str | float = "gcv",
              groups: np.ndarray | None = None, clip_margin: float | None = None):
    """Weighted ridge regression ``a ~ b + x @ beta`` for all columns of ``a`` at once.

    Args:
        x: [n,D] inputs (D may be 0).
        a: [n,V] targets.
        weights: [n] non-negative frame weights (scaled here to mean 1).
        ridge: "group-cv" (needs ``groups`` with >= 2 groups of positive weight), "gcv", or a
            fixed lambda >= 0 for the mean weighted squared error,
            ``(1/n) sum_i w_i (a_i - b - x_i beta)^2 + lambda |beta|^2``.
        groups: [n] group ids (sequences) for "group-cv".
        clip_margin: "group-cv": clip held-out inputs to the training range widened by this
            fraction (None: no clipping).

    Returns:
        intercept [V] f64, beta [D,V] f64, lam (the per-frame lambda used, float).
    """
    n, d = x.shape
    w = np.asarray(weights, np.float64)
    w = w * (n / w.sum())
    x_mean, a_mean = _weighted_means(x, a, w)
    if d == 0 or n < 2:
        return a_mean, np.zeros((d, a.shape[1])), 0.0
    sw = np.sqrt(w)[:, None]
    u, sv, vt = np.linalg.svd(sw * (x - x_mean), full_matrices=False)
    uta, total = _project(u, sw, a, a_mean)

    if ridge == "group-cv":
        if groups is None or n_groups(groups, w) < 2:
            raise ValueError("ridge='group-cv' needs groups with at least 2 distinct values")
        lam = n * group_cv_lambda(x, a, w, np.asarray(groups), _GRID * sv[0] ** 2 / n, clip_margin)
    elif ridge == "gcv":
        lam = _gcv_lambda(sv, (uta ** 2).sum(axis=1), total, n)
    else:
        lam = float(ridge) * n
    beta = vt.T @ ((sv / (sv ** 2 + lam))[:, None] * uta)
    return a_mean - x_mean @ beta, beta, lam / n


def _weighted_means(x, a, w):
    """(x mean [D], a mean [V]) weighted by w (which sums to len(x))."""
    n = w.sum()
    a_mean = np.empty(a.shape[1])
    for s in range(0, a.shape[1], _CHUNK):
        a_mean[s:s + _CHUNK] = (w @ a[:, s:s + _CHUNK].astype(np.float64)) / n
    return (w @ x) / n, a_mean


def _project(u, sw, a, a_mean):
    """(U.T Ac [r,V], |Ac|^2) for the weighted centred targets Ac = sw (a - a_mean)."""
    uta = np.empty((u.shape[1], a.shape[1]))
    total = 0.0
    for s in range(0, a.shape[1], _CHUNK):
        ac = sw * (a[:, s:s + _CHUNK].astype(np.float64) - a_mean[s:s + _CHUNK])
        uta[:, s:s + _CHUNK] = u.T @ ac
        total += float(np.einsum("ij,ij->", ac, ac))
    return uta, total


def group_cv_lambda(x: np.ndarray, a: np.ndarray, w: np.ndarray, groups: np.ndarray,
                    lams: np.ndarray, clip_margin: float | None = None) -> float:
    """The per-frame lambda of ``lams`` [L] with least held-out SSE over group folds
    (see the module docstring); x [n,D], a [n,V], w [n] (mean 1), groups [n]."""
    keep = w > 0
    x, a, w, groups = x[keep], a[keep], w[keep], groups[keep]
    k = min(MAX_FOLDS, len(np.unique(groups)))
    sse = np.zeros(len(lams))
    for tr, te in GroupKFold(n_splits=k).split(x, groups=groups):
        wt = w[tr] * (len(tr) / w[tr].sum())
        x_mean, a_mean = _weighted_means(x[tr], a[tr], wt)
        sw = np.sqrt(wt)[:, None]
        u, sv, vt = np.linalg.svd(sw * (x[tr] - x_mean), full_matrices=False)
        good = sv > _SV_RTOL * sv[0] if sv.size and sv[0] > 0 else np.zeros(len(sv), bool)
        u, sv, vt = u[:, good], sv[good], vt[good]
        xte = x[te]
        if clip_margin is not None:
            lo, hi = x[tr].min(axis=0), x[tr].max(axis=0)
            pad = clip_margin * (hi - lo)
            xte = np.clip(xte, lo - pad, hi + pad)
        q = (xte - x_mean) @ vt.T                                      # [n_te,r]
        r2 = np.zeros(len(te))
        c = np.zeros((len(te), len(sv)))
        g_mat = np.zeros((len(sv), len(sv)))
        for s in range(0, a.shape[1], _CHUNK):
            ac = sw * (a[tr, s:s + _CHUNK].astype(np.float64) - a_mean[s:s + _CHUNK])
            b = u.T @ ac                                               # [r,chunk]
            res = a[te, s:s + _CHUNK].astype(np.float64) - a_mean[s:s + _CHUNK]
            r2 += (res ** 2).sum(axis=1)
            c += res @ b.T
            g_mat += b @ b.T
        g = sv[None, :] / (sv[None, :] ** 2 + len(tr) * lams[:, None])  # [L,r]
        qg = q[None, :, :] * g[:, None, :]                             # [L,n_te,r]
        quad = ((qg @ g_mat) * qg).sum(axis=2)
        sse += (w[te] * (r2[None] - 2 * (qg * c[None]).sum(axis=2) + quad)).sum(axis=1)
    return float(lams[np.argmin(sse)])


def _gcv_lambda(sv: np.ndarray, c: np.ndarray, total: float, n: int) -> float:
    """The grid lambda minimizing GCV (see the module docstring); ``c`` [r] = |(U.T Ac)_i|^2."""
    lams = _GRID * sv[0] ** 2
    h = sv[None, :] ** 2 / (sv[None, :] ** 2 + lams[:, None])      # [L,r]
    rss = np.maximum(total - ((2 * h - h ** 2) * c).sum(axis=1), 0.0)
    dof = n - 1 - h.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        gcv = np.where(dof > 1e-9, n * rss / np.maximum(dof, 1e-300) ** 2, np.inf)
    # All infinite only if n - 1 <= rank (callers cap dims below n - 1): take the largest lambda.
    return float(lams[np.argmin(gcv)]) if np.isfinite(gcv).any() else float(lams[-1])
