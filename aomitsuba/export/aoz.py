"""``.aoz``: a versioned, quantized model file.

A zip (deflate) of ``.npy`` arrays (read with ``allow_pickle=False``) and ``manifest.json``::

    {"format": "aomitsuba-aoz", "schema_version": 3,
     "model": {"class": "ClusteredAO" | "RegionalAO" | ..., "params": {...}, "meta": {...}},
     "character": {"name": ..., "hash": ...} (from the model's meta_),
     "sizes": {"R", "K", "V", "D", "P"},
     "quantization": {"format": "f32|f16|u8", "scheme": "column|vertex_cluster|",
                      "n_static": ..., "error_bound": "<text>"},
     "arrays": {"<name>": {"file", "dtype", "shape", "sha256"}}}

Arrays (:mod:`.state`): the per-cluster state of each of the R regions (``centers_``
[R,K,P], ``pca_components_`` [R,K,D,P], ... float32), the vertex's region ``region`` [V]
uint8 (only when R > 1; one region: all zero), the model's ``static_mask_`` bit-packed
(``static_mask_bits``), and the quantized coefficients (``coef.data`` [Vd,K,D+1],
``coef.static_bits``, ``coef.static_values`` and, for u8, ``coef.scale``/``coef.offset``
([R*K,D+1]: per region and column; or [Vd,K]), ``coef.static_scale``/``coef.static_offset``;
see :mod:`.quantize`). ``load_aoz`` checks every piece and returns the fitted estimator
(``RegionalAO``, ``ClusteredAO`` or a baseline).

A proxy-sphere model (:class:`~aomitsuba.model.proxy.ProxyAO`) is the same container with
``"kind": "proxy"``, its own ``sizes`` {V, S, J} and arrays (:mod:`.proxy`).

Schema 2 files (before regions: cluster arrays without the [R] axis, no ``sizes.R``) load
as R = 1.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import atomic
from ..bounded import check_npy_header, check_zip, regular_file
from ..errors import file_error
from ..model import state as st
from . import quantize as qz

FORMAT = "aomitsuba-aoz"
SCHEMA_VERSION = 3  # 2: clamp ranges y_lo_, y_hi_; 3: R regions (2 reads as R = 1)
READS = (2, 3)
MANIFEST = "manifest.json"
BOUND_TEXT = {
    "f32": "exact",
    "f16": "|c - c'| <= spacing_f16(c')/2 per coefficient",
    "u8": "|c - c'| <= scale/2 per coefficient",
}
# the quantized arrays each format must hold
_COEF_ARRAYS = {"f32": ("data", "static_bits", "static_values"),
                "f16": ("data", "static_bits", "static_values"),
                "u8": ("data", "static_bits", "static_values", "scale", "offset",
                       "static_scale", "static_offset")}


@dataclass(frozen=True, eq=False)
class Aoz:
    """The contents of an ``.aoz``: fitted state (coef_ dequantized), the quantized
    coefficients and the manifest."""

    path: str
    state: dict[str, np.ndarray]
    coef: qz.QuantizedCoef | None
    manifest: dict
    fitted: object = None      # a proxy model, read whole by :mod:`.proxy`

    def model(self):
        """The fitted estimator, predicting with the dequantized coefficients; its
        ``export_manifest_`` holds the manifest."""
        if self.fitted is not None:
            return self.fitted
        m = self.manifest["model"]
        model = st.build_model(m["class"], m["params"], self.state, m.get("meta"), self.path)
        model.export_manifest_ = self.manifest
        return model


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def aoz_bytes(model, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME) -> bytes:
    """Encode ``model`` as ``.aoz`` bytes (see the module docstring)."""
    if hasattr(model, "rig"):
        from . import proxy  # proxy imports this module
        arrays, fields = proxy.aoz_arrays(model, format)
        meta = dict(getattr(model, "meta_", {}) or {})
        manifest = {"format": FORMAT, "schema_version": SCHEMA_VERSION, **fields,
                    "model": {"class": type(model).__name__, "params": proxy.file_params(model), "meta": meta},
                    "character": {"name": meta.get("character"), "hash": meta.get("character_hash")},
                    "arrays": {}}
        return _zip(arrays, manifest)
    state = st.model_state(model)
    sizes = st.check_state(state, "model")
    meta = st.model_meta(model)
    q = qz.quantize(state["coef_"], state["static_mask_"], format, scheme, region=state["region_"])
    arrays = {n: state[n] for n in st.CLUSTER_ARRAYS}
    if sizes["R"] > 1:
        arrays["region"] = state["region_"].astype(np.uint8)
    arrays["static_mask_bits"] = np.packbits(state["static_mask_"])
    arrays.update({f"coef.{n}": a for n, a in q.arrays().items()})
    manifest = {
        "format": FORMAT, "schema_version": SCHEMA_VERSION,
        "model": {"class": type(model).__name__, "params": st.model_params(model), "meta": meta},
        "character": {"name": meta.get("character"), "hash": meta.get("character_hash")},
        "sizes": {k: sizes[k] for k in ("R", "K", "V", "D", "P")},
        "quantization": {"format": q.format, "scheme": q.scheme,
                         "n_static": int(q.static_mask.sum()), "error_bound": BOUND_TEXT[q.format]},
        "arrays": {},
    }
    return _zip(arrays, manifest)


def _zip(arrays: dict, manifest: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, a in arrays.items():
            data = _npy(a)
            manifest["arrays"][name] = {"file": f"{name}.npy", "dtype": str(a.dtype),
                                        "shape": list(a.shape),
                                        "sha256": hashlib.sha256(data).hexdigest()}
            z.writestr(f"{name}.npy", data)
        z.writestr(MANIFEST, json.dumps(manifest, sort_keys=True, separators=(",", ":")))
    return buf.getvalue()


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and a rename (never a half file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(path, data)


def save_aoz(model, path, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME) -> int:
    """Write ``model`` to ``path`` (atomically); returns the file size in bytes."""
    data = aoz_bytes(model, format, scheme)
    write_atomic(path, data)
    return len(data)


MAX_MANIFEST = 1 << 20  # bytes; a manifest is a few kB


def _manifest(z: zipfile.ZipFile, path) -> dict:
    try:
        if z.getinfo(MANIFEST).file_size > MAX_MANIFEST:
            raise file_error(path, f"{MANIFEST} declares {z.getinfo(MANIFEST).file_size:,} bytes, over "
                                   f"{MAX_MANIFEST:,}; refused")
        m = json.loads(z.read(MANIFEST))
    except KeyError:
        raise file_error(path, f"not an .aoz file (no {MANIFEST})") from None
    except RecursionError:
        raise file_error(path, f"{MANIFEST} is nested too deeply") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise file_error(path, f"{MANIFEST} is not valid JSON ({e})") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT:
        raise file_error(path, f"not an .aoz file ({MANIFEST} format is not {FORMAT!r})")
    if m.get("schema_version") not in READS:
        raise file_error(path, f"unsupported .aoz schema version {m.get('schema_version')!r} "
                               f"(this aomitsuba reads versions {', '.join(map(str, READS))})")
    for key in ("model", "sizes", "quantization", "arrays"):
        if not isinstance(m.get(key), dict):
            raise file_error(path, f"{MANIFEST} lacks {key!r}")
    return m


def _array(z: zipfile.ZipFile, m: dict, name: str, path) -> np.ndarray:
    info = m["arrays"].get(name)
    if not isinstance(info, dict) or not {"file", "dtype", "shape", "sha256"} <= info.keys():
        raise file_error(path, f"manifest does not describe array {name!r}")
    try:
        member = z.getinfo(str(info["file"]))
        with z.open(member) as fh:   # the header's declared size must be what the member holds
            check_npy_header(fh, member.file_size, f"{path}: array {name!r}")
        data = z.read(member)
    except KeyError:
        raise file_error(path, f"array {name!r} is missing ({info['file']})") from None
    if hashlib.sha256(data).hexdigest() != info["sha256"]:
        raise file_error(path, f"array {name!r} fails its sha256 checksum (corrupted)")
    try:
        a = np.load(io.BytesIO(data), allow_pickle=False)
    except ValueError as e:
        raise file_error(path, f"array {name!r} is not a plain .npy array ({e})") from None
    if str(a.dtype) != info["dtype"] or list(a.shape) != list(info["shape"]):
        raise file_error(path, f"array {name!r} is {a.dtype}{list(a.shape)}, manifest says "
                               f"{info['dtype']}{list(info['shape'])}")
    return a


def read_aoz(path) -> Aoz:
    """Read and validate an ``.aoz``: zip integrity, manifest, version, checksums, dtypes,
    shapes and their consistency. Any problem raises a one-line AomitsubaError naming the file."""
    regular_file(path, "file")
    try:
        with zipfile.ZipFile(path) as z:
            check_zip(z, path)
            m = _manifest(z, path)
            arr = {n: _array(z, m, n, path) for n in m["arrays"]}
    except FileNotFoundError:
        raise file_error(path, "no such file") from None
    # RuntimeError: zipfile's unsupported compression method or an encrypted member
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, RuntimeError) as e:
        raise file_error(path, f"not a readable .aoz (truncated or corrupted: {e})") from None
    if m.get("kind") == "proxy":
        from . import proxy  # proxy imports this module
        return Aoz(str(path), {}, None, m, proxy.read_arrays(path, m, arr))
    fmt = m["quantization"].get("format")
    if fmt not in qz.FORMATS:
        raise file_error(path, f"unknown quantization format {fmt!r}")
    need = [n for n in st.CLUSTER_ARRAYS + ("static_mask_bits",)] + [f"coef.{n}" for n in _COEF_ARRAYS[fmt]]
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
    aoz = Aoz(str(path), state, q, m)
    aoz.model()  # the estimator and its params must load now, not at first use
    return aoz


def load_aoz(path):
    """Load an ``.aoz`` as a fitted model (``RegionalAO``, ``ClusteredAO`` or a baseline;
    coefficients dequantized), with ``export_manifest_`` holding the file's manifest."""
    return read_aoz(path).model()
