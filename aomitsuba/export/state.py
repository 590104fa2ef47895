"""The fitted state of a ``ClusteredAO`` as plain arrays (see ARCHITECTURE.md, "Fitted state").

Export formats store exactly these arrays plus the estimator's parameters, and rebuild a
``ClusteredAO`` from them, so a loaded file predicts through the model's own code.
"""

from __future__ import annotations

import copy
import json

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
    "ridge_": ("float64", ("K",)),
    "y_lo_": ("float32", ("K", "D")),
    "y_hi_": ("float32", ("K", "D")),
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
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in model.get_params().items()}


def model_meta(model) -> dict:
    """The model's ``meta_`` (character name/hash, training set, ...), JSON-able."""
    return json.loads(json.dumps(getattr(model, "meta_", {}) or {},
                                 default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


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


def model_class(name: str, where="model"):
    """The estimator class called ``name`` (ClusteredAO or a baseline on its API)."""
    from ..model import ESTIMATORS
    if name not in ESTIMATORS:
        raise AomitsubaError(f"{where}: unknown estimator {name!r}")
    return ESTIMATORS[name]


def blend_weights(model, features):
    """The model's per-frame blending: ``(idx [F,m], w [F,m], y [F,m,D])``."""
    from ..model import blend_weights as bw
    return bw(model, features)


def build_model(name: str, params: dict, state: dict[str, np.ndarray], meta: dict | None = None,
                where="model"):
    """A fitted estimator ``name`` with ``params``, the arrays of ``state`` and ``meta_``."""
    cls = model_class(name, where)
    try:
        model = cls(**params)
    except TypeError as e:
        raise AomitsubaError(f"{where}: bad estimator parameters ({e})") from None
    for n, a in state.items():
        setattr(model, n, a)
    model.meta_ = dict(meta or {})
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
