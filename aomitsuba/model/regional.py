"""One clustered AO model per body region: region-local clusters and reduced coordinates.

``RegionalAO`` fits an independent :class:`~aomitsuba.model.clustered.ClusteredAO` to each
vertex region (``regions`` [V], e.g. :func:`aomitsuba.character.regions.body_regions`) on that
region's vertices only, with the same parameters. By default ``reduction="rrr"`` and
``feature_scaling="relevance"``, so each region's d pose directions are the ones that
predict *its* AO and its k-means clusters split the poses where *its* AO changes. Why: AO
is far from linear in the pose, and one model for the whole body spends its K clusters and
d shared directions on the regions with the most AO variance; per region the same budget
goes where that region needs it. The cross-validated measurements that chose these
defaults (and where the whole-body model's error sits): ``docs/model_defaults.md``;
``scripts/table1.py`` reports the held-out test set.

Fitted state: ``region_`` [V] int32 (the vertex's region r in 0..R-1: ``regions``
relabelled in sorted order); ``coef_`` [K,V,D+1] f32 and ``static_mask_`` [V] bool, every
vertex's coefficients as its region's model has them; and every other array ``X`` of
ClusteredAO's fitted state stacked over regions as ``region_X`` with a leading [R] axis
(``region_feature_mean_`` [R,P], ``region_centers_`` [R,K,P], ``region_pca_components_``
[R,K,D,P], ...). Region r predicts as ClusteredAO with ``region_X[r]``
(:meth:`RegionalAO.region_model`): its own blending weights over its own clusters and its
own reduced coordinates, on its vertices.

Exportable like ClusteredAO (:mod:`aomitsuba.model.state`: the state schema has R
regions and a ClusteredAO is R = 1): ``.aoz``/``.glb`` store the ``region_X`` arrays [R,...]
as they are and the region index as uint8 (``region`` / ``_AO_REGION``), and load back as a
RegionalAO; the GLSL shader takes each region's blending weights, clusters and reduced
coordinates per frame (R m slots) and each vertex reads its region's m.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .clustered import ClusteredAO
from .data import check_fit_input, check_groups
from .evaluate import check_backend, predict_drjit, predict_numpy
from .state import CLUSTER_ARRAYS, REGIONAL_FILE_STATE

#: ClusteredAO arrays stored per region (as ``region_<name>``, leading [R] axis)
PER_REGION = CLUSTER_ARRAYS
#: RegionalAO's fitted arrays and their dtypes (the model file stores exactly these)
REGIONAL_STATE = REGIONAL_FILE_STATE


class RegionalAO(ClusteredAO):
    """One ClusteredAO per vertex region (see the module docstring).

    Parameters
    ----------
    regions : array-like [V] of int or None, default None
        region label per vertex (any integers; None: one region, which is ClusteredAO with
        the same parameters exactly). A loaded model's is its fitted ``region_`` (files
        store the partition once).
    n_clusters, n_dims, n_blend : int, defaults 5, 5, 3
        K, D and m of every region's model (shared, so the state stacks to [R,...]).
    reduction, feature_scaling : as ClusteredAO, but by default "rrr" and "relevance".
    others : as :class:`~aomitsuba.model.clustered.ClusteredAO`.

    Attributes
    ----------
    region_ : ndarray [V] int32
        the vertex's region r in 0..R-1 (the labels of ``regions`` in sorted order).
    region_X : ndarray [R, ...]
        for every other array X of ClusteredAO's fitted state (``feature_mean_``,
        ``centers_``, ``pca_components_``, ...), the R regions' arrays on a leading axis.
    coef_ : ndarray [K,V,D+1] float32; static_mask_ : ndarray [V] bool
        every vertex's coefficients and flag as its region's model has them.
    n_features_in_ : int
        P (a property of the fitted state).
    """

    def __init__(self, regions=None, n_clusters: int = 5, n_dims: int = 5, n_blend: int = 3,
                 blend_width: float = 0.5, ridge: str | float = "auto", static_tol: float = 1e-3,
                 random_state: int = 0, n_init: int = 4, y_margin: float = 0.1,
                 feature_scaling: str = "relevance", reduction: str = "rrr"):
        self.regions = regions
        super().__init__(n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend,
                         blend_width=blend_width, ridge=ridge, static_tol=static_tol,
                         random_state=random_state, n_init=n_init, y_margin=y_margin,
                         feature_scaling=feature_scaling, reduction=reduction)

    def fit(self, features, ao, sample_weight=None, groups=None) -> "RegionalAO":
        """Fit one ClusteredAO per region on features [F,P] and AO [F,V] (arguments as
        ClusteredAO.fit)."""
        x, a, w = check_fit_input(features, ao, sample_weight)
        check_groups(groups, len(x))
        region = self._check_regions(a.shape[1])
        self._check_params(len(x))
        models = [self._local().fit(x, a[:, region == r], w, groups)
                  for r in range(int(region.max()) + 1)]
        k, _, d1 = models[0].coef_.shape
        self.coef_ = np.zeros((k, a.shape[1], d1), np.float32)
        self.static_mask_ = np.zeros(a.shape[1], bool)
        for r, m in enumerate(models):
            self.coef_[:, region == r] = m.coef_
            self.static_mask_[region == r] = m.static_mask_
        for n in PER_REGION:
            setattr(self, "region_" + n, np.stack([getattr(m, n) for m in models]))
        self.region_ = region
        return self

    def _local(self) -> ClusteredAO:
        return ClusteredAO(**{k: v for k, v in self.get_params().items() if k != "regions"})

    def _check_regions(self, n_vertices: int) -> np.ndarray:
        if self.regions is None:
            return np.zeros(n_vertices, np.int32)
        r = np.asarray(self.regions)
        if r.shape != (n_vertices,) or not np.issubdtype(r.dtype, np.integer):
            raise ParameterError(f"regions must be [V={n_vertices}] integers (one region per "
                                 f"vertex), got {r.shape} {r.dtype}")
        return np.unique(r, return_inverse=True)[1].astype(np.int32).reshape(-1)

    per_region_state = True

    @property
    def n_features_in_(self) -> int:
        return int(np.shape(self.region_feature_mean_)[1])

    @property
    def n_regions(self) -> int:
        """R, the fitted model's vertex regions."""
        return len(self.region_centers_)

    def region_models(self) -> list:
        """Every region's :meth:`region_model`, r = 0..R-1."""
        return [self.region_model(r) for r in range(self.n_regions)]

    def region_model(self, r: int) -> ClusteredAO:
        """Region r as a fitted ClusteredAO over its vertices ``np.flatnonzero(region_ == r)``."""
        m = self._local()
        for n in PER_REGION:
            setattr(m, n, getattr(self, "region_" + n)[r])
        m.coef_ = self.coef_[:, self.region_ == r]
        m.static_mask_ = self.static_mask_[self.region_ == r]
        return m

    def predict(self, features, backend: str = "numpy") -> np.ndarray:
        """AO [F,V] float32 in [0,1] for features [F,P] (backend "numpy" or "drjit")."""
        check_backend(backend)
        run = predict_numpy if backend == "numpy" else predict_drjit
        x = np.asarray(features)
        out = np.empty((len(x), self.coef_.shape[1]), np.float32)
        for r, m in enumerate(self.region_models()):
            out[:, self.region_ == r] = run(m, x)
        return out

