"""Clustered linear AO model (Kirk & Arikan 2006) with moving-least-squares blending.

Fit (``ClusteredAO.fit(features [F,P], ao [F,V])``):

1. Standardize: ``z = (x - feature_mean_) / feature_scale_``, ``feature_mean_`` the
   per-feature mean over the training frames (unweighted: it describes pose space, not the
   loss). ``feature_scaling="none"`` (default): ``feature_scale_ = 1`` (centring only; the
   array stays in the state so files, exports and shaders are unchanged).
   ``feature_scaling="std"``: the per-feature standard deviation (a feature whose std is
   below ``1e-6``, a joint that never moves, gets scale 1). Why centring: the features are
   6D rotation-matrix entries, all in one unit, so their raw spread already says how much a
   joint moves; z-scoring blows a joint that barely moves up to the weight of the knee, and
   k-means and PCA then spend clusters and dims on it (the measurement behind the default:
   ``docs/model_defaults.md``).
   ``feature_scaling="relevance"``: a metric in which distance is change of AO. A ridge
   regression of the centred AO (non-static vertices) on the centred x with all P features
   (lambda as in step 4) gives ``B`` [P,V]; feature i's relevance ``r_i = |B[i,:]|`` (how
   much AO moves per unit of it), and ``feature_scale_[i] = max_j r_j / max(r_i, 1e-3 max_j
   r_j)``, so z weighs each feature by its relevance (the most relevant has scale 1) and
   k-means and PCA spend clusters and dims on what moves AO. Small on its own
   (``docs/model_defaults.md``); it is what lets each region of a
   :class:`~aomitsuba.model.regional.RegionalAO` cluster its own poses.
2. Weighted k-means in z-space (:func:`~aomitsuba.model.blending.pose_clusters`) gives
   ``centers_`` [K,P] and ``cluster_scale_[k] = blend_width * rms_k`` (rms_k: the weighted RMS
   distance of cluster k's frames to its centre). Each training frame then belongs to the
   cluster of smallest ``d_k = |z - centers_[k]| / cluster_scale_[k]`` -- the same rule
   prediction uses, so a cluster's linear model is fitted on exactly the poses it is nearest to.
3. Per cluster, a d-dim linear reduction of its frames' z, ``n_dims_[k] = min(n_dims,
   n_k - 1, rank)`` (rank: singular values above ``1e-6`` of the largest):
   ``pca_mean_[k]`` (the frames' mean z), ``pca_components_[k]`` [D,P] (orthonormal rows,
   zero rows past ``n_dims_[k]``); ``y_k = pca_components_[k] @ (z - pca_mean_[k])``.
   ``reduction="pca"`` (default, the paper's): PCA (scikit-learn, unweighted), the d
   directions of largest pose variance. ``reduction="rrr"``: reduced-rank regression, the d
   pose directions that best *predict AO*: ridge regression of the centred AO [n,V] (the
   non-static vertices) on the centred z [n,P] with all P features (``ridge_fit``, lambda
   chosen as in step 4: group CV over sequences when given, else GCV), fitted values
   ``Yhat = Zc B``; ``V_d`` [V,d] the top-d right singular vectors of ``Yhat`` (the best
   rank-d approximation of the fitted AO), ``W = Pi B V_d`` [P,d] with ``Pi`` the projection
   onto the row space of ``Zc`` (its singular directions above ``RANK_RTOL``; so ``Zc W =
   Yhat V_d``, and a small lambda's huge, meaningless B along directions the poses barely
   span cannot pull W there), and the components are an orthonormal basis of W's column
   space (QR). Step 4 then refits the
   per-vertex model on these y, so the state and its use are exactly as with PCA. Its extra
   cost (a ridge fit with all P features) and gain: ``docs/model_defaults.md``, and
   ``scripts/table1.py`` reports both over the whole grid.
4. Per cluster, one ridge regression of all V vertices' AO on ``[1, y_k]``
   (:func:`aomitsuba.model.ridge.ridge_fit`: one SVD, V right-hand sides, one lambda per
   cluster shared by its vertices); ``coef_[k,v] = (bias, slopes)`` [K,V,D+1], ``ridge_``
   [K] the per-frame lambdas. ``ridge="auto"`` (default) is ``"group-cv"`` when ``fit`` is
   given ``groups`` (sequence ids) and ``"gcv"`` otherwise. Group CV leaves out whole
   sequences: neighbouring frames are near-duplicates, so GCV (leave-one-frame-out) is
   optimistic and picks lambda ~ 0. The folds clamp held-out coordinates as prediction
   does (step 5), so they score the model as used. A cluster whose frames come from fewer than 2 groups
   cannot be cross-validated by group; it takes the median lambda of the clusters that
   could (their y share the standardized units), or GCV's if none could.
5. Per cluster, the training range of its reduced coordinates, widened on each side by
   ``y_margin`` times its width: ``y_lo_``, ``y_hi_`` [K,D] (0 past ``n_dims_[k]``).
   Prediction clamps ``y_k`` to it: a held-out pose outside the range a cluster was
   fitted on would otherwise make its linear model extrapolate without bound (and a
   blended neighbour cluster sees the pose far from its own frames).
6. Vertices whose weighted AO standard deviation over the training frames is below
   ``static_tol`` are static (``static_mask_``): bias = their weighted mean AO in every
   cluster, slopes 0; a renderer stores one number for them.

Prediction: the m = min(``n_blend``, K) nearest clusters' models, MLS-blended (the formula,
stated once: :mod:`aomitsuba.model.blending`).

The defaults of ``y_margin``, ``blend_width``, ``n_blend`` and ``static_tol`` were chosen by
held-out error on a real bake (``scripts/model_holdout.py``; the figures:
``docs/model_defaults.md``). Blending is for continuity, not accuracy.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.decomposition import PCA

from ..errors import AomitsubaError, ParameterError

# blend_weights stays importable from here: exported .glb files name it
# aomitsuba.model.clustered.blend_weights (export.gltf._FORMULA)
from .blending import blend_weights, cluster_distances, pose_clusters  # noqa: F401
from .data import check_fit_input, check_groups, weighted_mean_std
from .evaluate import predict
from .ridge import n_groups, ridge_fit
from .state import ClusteredState

FEATURE_STD_TOL = 1e-6   # below: a constant feature, scale 1
RANK_RTOL = 1e-6         # PCA components with smaller relative singular value are dropped
RIDGE_MODES = ("auto", "group-cv", "gcv")
FEATURE_SCALINGS = ("none", "std", "relevance")
RELEVANCE_FLOOR = 1e-3  # relevance below this fraction of the largest: that scale (no infinity)
REDUCTIONS = ("pca", "rrr")


class ClusteredAO(ClusteredState, BaseEstimator):
    """k-means pose clusters, per-cluster PCA and per-vertex linear AO, MLS-blended.

    Parameters
    ----------
    n_clusters : int, default 5
        K, number of pose clusters (<= training frames).
    n_dims : int or None, default 5
        D, reduced dims per cluster (>= 0; None: all P; capped per cluster by its size - 1
        and rank).
    n_blend : int, default 3
        m, clusters blended per pose (1 = nearest cluster only).
    blend_width : float, default 0.5
        width of the blending band in cluster radii (module docstring).
    ridge : {"auto", "group-cv", "gcv"} or float >= 0, default "auto"
        "auto": group CV when ``fit`` gets ``groups``, else GCV; a number fixes lambda
        (:mod:`aomitsuba.model.ridge`).
    static_tol : float, default 1e-3
        vertices whose AO std over the training frames is below this are constant.
    random_state : int, default 0
        seed of k-means.
    n_init : int, default 4
        k-means restarts.
    y_margin : float >= 0 or None, default 0.1
        each cluster's reduced coordinates are clamped to their training range widened by
        this fraction of its width on each side (None: no clamp).
    feature_scaling : {"none", "std", "relevance"}, default "none"
        centre the features only, z-score them, or weigh them by how much they move AO
        (module docstring, step 1).
    reduction : {"pca", "rrr"}, default "pca"
        per-cluster reduction to D dims: PCA (the paper's) or reduced-rank regression
        (module docstring, step 3).

    Attributes
    ----------
    feature_mean_, feature_scale_ : ndarray [P] float32
        the feature standardization.
    centers_ : ndarray [K,P] float32
        cluster centres in standardized feature space.
    cluster_scale_ : ndarray [K] float32
        each cluster's metric scale (``blend_width`` cluster radii).
    pca_mean_ : ndarray [K,P] float32; pca_components_ : ndarray [K,D,P] float32
        each cluster's reduction (rows past ``n_dims_[k]`` are zero).
    n_dims_ : ndarray [K] int32
        the reduced dims each cluster uses (<= D).
    coef_ : ndarray [K,V,D+1] float32
        per cluster and vertex: constant, then one coefficient per reduced dim.
    static_mask_ : ndarray [V] bool
        pose-independent vertices (their AO is ``coef_[0, v, 0]``).
    y_lo_, y_hi_ : ndarray [K,D] float32
        clamp range of each cluster's reduced coordinates.
    ridge_ : ndarray [K] float64
        the chosen lambdas (diagnostic).
    n_features_in_ : int
        P (a property of the fitted state).

    The file layout of this state is :mod:`aomitsuba.model.io`'s; the blend is
    :func:`~aomitsuba.model.blending.blend_weights` (the one statement of the formula).
    """

    def __init__(self, n_clusters: int = 5, n_dims: int = 5, n_blend: int = 3,
                 blend_width: float = 0.5, ridge: str | float = "auto", static_tol: float = 1e-3,
                 random_state: int = 0, n_init: int = 4, y_margin: float = 0.1,
                 feature_scaling: str = "none", reduction: str = "pca"):
        self.n_clusters = n_clusters
        self.n_dims = n_dims
        self.n_blend = n_blend
        self.blend_width = blend_width
        self.ridge = ridge
        self.static_tol = static_tol
        self.random_state = random_state
        self.n_init = n_init
        self.y_margin = y_margin
        self.feature_scaling = feature_scaling
        self.reduction = reduction

    @property
    def n_regions(self) -> int:
        """R, the fitted model's vertex regions (1: one model for every vertex)."""
        return 1

    def region_models(self) -> list:
        """The model of each region r, a ClusteredAO over its vertices: here ``[self]``."""
        return [self]

    # -- fitting -----------------------------------------------------------------------------

    def fit(self, features, ao, sample_weight=None, groups=None) -> "ClusteredAO":
        """Fit on features [F,P] and AO [F,V].

        Args:
            features: [F,P] pose features; ao: [F,V] AO.
            sample_weight: optional [F] >= 0 frame weights.
            groups: optional [F] sequence ids (scikit-learn's ``groups``): with them the
                ridge lambdas are cross-validated over whole sequences (``ridge="auto"``).
        """
        x, a, w = check_fit_input(features, ao, sample_weight)
        g = check_groups(groups, len(x))
        self._check_params(len(x))
        mode = self.ridge
        if mode == "auto":
            mode = "gcv" if g is None else "group-cv"
        if mode == "group-cv" and g is None:
            raise AomitsubaError("ridge='group-cv' needs fit(..., groups=sequence ids)")
        self._fit_standardizer(x, a, w, mode, g)
        z = (x - self.feature_mean_) / self.feature_scale_
        labels = self._fit_clusters(z, w)
        self._fit_local_models(z, a, w, labels, mode, g)
        return self

    def _check_params(self, n_frames: int) -> None:
        k, d = self.n_clusters, self.n_dims
        if not isinstance(k, (int, np.integer)) or k < 1:
            raise ParameterError(f"n_clusters must be a positive integer, got {k!r}")
        if k > n_frames:
            raise ParameterError(f"n_clusters={k} exceeds the {n_frames} training frames")
        if d is not None and (not isinstance(d, (int, np.integer)) or d < 0):
            raise ParameterError(f"n_dims must be an integer >= 0, got {d!r}")
        if not isinstance(self.n_blend, (int, np.integer)) or self.n_blend < 1:
            raise ParameterError(f"n_blend must be a positive integer, got {self.n_blend!r}")
        if not self.blend_width > 0:
            raise ParameterError(f"blend_width must be > 0, got {self.blend_width!r}")
        if self.ridge not in RIDGE_MODES and not (isinstance(self.ridge, (int, float))
                                                  and not isinstance(self.ridge, bool) and self.ridge >= 0):
            raise ParameterError(f"ridge must be one of {', '.join(RIDGE_MODES)} or a number >= 0, "
                                 f"got {self.ridge!r}")
        if self.y_margin is not None and not (isinstance(self.y_margin, (int, float))
                                              and np.isfinite(self.y_margin) and self.y_margin >= 0):
            raise ParameterError(f"y_margin must be a finite number >= 0 or None, got {self.y_margin!r}")
        if self.feature_scaling not in FEATURE_SCALINGS:
            raise ParameterError(f"feature_scaling must be one of {', '.join(FEATURE_SCALINGS)}, "
                                 f"got {self.feature_scaling!r}")
        if self.reduction not in REDUCTIONS:
            raise ParameterError(f"reduction must be one of {', '.join(REDUCTIONS)}, got {self.reduction!r}")
        if not self.n_init >= 1:
            raise ParameterError(f"n_init must be >= 1, got {self.n_init!r}")

    def _fit_standardizer(self, x: np.ndarray, a: np.ndarray, w: np.ndarray, mode, groups) -> None:
        mean, std = x.mean(axis=0), x.std(axis=0)
        self.feature_mean_ = mean.astype(np.float32)
        if self.feature_scaling == "relevance":
            self.feature_scale_ = _relevance_scale(x, a, w, self.static_tol, mode, groups)
            return
        if self.feature_scaling == "none":
            std = np.ones_like(std)
        self.feature_scale_ = np.where(std < FEATURE_STD_TOL, 1.0, std).astype(np.float32)

    def _fit_clusters(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Set centers_ and cluster_scale_; return each frame's cluster (smallest d_k) [F]."""
        self.centers_, self.cluster_scale_ = pose_clusters(z, w, self.n_clusters, self.blend_width,
                                                           self.n_init, self.random_state)
        return cluster_distances(self, z).argmin(axis=1)

    def _fit_local_models(self, z: np.ndarray, a: np.ndarray, w: np.ndarray, labels: np.ndarray,
                          mode: str | float, groups: np.ndarray | None):
        k, p, v = self.n_clusters, z.shape[1], a.shape[1]
        d = p if self.n_dims is None else int(self.n_dims)
        mean, std = weighted_mean_std(a, w)
        static = std < self.static_tol
        dyn = np.flatnonzero(~static)

        self.pca_mean_ = np.zeros((k, p), np.float32)
        self.pca_components_ = np.zeros((k, d, p), np.float32)
        self.n_dims_ = np.zeros(k, np.int32)
        self.coef_ = np.zeros((k, v, d + 1), np.float32)
        self.coef_[:, static, 0] = mean[static]
        self.ridge_ = np.zeros(k, np.float64)
        self.y_lo_ = np.zeros((k, d), np.float32)
        self.y_hi_ = np.zeros((k, d), np.float32)
        pending = []   # group-cv clusters with < 2 groups: (j, rows, y), fitted at the end
        for j in range(k):
            rows = np.flatnonzero((labels == j) & (w > 0))
            if len(rows) == 0:  # no (weighted) frame nearest to it: predict the overall mean
                self.pca_mean_[j] = self.centers_[j]
                self.coef_[j, dyn, 0] = mean[dyn]
                continue
            zj = z[rows]
            self.pca_mean_[j] = zj.mean(axis=0)
            dj = min(d, len(rows) - 1, p)
            gj = None if groups is None else groups[rows]
            if dj > 0 and self.reduction == "rrr":
                comps = _rrr_components(zj, a[np.ix_(rows, dyn)], w[rows], dj, mode, gj)
                dj = len(comps)
                self.pca_components_[j, :dj] = comps
            elif dj > 0:
                pca = PCA(n_components=dj, svd_solver="full").fit(zj)
                sv = pca.singular_values_
                dj = int((sv > RANK_RTOL * sv[0]).sum()) if sv[0] > 0 else 0
                self.pca_components_[j, :dj] = pca.components_[:dj]
                self.pca_mean_[j] = pca.mean_
            self.n_dims_[j] = dj
            # y from the stored float32 state, so that training sees what prediction computes
            y = (zj - self.pca_mean_[j]) @ self.pca_components_[j, :dj].T.astype(np.float64)
            if dj > 0 and self.y_margin is None:
                self.y_lo_[j, :dj], self.y_hi_[j, :dj] = -np.inf, np.inf
            elif dj > 0:
                lo, hi = y.min(axis=0), y.max(axis=0)
                pad = self.y_margin * (hi - lo)
                # one float32 step outward: rounding must not clip the training frames
                self.y_lo_[j, :dj] = np.nextafter((lo - pad).astype(np.float32), np.float32(-np.inf))
                self.y_hi_[j, :dj] = np.nextafter((hi + pad).astype(np.float32), np.float32(np.inf))
            if mode == "group-cv" and dj > 0 and n_groups(gj, w[rows]) < 2:
                pending.append((j, rows, y))
                continue
            self._fit_cluster(j, y, a[np.ix_(rows, dyn)], w[rows], dyn, mode, gj)
        cv = [self.ridge_[j] for j in range(k) if j not in {p[0] for p in pending}
              and self.n_dims_[j] > 0]
        for j, rows, y in pending:
            lam = float(np.median(cv)) if cv else "gcv"
            self._fit_cluster(j, y, a[np.ix_(rows, dyn)], w[rows], dyn, lam, None)
        self.static_mask_ = static

    def _fit_cluster(self, j, y, a, w, dyn, mode, groups) -> None:
        bias, beta, lam = ridge_fit(y, a, w, mode, groups, clip_margin=self.y_margin)
        self.coef_[j, dyn, 0] = bias
        self.coef_[j, dyn, 1:y.shape[1] + 1] = beta.T
        self.ridge_[j] = lam

    # -- prediction --------------------------------------------------------------------------

    @property
    def n_features_in_(self) -> int:
        """P: the pose features the fitted model takes."""
        return int(np.shape(self.feature_mean_)[0])

    #: what :meth:`predict` takes: pose features [F,P] (ProxyAO: "skin", skinning matrices)
    input_kind = "pose"

    def summary(self) -> str:
        """One line: the fitted shape (clusters K, reduced dims D)."""
        return f"K={self.coef_.shape[0]} D={self.coef_.shape[2] - 1}"

    def predict(self, features, backend: str = "numpy") -> np.ndarray:
        """AO [F,V] float32 in [0,1] for features [F,P] (backend "numpy" or "drjit")."""
        return predict(self, features, backend=backend)


def _relevance_scale(x, a, w, static_tol, mode, groups) -> np.ndarray:
    """feature_scale_ [P] f32 of ``feature_scaling="relevance"`` (module docstring, step 1)."""
    dyn = np.flatnonzero(weighted_mean_std(a, w)[1] >= static_tol)
    if mode == "group-cv" and n_groups(groups, w) < 2:
        mode = "gcv"
    if len(dyn) == 0:
        return np.ones(x.shape[1], np.float32)
    _, beta, _ = ridge_fit(x, a[:, dyn], w, mode, groups)            # B [P,V]
    rel = np.sqrt((beta ** 2).sum(axis=1))
    top = rel.max()
    if not top > 0:
        return np.ones(x.shape[1], np.float32)
    return (top / np.maximum(rel, RELEVANCE_FLOOR * top)).astype(np.float32)


def _rrr_components(z: np.ndarray, a: np.ndarray, w: np.ndarray, d: int, mode: str | float,
                    groups: np.ndarray | None) -> np.ndarray:
    """Reduced-rank regression directions (module docstring, step 3).

    Args:
        z: [n,P] standardized poses of one cluster; a: [n,V] their AO; w: [n] weights.
        d: wanted dims (<= n - 1); mode: the ridge mode of the fit; groups: [n] or None.

    Returns:
        [d',P] orthonormal rows (d' <= d: rank-deficient fits give fewer).
    """
    if mode == "group-cv" and (groups is None or n_groups(groups, w) < 2):
        mode = "gcv"    # cannot cross-validate by sequence: GCV for this cluster's B
    if a.shape[1] == 0:
        return np.zeros((0, z.shape[1]))
    _, beta, _ = ridge_fit(z, a, w, mode, groups)                    # B [P,V]
    wn = w * (len(w) / w.sum())
    zc = np.sqrt(wn)[:, None] * (z - (wn @ z) / len(w))
    _, s, vt = np.linalg.svd(zc, full_matrices=False)
    keep = s > RANK_RTOL * s[0] if s.size and s[0] > 0 else np.zeros(len(s), bool)
    m = (s[keep, None] * vt[keep]) @ beta                            # Yhat = U m: same V_d
    if m.size == 0:
        return np.zeros((0, z.shape[1]))
    _, sm, vmt = np.linalg.svd(m, full_matrices=False)
    r = min(d, int((sm > RANK_RTOL * sm[0]).sum()) if sm[0] > 0 else 0)
    if r == 0:
        return np.zeros((0, z.shape[1]))
    # W = B V_d [P,r], with B restricted to the row space of the kept z directions: with a
    # small lambda, B's parts along (near-)null directions of z are huge and carry no fitted
    # AO, and would otherwise dominate W's span (components along which z barely varies)
    w_dir = vt[keep].T @ (vt[keep] @ (beta @ vmt[:r].T))
    q, _ = np.linalg.qr(w_dir)
    return q.T
