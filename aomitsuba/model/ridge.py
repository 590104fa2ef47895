"""Ridge regression of many targets on a few inputs, lambda by generalized cross-validation.

One SVD of the (small) design matrix serves all V right-hand sides and every lambda:
with the weighted, centred inputs ``Xc = U S Vt`` and targets ``Ac``,

    beta(lam) = Vt.T diag(s / (s^2 + lam)) U.T Ac                      [D,V]
    h_i(lam)  = s_i^2 / (s_i^2 + lam),    df(lam) = sum_i h_i
    RSS(lam)  = |Ac|^2 - sum_i (2 h_i - h_i^2) |(U.T Ac)_i|^2          (summed over targets)
    GCV(lam)  = n RSS(lam) / (n - 1 - df(lam))^2                       (the 1: the free intercept)

so a candidate lambda costs O(D V), not a new solve. One lambda is shared by all targets
(vertices): their noise level is alike and a shared lambda keeps the model file free of a
per-vertex number. The intercept is not penalized.
"""

from __future__ import annotations

import numpy as np

# Candidate lambdas, relative to the largest squared singular value (plus lambda = 0).
_GRID = np.concatenate([[0.0], np.logspace(-8, 2, 41)])
_CHUNK = 4096  # vertices per block: bounds the float64 temporaries to ~n x 4096


def ridge_fit(x: np.ndarray, a: np.ndarray, weights: np.ndarray, ridge: str | float = "gcv"):
    """Weighted ridge regression ``a ~ b + x @ beta`` for all columns of ``a`` at once.

    Args:
        x: [n,D] inputs (D may be 0).
        a: [n,V] targets.
        weights: [n] non-negative frame weights (scaled here to mean 1).
        ridge: "gcv" or a fixed lambda >= 0 for the mean weighted squared error,
            ``(1/n) sum_i w_i (a_i - b - x_i beta)^2 + lambda |beta|^2``.

    Returns:
        intercept [V] f64, beta [D,V] f64, lam (the per-frame lambda used, float).
    """
    n, d = x.shape
    w = np.asarray(weights, np.float64)
    w = w * (n / w.sum())
    sw = np.sqrt(w)[:, None]
    x_mean = (w @ x) / n
    xc = sw * (x - x_mean)
    v = a.shape[1]
    a_mean = np.empty(v)
    for s in range(0, v, _CHUNK):
        a_mean[s:s + _CHUNK] = (w @ a[:, s:s + _CHUNK].astype(np.float64)) / n
    if d == 0 or n < 2:
        return a_mean, np.zeros((d, v)), 0.0

    u, sv, vt = np.linalg.svd(xc, full_matrices=False)
    uta = np.empty((len(sv), v))
    total = 0.0
    for s in range(0, v, _CHUNK):
        ac = sw * (a[:, s:s + _CHUNK].astype(np.float64) - a_mean[s:s + _CHUNK])
        uta[:, s:s + _CHUNK] = u.T @ ac
        total += float(np.einsum("ij,ij->", ac, ac))

    if ridge == "gcv":
        lam = _gcv_lambda(sv, (uta ** 2).sum(axis=1), total, n)
    else:
        lam = float(ridge) * n
    beta = vt.T @ ((sv / (sv ** 2 + lam))[:, None] * uta)
    return a_mean - x_mean @ beta, beta, lam / n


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
