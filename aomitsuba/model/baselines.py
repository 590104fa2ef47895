"""Baselines on the ClusteredAO API and fitted state (so evaluation, files and export are shared).

- :class:`StaticAO`: per-vertex weighted mean AO over the training poses (one cluster, 0 dims).
- :class:`GlobalLinearAO`: Kontkanen & Aila 2006, one linear function of the full standardized
  pose features per vertex (one cluster, all dims, features centred as ``feature_scaling`` says; ridge by group CV when ``fit`` gets
  ``groups``, else GCV). Its PCA basis is a rotation of the feature space (rank-capped),
  which leaves ridge regression unchanged; like every model here it clamps the pose's
  coordinates to the training range widened by ``y_margin``.
- :class:`NearestClusterAO`: the clustered model's clusters, PCA and fits, no blending
  (``n_blend = 1``): it jumps where the nearest cluster changes.

Each takes every :class:`~aomitsuba.model.clustered.ClusteredAO` parameter in ``__init__``
(so ``get_params``, ``set_params``, ``sklearn.base.clone`` and model files see them all); the
values that make it the baseline it is are the defaults, and ``fit`` refuses others (a
:class:`~aomitsuba.errors.ParameterError`): ``StaticAO``'s ``n_clusters = 1``, ``n_dims = 0``;
``GlobalLinearAO``'s ``n_clusters = 1``; ``NearestClusterAO``'s ``n_blend = 1``. Its
remaining keyword-only parameters do not change what it predicts (one cluster: no blending,
no k-means, ...) and are kept at the defaults shown.

Attributes: as :class:`~aomitsuba.model.clustered.ClusteredAO` (K = 1 for ``StaticAO`` and
``GlobalLinearAO``; ``StaticAO`` has D = 0, so ``coef_`` [1,V,1] holds the mean AO).
"""

from __future__ import annotations

from ..errors import ParameterError
from .clustered import ClusteredAO


class StaticAO(ClusteredAO):
    """AO [V] independent of pose: the weighted mean over the training frames.

    Parameters
    ----------
    static_tol : float, default 1e-3
        as ClusteredAO (the flag ``static_mask_``; every vertex is constant anyway).
    n_clusters : int, default 1; n_dims : int, default 0
        fixed: one cluster, no reduced dims (``fit`` refuses other values).
    n_blend, blend_width, ridge, random_state, n_init, y_margin, feature_scaling, reduction
        as ClusteredAO, defaults 1, 1.0, "gcv", 0, 1, 0.0, "none", "pca"; with one cluster and
        no dims they do not change the prediction.

    Attributes
    ----------
    coef_ : ndarray [1,V,1] float32
        the weighted mean AO of each vertex; the other arrays as ClusteredAO with K = 1, D = 0.
    """

    def __init__(self, static_tol: float = 1e-3, *, n_clusters: int = 1, n_dims: int = 0, n_blend: int = 1,
                 blend_width: float = 1.0, ridge: str | float = "gcv", random_state: int = 0, n_init: int = 1,
                 y_margin: float = 0.0, feature_scaling: str = "none", reduction: str = "pca"):
        super().__init__(n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend, blend_width=blend_width,
                         ridge=ridge, static_tol=static_tol, random_state=random_state, n_init=n_init,
                         y_margin=y_margin, feature_scaling=feature_scaling, reduction=reduction)

    def _check_params(self, n_frames: int) -> None:
        if (self.n_clusters, self.n_dims) != (1, 0):
            raise ParameterError(f"StaticAO is one cluster with no dims: n_clusters must be 1 and n_dims 0, "
                                 f"got {self.n_clusters!r} and {self.n_dims!r}")
        super()._check_params(n_frames)


class GlobalLinearAO(ClusteredAO):
    """One linear function of all standardized pose features per vertex (ridge: see above).

    Parameters
    ----------
    ridge, static_tol, y_margin, feature_scaling : as ClusteredAO.
    n_dims : int or None, default None
        D, the reduced dims (None: all P features; a rotation of feature space, which ridge
        regression ignores).
    n_clusters : int, default 1
        fixed: one cluster (``fit`` refuses other values).
    n_blend, blend_width, random_state, n_init, reduction
        as ClusteredAO, defaults 1, 1.0, 0, 1, "pca"; with one cluster they do not change the
        prediction.

    Attributes
    ----------
    coef_ : ndarray [1,V,D+1] float32
        each vertex's constant and slopes; the other arrays as ClusteredAO with K = 1.
    """

    def __init__(self, ridge: str | float = "auto", static_tol: float = 1e-3, y_margin: float = 0.1,
                 n_dims: int | None = None, feature_scaling: str = "none", *, n_clusters: int = 1,
                 n_blend: int = 1, blend_width: float = 1.0, random_state: int = 0, n_init: int = 1,
                 reduction: str = "pca"):
        super().__init__(n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend, blend_width=blend_width,
                         ridge=ridge, static_tol=static_tol, random_state=random_state, n_init=n_init,
                         y_margin=y_margin, feature_scaling=feature_scaling, reduction=reduction)

    def _check_params(self, n_frames: int) -> None:
        if self.n_clusters != 1:
            raise ParameterError(f"GlobalLinearAO is one cluster: n_clusters must be 1, got {self.n_clusters!r}")
        super()._check_params(n_frames)


class NearestClusterAO(ClusteredAO):
    """The clustered model without blending: each pose uses its nearest cluster's model.

    Parameters
    ----------
    n_blend : int, default 1
        fixed: one cluster per pose (``fit`` refuses other values; a parameter so that
        files and exports record it).
    blend_width : float, default 1.0
        as ClusteredAO; it scales ``cluster_scale_`` only, which leaves the nearest cluster
        unchanged.
    others : as ClusteredAO (same defaults).

    Attributes
    ----------
    As ClusteredAO.
    """

    def __init__(self, n_clusters: int = 5, n_dims: int = 5, ridge: str | float = "auto",
                 static_tol: float = 1e-3, random_state: int = 0, n_init: int = 4, n_blend: int = 1,
                 y_margin: float = 0.1, feature_scaling: str = "none", reduction: str = "pca",
                 blend_width: float = 1.0):
        super().__init__(n_clusters=n_clusters, n_dims=n_dims, n_blend=n_blend, blend_width=blend_width,
                         ridge=ridge, static_tol=static_tol, random_state=random_state, n_init=n_init,
                         y_margin=y_margin, feature_scaling=feature_scaling, reduction=reduction)

    @classmethod
    def of(cls, model: ClusteredAO) -> "NearestClusterAO":
        """The fitted ``model``'s clusters, PCA and fits without blending (no refit): its
        parameters but ``n_blend``, and a copy of its fitted state."""
        names = cls._get_param_names()
        out = cls(**{k: v for k, v in model.get_params().items() if k in names and k != "n_blend"})
        out.__dict__.update({k: v for k, v in vars(model).items() if k.endswith("_")})
        return out

    def _check_params(self, n_frames: int) -> None:
        if self.n_blend != 1:
            raise ParameterError(f"NearestClusterAO blends nothing: n_blend must be 1, got {self.n_blend!r}")
        super()._check_params(n_frames)


def without_blending(model: ClusteredAO) -> ClusteredAO:
    """A fitted clustered-family ``model``'s clusters and fits, each pose (each region's pose,
    for a RegionalAO) using its nearest cluster only (no refit): :meth:`NearestClusterAO.of`
    for a one-region model; for a RegionalAO, a RegionalAO with its parameters but
    ``n_blend=1`` and a copy of its fitted state."""
    if not model.per_region_state:
        return NearestClusterAO.of(model)
    out = type(model)(**{**model.get_params(), "n_blend": 1})
    out.__dict__.update({k: v for k, v in vars(model).items() if k.endswith("_")})
    return out


def clustered_like(model) -> ClusteredAO:
    """An unfitted ClusteredAO with ``model``'s parameters where ``model`` is a plain
    ClusteredAO, else with the defaults (a template for sweeps around a model of any family)."""
    if type(model) is ClusteredAO:
        return ClusteredAO(**model.get_params())
    return ClusteredAO()
