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
from . import ESTIMATORS

FORMAT, VERSION = "aomitsuba-model", 2
#: the file's own keys; every other key is the estimator's ``file_state()``
_HEADER = ("format", "version", "estimator", "params", "meta", "checksum")


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_model(model, path) -> Path:
    """Write a fitted model atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    name = type(model).__name__
    if name not in ESTIMATORS or not hasattr(model, "coef_"):
        raise AomitsubaError(f"{path}: can only save a fitted aomitsuba model, got {name}")
    arrays = {"format": np.array(FORMAT), "version": np.array(VERSION, np.int64),
              "estimator": np.array(name),
              "params": np.array(json.dumps(json_safe(model.file_params()))),
              "meta": np.array(json.dumps(json_safe(getattr(model, "meta_", {}))))}
    arrays.update(model.file_state())          # the model protocol (aomitsuba.model.protocol)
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
    state = {k: v for k, v in arrays.items() if k not in _HEADER}
    return ESTIMATORS[name].from_file_state(params, state, meta, version=version, where=path)


def model_bytes(model) -> int:
    """Bytes a renderer needs: the model protocol's ``n_bytes()`` (the clustered family:
    :meth:`~aomitsuba.model.state.ClusteredState.n_bytes`; ProxyAO:
    :func:`~aomitsuba.model.proxy.proxy_bytes`)."""
    return int(model.n_bytes())
