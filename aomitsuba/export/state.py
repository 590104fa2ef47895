"""The fitted state of a ``ClusteredAO`` as plain arrays (see ARCHITECTURE.md, "Fitted state").

Export formats store exactly these arrays plus the estimator's parameters, and rebuild a
``ClusteredAO`` from them, so a loaded file predicts through the model's own code.
"""

from __future__ import annotations

import copy

import numpy as np

from ..errors import AomitsubaError

#: name -> (dtype, shape in terms of K clusters, V vertices, D dims, P features)
FITTED = {
    "feature_mean_": ("float32", ("P",)),
    "feature_scale_": ("float32", ("P",)),
    "centers_": ("float32", ("K", "P")),
    "cluster_scale_": ("float32", ("K",)),
    "pca_mean_": ("float32", ("K", "P")),
    "pca_components_": ("float32", ("K", "D", "P")),
    "n_dims_": ("int32", ("K",)),
    "coef_": ("float32", ("K", "V", "D+1")),
    "static_mask_": ("bool", ("V",)),
}
#: arrays that describe clusters (kept float32 in every format: they are small and quantizing
#: them would move the reduced coordinates y, which the error bounds take as exact)
CLUSTER_ARRAYS = tuple(n for n in FITTED if n not in ("coef_", "static_mask_"))


def dims(model) -> dict[str, int]:
    """The sizes K, V, D, P of a fitted model."""
    K, V, D1 = np.shape(model.coef_)
    return {"K": K, "V": V, "D": D1 - 1, "D+1": D1, "P": np.shape(model.centers_)[1]}


def model_state(model) -> dict[str, np.ndarray]:
    """The fitted arrays, in their contract dtypes."""
    missing = [n for n in FITTED if not hasattr(model, n)]
    if missing:
        raise AomitsubaError(f"model is not a fitted ClusteredAO (missing {', '.join(missing)})")
    return {n: np.ascontiguousarray(getattr(model, n), dtype=FITTED[n][0]) for n in FITTED}


def model_params(model) -> dict:
    """The estimator's constructor parameters (JSON-able)."""
    params = model.get_params() if hasattr(model, "get_params") else dict(vars(model).get("params", {}))
    return {k: v for k, v in params.items() if isinstance(v, (str, int, float, bool, type(None)))}


def check_state(state: dict[str, np.ndarray], where) -> dict[str, int]:
    """Validate the arrays' dtypes and mutually consistent shapes; returns K, V, D, P."""
    for n, (dtype, _) in FITTED.items():
        if n not in state:
            raise AomitsubaError(f"{where}: missing array {n}")
        if state[n].dtype != np.dtype(dtype):
            raise AomitsubaError(f"{where}: array {n} has dtype {state[n].dtype}, expected {dtype}")
    if state["coef_"].ndim != 3 or state["centers_"].ndim != 2:
        raise AomitsubaError(f"{where}: coef_ must be [K,V,D+1] and centers_ [K,P]")
    K, V, D1 = state["coef_"].shape
    size = {"K": K, "V": V, "D": D1 - 1, "D+1": D1, "P": state["centers_"].shape[1]}
    for n, (_, shape) in FITTED.items():
        want = tuple(size[s] for s in shape)
        if state[n].shape != want:
            raise AomitsubaError(f"{where}: array {n} has shape {state[n].shape}, expected {want}")
    for n in ("feature_mean_", "feature_scale_", "centers_", "cluster_scale_", "pca_mean_",
              "pca_components_", "coef_"):
        if not np.all(np.isfinite(state[n])):
            raise AomitsubaError(f"{where}: array {n} holds non-finite values")
    if np.any(state["n_dims_"] < 0) or np.any(state["n_dims_"] > size["D"]):
        raise AomitsubaError(f"{where}: n_dims_ out of range 0..{size['D']}")
    return size


def model_class():
    """The estimator class files are loaded into (imported late: the model stage owns it)."""
    from ..model import ClusteredAO
    return ClusteredAO


def blend_weights(model, features):
    """The model's per-frame blending: ``(idx [F,m], w [F,m], y [F,m,D])``."""
    from ..model import blend_weights as bw
    return bw(model, features)


def build_model(params: dict, state: dict[str, np.ndarray]):
    """A fitted ``ClusteredAO`` with ``params`` and the arrays of ``state``."""
    cls = model_class()
    model = cls(**{k: v for k, v in params.items() if k in cls().get_params()})
    for n, a in state.items():
        setattr(model, n, a)
    return model


def with_state(model, **arrays):
    """A shallow copy of ``model`` with some fitted arrays (and matching size params) replaced."""
    out = copy.copy(model)
    for n, a in arrays.items():
        setattr(out, n, a)
    K, _, D1 = np.shape(out.coef_)
    for name, value in (("n_clusters", K), ("n_dims", D1 - 1)):
        if hasattr(out, name):
            setattr(out, name, value)
    return out
