"""One factory from a method name (``aomitsuba fit --method``, the experiments' tables) to an
unfitted estimator: :func:`make_estimator`."""

from __future__ import annotations

from ..errors import AomitsubaError
from .baselines import GlobalLinearAO, NearestClusterAO, StaticAO
from .clustered import ClusteredAO
from .proxy import ProxyAO
from .regional import RegionalAO

#: the method names, in the order the CLI lists them
METHODS = ("clustered", "global-linear", "static", "nearest-cluster", "regional", "proxy")


def make_estimator(method: str, clusters: int = 5, dims: int = 5, *, blend: int = 3, seed: int = 0,
                   reduction: str = "pca", regions=None, rig=None, **params):
    """An unfitted estimator of ``method`` (one of :data:`METHODS`).

    - ``clustered``: ``ClusteredAO(n_clusters=clusters, n_dims=dims, n_blend=blend,
      random_state=seed, reduction=reduction)``;
    - ``nearest-cluster``: ``NearestClusterAO`` alike, without ``blend`` (it blends nothing);
    - ``regional``: ``RegionalAO(regions, n_clusters=clusters, n_dims=dims, n_blend=blend,
      random_state=seed)`` with its own defaults otherwise (RRR, relevance-weighted features:
      ``reduction`` is not passed); ``regions`` [V] (the body region of each vertex) required;
    - ``global-linear``, ``static``: the baselines (``clusters``, ``dims``, ``blend``, ``seed``,
      ``reduction`` do not apply);
    - ``proxy``: ``ProxyAO(rig)`` (absolute-error fit by default); ``rig`` (a :class:`~aomitsuba.model.spheres.ProxyRig`) required.

    ``params``: further hyper-parameters passed to the estimator as they are (e.g. ``ridge``,
    ``y_margin``). An unknown method, or a missing ``regions``/``rig``, is an
    :class:`~aomitsuba.errors.AomitsubaError`."""
    if method == "clustered":
        return ClusteredAO(n_clusters=clusters, n_dims=dims, n_blend=blend, random_state=seed,
                           reduction=reduction, **params)
    if method == "nearest-cluster":
        return NearestClusterAO(n_clusters=clusters, n_dims=dims, random_state=seed, reduction=reduction,
                                **params)
    if method == "regional":
        if regions is None:
            raise AomitsubaError("the regional method needs the body region of each vertex")
        return RegionalAO(regions, n_clusters=clusters, n_dims=dims, n_blend=blend, random_state=seed,
                          **params)
    if method == "global-linear":
        return GlobalLinearAO(**params)
    if method == "static":
        return StaticAO(**params)
    if method == "proxy":
        if rig is None:
            raise AomitsubaError("the proxy method needs a proxy rig (ProxyRig.of(character))")
        return ProxyAO(rig, **params)
    raise AomitsubaError(f"unknown --method {method!r} (one of {', '.join(METHODS)})")
