"""The clustered family's exports (:mod:`.family`): ``ClusteredAO``, ``RegionalAO`` and the
baselines, whose fitted state is :mod:`aomitsuba.model.state`'s contract, into ``.aoz``
(:mod:`.aoz`), glTF (:mod:`.gltf`, :mod:`.gltf_into`), GLSL (:mod:`.glsl`) and the live
step's host layout (:func:`.host.clustered_layout`), and back.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..character.humanoid import rest_tpose
from ..errors import AomitsubaError, file_error
from ..model import state as st
from . import aoz, glsl
from . import gltf as gx
from . import host as hst
from . import quantize as qz
from .family import Family, register

KIND = "clustered"


def aoz_content(model, fmt: str, scheme: str) -> tuple[dict, dict]:
    """(arrays, manifest fields) of a clustered ``.aoz`` (schema in :mod:`.aoz`'s docstring)."""
    state = st.model_state(model)
    sizes = st.check_state(state, "model")
    meta = st.model_meta(model)
    q = qz.quantize(state["coef_"], state["static_mask_"], fmt, scheme, region=state["region_"])
    arrays = {n: state[n] for n in st.CLUSTER_ARRAYS}
    if sizes["R"] > 1:
        arrays["region"] = state["region_"].astype(np.uint8)
    arrays["static_mask_bits"] = np.packbits(state["static_mask_"])
    arrays.update({f"coef.{n}": a for n, a in q.arrays().items()})
    fields = {
        "model": {"class": type(model).__name__, "params": st.model_params(model), "meta": meta},
        "character": {"name": meta.get("character"), "hash": meta.get("character_hash")},
        "sizes": {k: sizes[k] for k in ("R", "K", "V", "D", "P")},
        "quantization": {"format": q.format, "scheme": q.scheme,
                         "n_static": int(q.static_mask.sum()), "error_bound": aoz.BOUND_TEXT[q.format]},
    }
    return arrays, fields


def read_aoz(path, m: dict, arr: dict) -> aoz.Aoz:
    """The contents of a clustered ``.aoz`` (manifest ``m``, arrays ``arr`` by name), every
    size, dtype and shape checked; one-line errors naming ``path``."""
    fmt = m["quantization"].get("format")
    if fmt not in qz.FORMATS:
        raise file_error(path, f"unknown quantization format {fmt!r}")
    need = [n for n in st.CLUSTER_ARRAYS + ("static_mask_bits",)] + [f"coef.{n}" for n in aoz.COEF_ARRAYS[fmt]]
    missing = [n for n in need if n not in arr]
    if missing:
        raise file_error(path, f"missing arrays {', '.join(missing)}")
    sizes = m["sizes"]
    if m["schema_version"] == 2:  # before regions: one, without the [R] axis
        sizes = {**sizes, "R": 1}
        arr.update({n: arr[n][None] for n in st.CLUSTER_ARRAYS})
    try:
        R, K, V, D, P = (int(sizes[k]) for k in ("R", "K", "V", "D", "P"))
    except (KeyError, TypeError, ValueError):
        raise file_error(path, "manifest sizes must give integers R, K, V, D, P") from None
    if R > 1:
        if "region" not in arr:
            raise file_error(path, f"missing array 'region' (the vertex region index; {R} regions)")
        if arr["region"].dtype != np.uint8 or arr["region"].shape != (V,):
            raise file_error(path, f"array 'region' must be uint8 [V={V}], got "
                                   f"{arr['region'].dtype}{list(arr['region'].shape)}")
        region = arr["region"].astype(np.int32)
    else:
        region = np.zeros(max(V, 0), np.int32)
    for n in ("coef.static_bits", "static_mask_bits"):
        if arr[n].dtype != np.uint8 or arr[n].ndim != 1:
            raise file_error(path, f"array {n!r} must be uint8 [ceil(V/8)] bits")
    static = np.unpackbits(arr["coef.static_bits"], count=V).astype(bool) \
        if arr["coef.static_bits"].size * 8 >= V else None
    model_static = np.unpackbits(arr["static_mask_bits"], count=V).astype(bool) \
        if arr["static_mask_bits"].size * 8 >= V else None
    if static is None or model_static is None:
        raise file_error(path, f"static vertex masks are shorter than V={V}")
    Vs = int(static.sum())
    want = {"coef.data": (V - Vs, K, D + 1), "coef.static_values": (Vs,)}
    scheme = m["quantization"].get("scheme", "")
    if fmt == "u8":
        if scheme not in qz.U8_SCHEMES:
            raise file_error(path, f"unknown 8-bit scheme {scheme!r}")
        want.update({"coef.scale": (R * K, D + 1) if scheme == "column" else (V - Vs, K),
                     "coef.static_scale": (), "coef.static_offset": ()})
        want["coef.offset"] = want["coef.scale"]
    for n, shape in want.items():
        if arr[n].shape != shape:
            raise file_error(path, f"array {n!r} has shape {arr[n].shape}, expected {shape} from the sizes")
    value = {"f32": "float32", "f16": "float16", "u8": "uint8"}[fmt]
    dtypes = {"coef.data": value, "coef.static_values": value, "coef.static_bits": "uint8",
              "static_mask_bits": "uint8"}
    if fmt == "u8":
        param = "float32" if scheme == "column" else "float16"
        dtypes.update({"coef.scale": param, "coef.offset": param, "coef.static_scale": "float32",
                       "coef.static_offset": "float32"})
    for n, dt in dtypes.items():
        if arr[n].dtype != dt:
            raise file_error(path, f"array {n!r} is {arr[n].dtype}; the {fmt} format stores {dt}")
    per_region = fmt == "u8" and scheme == "column" and R > 1  # column parameters per region
    q = qz.QuantizedCoef(fmt, scheme if fmt == "u8" else "", static, arr["coef.static_values"],
                         arr["coef.data"], *(arr.get(f"coef.{n}") for n in
                                             ("scale", "offset", "static_scale", "static_offset")),
                         region=region if per_region else None)
    state = {n: arr[n] for n in st.CLUSTER_ARRAYS}
    state["coef_"] = qz.dequantize(q)
    state["static_mask_"] = model_static
    state["region_"] = region
    got = st.check_state(state, path)
    if (got["R"], got["K"], got["V"], got["D"], got["P"]) != (R, K, V, D, P):
        raise file_error(path, "array shapes disagree with the manifest sizes")
    if not isinstance(m["model"].get("params"), dict) or not isinstance(m["model"].get("class"), str):
        raise file_error(path, "manifest model needs a class name and a params object")
    out = aoz.Aoz(str(path), state, q, m)
    out.model()  # the estimator and its params must load now, not at first use
    return out


def shader_source(model, fmt: str, scheme: str) -> str:
    """The GLSL vertex shader (:mod:`.glsl`) of ``model``'s coefficients quantized as ``fmt``."""
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme, region=st.model_state(model)["region_"])
    return glsl.shader_source(q, glsl.n_active(model), model.n_regions)


def gltf_coefficients(model, fmt: str, scheme: str):
    """(the coefficients every vertex's ``_AO_COEF*`` attributes hold, unpruned; the region index
    [V] where R > 1, else None)."""
    state = st.model_state(model)
    size = st.check_state(state, "model")
    q = qz.quantize(state["coef_"], state["static_mask_"], fmt, scheme, prune=False, region=state["region_"])
    return q, (state["region_"] if size["R"] > 1 else None)


def gltf_extras(model, q, names, blob, character, host_motion=None) -> dict:
    """``meshes[0].extras`` of a clustered-family model (schema in :mod:`.gltf`'s docstring)."""
    state = st.model_state(model)
    size = st.check_state(state, "model")
    format = q.format
    K = q.shape[0]
    arrays = {n: state[n] for n in st.CLUSTER_ARRAYS}
    arrays["static_mask_bits"] = np.packbits(state["static_mask_"])
    if format == "u8":
        arrays["scale"], arrays["offset"] = q.scale, q.offset
    described = {n: {"bufferView": blob.view(a), "dtype": str(a.dtype), "shape": list(a.shape)}
                 for n, a in arrays.items()}
    try:
        lay = hst.layout(model, character, host_motion)
    except AomitsubaError:    # features that are no pose of this character: no live step
        lay = None
    host = None if lay is None else {
        "features": "native" if lay["native"] else "canonical", "with_root": bool(lay["with_root"]),
        "step": "aomitsuba.export.host_step (layout of aomitsuba.export.host)",
        "arrays": {n: {"bufferView": blob.view(a), "dtype": str(a.dtype), "shape": list(a.shape)}
                   for n, a in hst.gltf_arrays(lay).items()}}
    return {"aomitsuba": {
        "schema_version": gx.SCHEMA_VERSION, "model": {"class": type(model).__name__, "params": st.model_params(model),
                                                 "meta": st.model_meta(model)},
        "character": {"name": character.name, "hash": character.content_hash},
        "sizes": {k: size[k] for k in ("R", "K", "V", "D", "P")}, "n_blend": min(int(getattr(model, "n_blend", 1)), K),
        "formula": gx.FORMULA,
        "regions": {"layout": "cluster arrays [R, ...]: row r is region r's",
                    **({"attribute": gx.REGION_ATTRIBUTE} if size["R"] > 1 else {})},
        **({"host": host} if host else {}),
        "coefficients": {"attributes": names, "encoding": gx.ENCODINGS[format],
                         "layout": "per vertex [K, D+1] cluster-major, zero-padded to a multiple of 4",
                         "dequantize": {"f32": "c = value", "f16": "c = half(bits)",
                                        "u8": "c = round(n * 255) * scale[r*K+k,j] + offset[r*K+k,j], "
                                              "r the vertex's region"}[format]},
        "arrays": described}}


def into_extras(model, q, names, blob, character, rest_world) -> dict:
    """The ``aomitsuba`` block of a user's file: :func:`gltf_extras` with the live step's
    feature blocks of the file's own rig at its rest T-pose (``rest_world`` is not needed)."""
    posed = dataclasses.replace(character, tpose=rest_tpose(character.skeleton, character.humanoid))
    return gltf_extras(model, q, names, blob, posed)["aomitsuba"]


def read_gltf(path, info: dict, arrays: dict, flat: np.ndarray, region: np.ndarray, attributes=None):
    """The fitted model of an ``extras["aomitsuba"]`` block (``info``), its decoded ``arrays``,
    the coefficient attribute columns side by side ``flat`` [V, 4n] and the region [V]
    (``attributes``, the mesh's own, are not needed)."""
    try:
        if info.get("schema_version") == 2:  # before regions: one, without the [R] axis
            arrays = {**arrays, **{n: arrays[n][None] for n in st.CLUSTER_ARRAYS}}
        R = int(info["sizes"].get("R", 1))
        K, V, D = (int(info["sizes"][k]) for k in ("K", "V", "D"))
        enc = info["coefficients"]["encoding"]
        state = {n: arrays[n] for n in st.CLUSTER_ARRAYS}
        static_bits = arrays["static_mask_bits"]
    except Exception as e:  # malformed extras: one line naming the file
        raise file_error(path, f"not an aomitsuba glTF model ({type(e).__name__}: {e})") from None
    flat = flat[:, :K * (D + 1)]
    fmt = {v: k for k, v in gx.ENCODINGS.items()}[enc]
    data = (flat.view(np.float16) if fmt == "f16" else flat).reshape(V, K, D + 1)
    q = qz.QuantizedCoef(fmt, "column" if fmt == "u8" else "", np.zeros(V, bool),
                         np.zeros(0, data.dtype), np.ascontiguousarray(data),
                         arrays.get("scale"), arrays.get("offset"),
                         np.float32(1) if fmt == "u8" else None, np.float32(0) if fmt == "u8" else None,
                         region if fmt == "u8" and R > 1 else None)
    if fmt == "u8" and q.scale.shape != (R * K, D + 1):
        raise file_error(path, f"u8 scale is {list(q.scale.shape)}, expected [{R * K}, {D + 1}] (R*K, D+1)")
    state["coef_"] = qz.dequantize(q)
    state["static_mask_"] = np.unpackbits(static_bits, count=V).astype(bool)
    state["region_"] = region
    if st.check_state(state, path)["R"] != R:
        raise file_error(path, f"the cluster arrays hold {len(state['centers_'])} regions, the sizes say {R}")
    return st.build_model(info["model"]["class"], info["model"]["params"], state,
                          info["model"].get("meta"), path)


#: the live step's array names in a glTF file -> in the layout
_LAYOUT_NAMES = {"feature_mean_": "feature_mean", "feature_scale_": "feature_scale", "centers_": "centers",
                 "cluster_scale_": "cluster_scale", "pca_mean_": "pca_mean", "pca_components_": "pca_components",
                 "y_lo_": "y_lo", "y_hi_": "y_hi"}


def gltf_layout(info: dict, arrays: dict, host: dict | None = None) -> dict:
    """The model part of the live step's layout stored in a glTF file's ``aomitsuba`` block
    (``host``, its host arrays: not needed)."""
    return {"kind": KIND, "n_blend": np.int32(info["n_blend"]),
            **{new: arrays[old] for old, new in _LAYOUT_NAMES.items()}}


def trim(model, max_bytes: int, size):
    """:func:`.quantize.trim_to_budget`: fewer dims, then fewer clusters, until ``size`` fits."""
    return qz.trim_to_budget(model, int(max_bytes), size)


FAMILY = register(Family(KIND, aoz_content, read_aoz, shader_source, gltf_coefficients, gltf_extras,
                         into_extras, read_gltf, hst.clustered_layout, gltf_layout, trim))
