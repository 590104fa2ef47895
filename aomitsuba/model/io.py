"""Model files: a versioned, self-describing ``.npz`` (``allow_pickle=False``) with a checksum.

``format`` = "aomitsuba-model", ``version`` = 2 (version 1 files, which predate the
clamp ranges ``y_lo_``/``y_hi_``, still load: with unbounded ranges, so they predict as
they did). Keys:

===================  ==================  ===============================================
key                  shape, dtype        meaning
===================  ==================  ===============================================
format, version      [] str, [] i64      file identity
estimator            [] str              class name (ClusteredAO, StaticAO, ...)
params               [] str              JSON of the estimator's ``get_params()``
meta                 [] str              JSON: character name/hash, n_vertices, train spp, ...
feature_mean_        [P] f32             see :mod:`aomitsuba.model.clustered`
feature_scale_       [P] f32
centers_             [K,P] f32
cluster_scale_       [K] f32
pca_mean_            [K,P] f32
pca_components_      [K,D,P] f32
n_dims_              [K] i32
coef_                [K,V,D+1] f32
static_mask_         [V] bool
y_lo_, y_hi_         [K,D] f32           clamp range of each cluster's reduced coordinates
ridge_               [K] f64             chosen lambdas (diagnostic)
checksum             [] str              sha256 over every other key (sorted): name,
                                         dtype, shape, bytes
===================  ==================  ===============================================

A ``RegionalAO`` file (estimator "RegionalAO") stores
:data:`aomitsuba.model.regional.REGIONAL_STATE` instead of the per-cluster reduction keys
(``region_`` [V] i32 and the ``region_*`` arrays with a leading [R] axis; see
:mod:`aomitsuba.model.regional`); its ``params`` hold ``regions: null`` (the fitted
``region_`` is the region list: loading constructs the RegionalAO with ``regions=region_``, the
same partition relabelled 0..R-1 in sorted order, so a refit gives the same model).

A ``ProxyAO`` file (estimator "ProxyAO", :mod:`aomitsuba.model.proxy`) stores ``coef_`` [V,21]
f32, ``ridge_`` [V] f32 and its rig as ``rig_<field>`` (:class:`~aomitsuba.model.spheres.ProxyRig`
fields: the ``rig`` parameter) and ``sphere_group_`` [J,S] u8, the fitted group table (the
sphere lists cut by ``sphere_share``; ``rig_`` is the rig with it; files without it: the rig's
own); ``params`` hold ``rig: null`` (loading constructs the ProxyAO with the rig rebuilt from
those arrays).

Loading constructs the estimator from the saved parameters (``cls(**params)``) and then sets
only fitted state (names ending in ``_``) and ``meta_``.

``.aoz`` files (the export stage's compressed format) load through
``aomitsuba.export.load_model_file`` (either kind of file) or ``aomitsuba.export.aoz.load_aoz``.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..bounded import check_npz
from ..errors import AomitsubaError, file_error
from ..plain import json_safe
from .proxy import proxy_bytes
from .spheres import N_COEF, ProxyRig
from .state import FITTED, check_state, model_state

FORMAT, VERSION = "aomitsuba-model", 2
_V1_MISSING = ("y_lo_", "y_hi_")  # added in version 2
#: a ClusteredAO's (and baseline's) file arrays: the contract's, without the region index
_STATE = {n: np.dtype(dt) for n, (dt, _) in FITTED.items() if n != "region_"}


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_model(model, path) -> Path:
    """Write a fitted model atomically (temp file in the same folder, then rename)."""
    from . import ESTIMATORS  # the package's estimators import this module
    path = Path(path)
    name = type(model).__name__
    if name not in ESTIMATORS or not hasattr(model, "coef_"):
        raise AomitsubaError(f"{path}: can only save a fitted aomitsuba model, got {name}")
    params = model.get_params()
    if "regions" in params:
        params["regions"] = None   # stored once, as the fitted region_
    if "rig" in params:
        params["rig"] = None       # stored as the rig_* arrays
    arrays = {"format": np.array(FORMAT), "version": np.array(VERSION, np.int64),
              "estimator": np.array(name),
              "params": np.array(json.dumps(json_safe(params))),
              "meta": np.array(json.dumps(json_safe(getattr(model, "meta_", {}))))}
    arrays.update({k: np.asarray(getattr(model, k), dt) for k, dt in _state_keys(name).items()})
    if name == "ProxyAO":
        arrays.update({"rig_" + k: v for k, v in model.rig.arrays().items()})   # the rig parameter
        arrays["sphere_group_"] = model.rig_.sphere_group                          # its fitted (cut) table
    arrays["checksum"] = np.array(_checksum(arrays))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def load_model(path):
    """Load a model file (``.npz``); validates everything. ``.aoz`` files (the export stage's)
    open with :func:`aomitsuba.export.load_model_file`, which takes either."""
    path = Path(path)
    if path.suffix == ".aoz":   # the export stage's format: aomitsuba.export.load_model_file opens both
        raise file_error(path, "an .aoz model opens with aomitsuba.export.load_model_file")
    check_npz(path, "model file")   # a regular file whose declared sizes are what it holds
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError) as e:
        raise file_error(path, f"not a readable model file (truncated or corrupt: {e})") from None
    return _from_arrays(path, arrays)


def _from_arrays(path, arrays: dict):
    from . import ESTIMATORS  # the package's estimators import this module

    def need(key):
        if key not in arrays:
            raise file_error(path, f"model file lacks {key!r}")
        return arrays[key]

    if str(need("format")) != FORMAT:
        raise file_error(path, f"not an aomitsuba model (format {str(arrays['format'])!r})")
    version = int(need("version"))
    if version not in (1, VERSION):
        raise file_error(path, f"model file version {version} is not supported "
                               f"(this build reads versions 1 and {VERSION})")
    stored = str(need("checksum"))
    if _checksum({k: v for k, v in arrays.items() if k != "checksum"}) != stored:
        raise file_error(path, "checksum mismatch: the model file is corrupt")
    name = str(need("estimator"))
    if name not in ESTIMATORS:
        raise file_error(path, f"unknown estimator {name!r}")
    try:
        params = json.loads(str(need("params")))
        meta = json.loads(str(need("meta")))
    except (ValueError, RecursionError) as e:
        raise file_error(path, f"bad estimator parameters ({type(e).__name__}: {e})") from None
    if not isinstance(params, dict):
        raise file_error(path, "bad estimator parameters (not a JSON object)")
    if "feature_scaling" in ESTIMATORS[name]._get_param_names():
        params.setdefault("feature_scaling", "std")  # files from before the parameter z-scored
    if name == "ProxyAO":
        params.setdefault("mirror", False)   # files from before the parameter: fitted without
        params.setdefault("loss", "squared")   # ... and least squares
        state = _proxy_state(path, arrays)
        params["rig"] = state.pop("rig")     # saved as the rig_* arrays; state["rig_"]: with the cut table
    else:
        state = {}
        for key, dt in _state_keys(name).items():
            if version == 1 and key in _V1_MISSING:
                k, d = need("pca_components_").shape[:2] if need("pca_components_").ndim == 3 else (0, 0)
                state[key] = np.full((k, d), -np.inf if key == "y_lo_" else np.inf, np.float32)
                continue
            a = need(key)
            if a.dtype != dt:
                raise file_error(path, f"{key} has dtype {a.dtype}, expected {np.dtype(dt)}")
            state[key] = a
        if name == "RegionalAO" and params.get("regions") is None:
            params["regions"] = state["region_"]   # saved once, as the fitted region index
    try:
        model = ESTIMATORS[name](**params)
    except (TypeError, ValueError) as e:
        raise file_error(path, f"bad estimator parameters ({e})") from None
    for key, a in state.items():
        setattr(model, key, a)
    model.meta_ = meta
    if name != "ProxyAO":
        check_state(model_state(model), path)   # the contract's checks (aomitsuba.model.state)
    return model


def _proxy_state(path, arrays) -> dict:
    """A ProxyAO file's ``coef_``, ``ridge_`` and its ``rig`` (from the ``rig_*`` arrays), checked."""
    missing = [k for k in ("coef_", "ridge_") + tuple("rig_" + f for f in ProxyRig.FIELDS)
               if k not in arrays]
    if missing:
        raise file_error(path, f"model file lacks {missing[0]!r}")
    rig_arrays = {f: arrays["rig_" + f] for f in ProxyRig.FIELDS}
    state = {"rig": ProxyRig.from_arrays(rig_arrays, path)}
    state["rig_"] = state["rig"] if "sphere_group_" not in arrays else \
        ProxyRig.from_arrays({**rig_arrays, "sphere_group": arrays["sphere_group_"]}, path)
    v = len(state["rig"].vertices)
    for key, shape in (("coef_", (v, N_COEF)), ("ridge_", (v,))):
        a = arrays[key]
        if a.dtype != np.float32 or a.shape != shape or not np.isfinite(a).all():
            raise file_error(path, f"{key} must be finite float32 of shape {shape}, got {a.dtype} {a.shape}")
        state[key] = a
    return state


def _state_keys(name: str) -> dict:
    if name == "ProxyAO":
        return {"coef_": np.float32, "ridge_": np.float32}
    if name == "RegionalAO":
        from .regional import REGIONAL_STATE  # regional imports this module
        return REGIONAL_STATE
    return _STATE


def model_bytes(model) -> int:
    """Bytes a renderer needs (float32): standardizer, centres, scales, PCA bases, clamp
    ranges, the coefficients of varying vertices (padded to D+1 per cluster), one number per static
    vertex and a 1-bit static mask (a RegionalAO: :func:`~aomitsuba.model.regional.regional_bytes`)."""
    if hasattr(model, "rig"):
        return proxy_bytes(model)
    if model.per_region_state:
        from .regional import regional_bytes  # regional imports this module
        return regional_bytes(model)
    k, v, d1 = model.coef_.shape
    p = model.centers_.shape[1]
    n_static = int(np.count_nonzero(model.static_mask_))
    return state_bytes(k, d1 - 1, p, v, n_static)


def state_bytes(k: int, d: int, p: int, v: int, n_static: int) -> int:
    """:func:`model_bytes` from the sizes alone (K clusters, D dims, P features, V vertices)."""
    floats = 2 * p + k * (2 * p + 1) + k * d * (p + 2) + k * (v - n_static) * (d + 1) + n_static
    return 4 * floats + 4 * k + (v + 7) // 8
