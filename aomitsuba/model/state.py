"""The fitted-state contract of a ``ClusteredAO`` or ``RegionalAO``: names, dtypes and
shapes of the arrays, their checks, and building a fitted estimator from them (ARCHITECTURE.md,
"Fitted state"). Model files (:mod:`.io`) and every export format (``.aoz``, glTF, GLSL)
store and check exactly this.

One schema for both: R vertex regions, each with its own clusters, reduced coordinates and
blend weights; a plain ``ClusteredAO`` (or baseline) is R = 1.

- ``region_`` [V] int32: the vertex's region r in 0..R-1 (all zero for R = 1).
- every cluster array (:data:`CLUSTER_ARRAYS`) with a leading [R] axis: ``centers_``
  [R,K,P], ``pca_components_`` [R,K,D,P], ... (a ``RegionalAO``'s ``region_<name>``; a
  ``ClusteredAO``'s ``<name>[None]``). Region r predicts as ``ClusteredAO`` with row r.
- ``coef_`` [K,V,D+1] and ``static_mask_`` [V] as the model has them (vertex v's K
  clusters are those of its region).

Export formats store exactly these arrays plus the estimator's parameters, and rebuild the
estimator from them (:func:`build_model`), so a loaded file predicts through the model's
own code.
"""

from __future__ import annotations

import copy
import json

import numpy as np

from ..errors import AomitsubaError, file_error
from ..plain import json_safe
from .blending import blend_weights as bw

#: name -> (dtype, shape in terms of R regions, K clusters, V vertices, D dims, P features)
FITTED = {
    "feature_mean_": ("float32", ("R", "P")),
    "feature_scale_": ("float32", ("R", "P")),
    "centers_": ("float32", ("R", "K", "P")),
    "cluster_scale_": ("float32", ("R", "K")),
    "pca_mean_": ("float32", ("R", "K", "P")),
    "pca_components_": ("float32", ("R", "K", "D", "P")),
    "n_dims_": ("int32", ("R", "K")),
    "coef_": ("float32", ("K", "V", "D+1")),
    "static_mask_": ("bool", ("V",)),
    "ridge_": ("float64", ("R", "K")),
    "y_lo_": ("float32", ("R", "K", "D")),
    "y_hi_": ("float32", ("R", "K", "D")),
    "region_": ("int32", ("V",)),
}
#: arrays that describe clusters, one row per region (kept float32 in every format: they are
#: small and quantizing them would move the reduced coordinates y, which the error bounds
#: take as exact)
CLUSTER_ARRAYS = tuple(n for n in FITTED if n not in ("coef_", "static_mask_", "region_"))
#: files store the region index as uint8 (and only when R > 1)
MAX_REGIONS = 256
#: a ClusteredAO's (and baseline's) model-file arrays (:mod:`.io`): its fitted attributes, without
#: the [R] axis and the region index
FILE_STATE = {n: np.dtype(dt) for n, (dt, _) in FITTED.items() if n != "region_"}
#: a RegionalAO's: ``region_`` and ``region_<name>`` [R,...] for every cluster array
REGIONAL_FILE_STATE = {"region_": np.dtype(FITTED["region_"][0]), "coef_": np.dtype(FITTED["coef_"][0]),
                       "static_mask_": np.dtype(FITTED["static_mask_"][0]),
                       **{"region_" + n: np.dtype(FITTED[n][0]) for n in CLUSTER_ARRAYS}}
#: arrays version 1 model files lack (they predate the clamp ranges)
V1_MISSING = ("y_lo_", "y_hi_")


def model_state(model) -> dict[str, np.ndarray]:
    """The fitted arrays of the module docstring, in their contract dtypes."""
    regional = model.per_region_state
    src = {n: ("region_" + n if regional else n) for n in CLUSTER_ARRAYS}
    src.update(coef_="coef_", static_mask_="static_mask_")
    if regional:
        src["region_"] = "region_"
    missing = [a for a in src.values() if not hasattr(model, a)]
    if missing:
        kind = "RegionalAO" if regional else "ClusteredAO"
        raise AomitsubaError(f"model is not a fitted {kind} (missing {', '.join(missing)})")
    state = {n: np.ascontiguousarray(getattr(model, a), dtype=FITTED[n][0]) for n, a in src.items()}
    if not regional:
        for n in CLUSTER_ARRAYS:
            state[n] = state[n][None]
        state["region_"] = np.zeros(state["coef_"].shape[1], np.int32)
    return state


def dims(state: dict[str, np.ndarray]) -> dict[str, int]:
    """The sizes R, K, V, D, D+1, P of a state."""
    R, K, P = np.shape(state["centers_"])
    _, V, D1 = np.shape(state["coef_"])
    return {"R": R, "K": K, "V": V, "D": D1 - 1, "D+1": D1, "P": P}


def model_params(model) -> dict:
    """The estimator's constructor parameters (JSON-able; a RegionalAO's ``regions`` is
    None: files store the fitted region index instead)."""
    params = json_safe(model.get_params())
    if "regions" in params:
        params["regions"] = None
    return params


def model_meta(model) -> dict:
    """The model's ``meta_`` (character name/hash, training set, ...), JSON-able."""
    return json.loads(json.dumps(getattr(model, "meta_", {}) or {},
                                 default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def check_state(state: dict[str, np.ndarray], where) -> dict[str, int]:
    """Validate the arrays' dtypes and mutually consistent shapes; returns R, K, V, D, P."""
    for n, (dtype, _) in FITTED.items():
        if n not in state:
            raise AomitsubaError(f"{where}: missing array {n}")
        if state[n].dtype != np.dtype(dtype):
            raise AomitsubaError(f"{where}: array {n} has dtype {state[n].dtype}, expected {dtype}")
    if state["coef_"].ndim != 3 or state["centers_"].ndim != 3:
        raise AomitsubaError(f"{where}: coef_ must be [K,V,D+1] and centers_ [R,K,P]")
    size = dims(state)
    for n, (_, shape) in FITTED.items():
        want = tuple(size[s] for s in shape)
        if state[n].shape != want:
            raise AomitsubaError(f"{where}: array {n} has shape {state[n].shape}, expected {want}")
    if size["R"] < 1 or size["R"] > MAX_REGIONS:
        raise AomitsubaError(f"{where}: {size['R']} regions (1..{MAX_REGIONS} supported)")
    for n in ("feature_mean_", "feature_scale_", "centers_", "cluster_scale_", "pca_mean_",
              "pca_components_", "coef_"):
        if not np.all(np.isfinite(state[n])):
            raise AomitsubaError(f"{where}: array {n} holds non-finite values")
    if np.any(state["n_dims_"] < 0) or np.any(state["n_dims_"] > size["D"]):
        raise AomitsubaError(f"{where}: n_dims_ out of range 0..{size['D']}")
    if size["K"] < 1 or not np.all(state["cluster_scale_"] > 0):
        raise AomitsubaError(f"{where}: inconsistent model state (no clusters, or a cluster scale <= 0)")
    if not np.all(np.isfinite(state["ridge_"])):
        raise AomitsubaError(f"{where}: array ridge_ holds non-finite values")
    lo, hi = state["y_lo_"], state["y_hi_"]   # +-inf allowed: no clamp (files of version 1)
    if np.isnan(lo).any() or np.isnan(hi).any() or (lo > hi).any():
        raise AomitsubaError(f"{where}: y_lo_/y_hi_ are NaN or not ordered (y_lo_ <= y_hi_)")
    if np.any(state["region_"] < 0) or np.any(state["region_"] >= size["R"]):
        raise AomitsubaError(f"{where}: region index out of range 0..{size['R'] - 1}")
    return size


def model_class(name: str, where="model"):
    """The estimator class called ``name`` (ClusteredAO, RegionalAO or a baseline)."""
    from . import ESTIMATORS  # the package's estimators import this module
    if name not in ESTIMATORS:
        raise AomitsubaError(f"{where}: unknown estimator {name!r}")
    return ESTIMATORS[name]


def blend_weights(model, features):
    """The per-frame blending of every region: ``(idx [F,R,m], w [F,R,m], y [F,R,m,D])``
    (region r's is its model's :func:`aomitsuba.model.blend_weights`)."""
    parts = [bw(m, features) for m in model.region_models()]
    return tuple(np.stack(p, axis=1) for p in zip(*parts))


def _assign(model, arrays: dict[str, np.ndarray], where="model"):
    """Set state arrays (names and shapes of :data:`FITTED`) on ``model``, in its own form."""
    regional = model.per_region_state
    for n, a in arrays.items():
        if n == "region_":
            if regional:
                model.region_ = a
            elif np.any(a != 0):
                raise AomitsubaError(f"{where}: {type(model).__name__} has one region")
        elif n in CLUSTER_ARRAYS:
            if regional:
                setattr(model, "region_" + n, a)
            elif len(a) != 1:
                raise AomitsubaError(f"{where}: {len(a)} regions, but {type(model).__name__} "
                                     f"has one (only RegionalAO has several)")
            else:
                setattr(model, n, a[0])
        else:
            setattr(model, n, a)
    return model


def build_model(name: str, params: dict, state: dict[str, np.ndarray], meta: dict | None = None,
                where="model"):
    """A fitted estimator ``name`` with ``params``, the arrays of ``state`` and ``meta_``.

    The estimator is constructed with ``params`` (a RegionalAO's ``regions``, which files store
    as null, from the state's ``region_``: the same partition) and then given the state."""
    cls = model_class(name, where)
    if getattr(cls, "per_region_state", False) and params.get("regions") is None and "region_" in state:
        params = {**params, "regions": state["region_"]}
    try:
        model = cls(**params)
    except TypeError as e:
        raise AomitsubaError(f"{where}: bad estimator parameters ({e})") from None
    _assign(model, state, where)
    model.meta_ = dict(meta or {})
    return model


def with_state(model, **arrays):
    """A shallow copy of ``model`` with some state arrays (names and shapes of
    :data:`FITTED`, cluster arrays [R,...]) and the matching size params replaced."""
    out = _assign(copy.copy(model), arrays)
    K, _, D1 = np.shape(out.coef_)
    names = out._get_param_names()
    return out.set_params(**{n: v for n, v in (("n_clusters", K), ("n_dims", D1 - 1)) if n in names})


class ClusteredState:
    """The model protocol (:mod:`.protocol`) of the clustered family: ``ClusteredAO``,
    ``RegionalAO`` (``per_region_state``) and the baselines, whose fitted state is this
    module's contract."""

    family = "clustered"
    per_region_state = False

    def file_state(self) -> dict[str, np.ndarray]:
        """The arrays a model file stores: the fitted attributes as the estimator holds them
        (:data:`FILE_STATE`, a RegionalAO's :data:`REGIONAL_FILE_STATE`)."""
        keys = REGIONAL_FILE_STATE if self.per_region_state else FILE_STATE
        return {k: np.asarray(getattr(self, k), dt) for k, dt in keys.items()}

    def file_params(self) -> dict:
        """The constructor parameters a file stores (JSON-able; see :func:`model_params`)."""
        return model_params(self)

    @classmethod
    def from_file_state(cls, params: dict, arrays: dict, meta: dict, version: int = 2, where="model"):
        """The fitted estimator of a model file's ``params``, ``arrays`` (by name; extra names
        ignored) and ``meta``; version 1 files get unbounded clamp ranges (they predict as they
        did). Checked against the contract; one-line errors naming ``where``."""
        params = dict(params)
        keys = REGIONAL_FILE_STATE if cls.per_region_state else FILE_STATE
        state = {}
        for key, dt in keys.items():
            if version == 1 and key in V1_MISSING:
                comp = arrays.get("pca_components_")
                k, d = comp.shape[:2] if comp is not None and comp.ndim == 3 else (0, 0)
                state[key] = np.full((k, d), -np.inf if key == "y_lo_" else np.inf, np.float32)
                continue
            if key not in arrays:
                raise file_error(where, f"model file lacks {key!r}")
            if arrays[key].dtype != dt:
                raise file_error(where, f"{key} has dtype {arrays[key].dtype}, expected {np.dtype(dt)}")
            state[key] = arrays[key]
        if "feature_scaling" in cls._get_param_names():
            params.setdefault("feature_scaling", "std")  # files from before the parameter z-scored
        if cls.per_region_state and params.get("regions") is None:
            params["regions"] = state["region_"]         # saved once, as the fitted region index
        try:
            model = cls(**params)
        except (TypeError, ValueError) as e:
            raise file_error(where, f"bad estimator parameters ({e})") from None
        for key, a in state.items():
            setattr(model, key, a)
        model.meta_ = dict(meta or {})
        check_state(model_state(model), where)
        return model

    def n_bytes(self) -> int:
        """Bytes a renderer needs (float32): standardizer, centres, scales, PCA bases, clamp
        ranges, the coefficients of varying vertices (padded to D+1 per cluster), one number per
        static vertex and a 1-bit static mask (per region for a RegionalAO, plus its int32 region
        index per vertex)."""
        if self.per_region_state:
            return sum(m.n_bytes() for m in self.region_models()) + 4 * self.coef_.shape[1]
        k, v, d1 = self.coef_.shape
        p = self.centers_.shape[1]
        return state_bytes(k, d1 - 1, p, v, int(np.count_nonzero(self.static_mask_)))

    def grid(self) -> tuple[int | None, int | None]:
        """(K clusters, D reduced dims) of the fitted state."""
        return int(self.coef_.shape[0]), int(self.coef_.shape[2] - 1)


def state_bytes(k: int, d: int, p: int, v: int, n_static: int) -> int:
    """:meth:`ClusteredState.n_bytes` from the sizes alone (K clusters, D dims, P features, V vertices)."""
    floats = 2 * p + k * (2 * p + 1) + k * d * (p + 2) + k * (v - n_static) * (d + 1) + n_static
    return 4 * floats + 4 * k + (v + 7) // 8
