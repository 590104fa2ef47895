"""Baselines on the ClusteredAO API and fitted state (so evaluation, files and export are shared).

- :class:`StaticAO`: per-vertex weighted mean AO over the training poses (one cluster, 0 dims).
- :class:`GlobalLinearAO`: Kontkanen & Aila 2006, one linear function of the full standardized
  pose features per vertex (one cluster, all dims, features centred as ``feature_scaling`` says; ridge by group CV when ``fit`` gets
  ``groups``, else GCV). Its PCA basis is a rotation of the feature space (rank-capped),
  which leaves ridge regression unchanged; like every model here it clamps the pose's
  coordinates to the training range widened by ``y_margin``.
- :class:`NearestClusterAO`: the clustered model's clusters, PCA and fits, no blending
  (``n_blend = 1``): it jumps where the nearest cluster changes.
"""

from __future__ import annotations

from ..errors import ParameterError
from .clustered import ClusteredAO


class StaticAO(ClusteredAO):
    """AO [V] independent of pose: the weighted mean over the training frames."""

    n_clusters, n_dims, n_blend, blend_width, ridge, random_state, n_init = 1, 0, 1, 1.0, "gcv", 0, 1
    y_margin = 0.0   # no coordinates to clamp
    feature_scaling, reduction = "none", "pca"   # no pose dependence: neither matters

    def __init__(self, static_tol: float = 1e-3):
        self.static_tol = static_tol


class GlobalLinearAO(ClusteredAO):
    """One linear function of all standardized pose features per vertex (ridge: see above)."""

    n_clusters, n_blend, blend_width, random_state, n_init = 1, 1, 1.0, 0, 1
    reduction = "pca"   # all dims: a rotation of feature space, which ridge ignores

    def __init__(self, ridge: str | float = "auto", static_tol: float = 1e-3, y_margin: float = 0.1,
                 n_dims: int | None = None, feature_scaling: str = "none"):
        self.feature_scaling = feature_scaling
        self.ridge = ridge
        self.static_tol = static_tol
        self.y_margin = y_margin
        self.n_dims = n_dims


class NearestClusterAO(ClusteredAO):
    """The clustered model without blending: each pose uses its nearest cluster's model."""

    blend_width = 1.0

    def __init__(self, n_clusters: int = 5, n_dims: int = 5, ridge: str | float = "auto",
                 static_tol: float = 1e-3, random_state: int = 0, n_init: int = 4, n_blend: int = 1,
                 y_margin: float = 0.1, feature_scaling: str = "none", reduction: str = "pca"):
        # n_blend is a parameter only so that files (and exports) record it; it must be 1.
        self.n_blend = n_blend
        self.n_clusters = n_clusters
        self.n_dims = n_dims
        self.ridge = ridge
        self.static_tol = static_tol
        self.random_state = random_state
        self.n_init = n_init
        self.y_margin = y_margin
        self.feature_scaling = feature_scaling
        self.reduction = reduction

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
