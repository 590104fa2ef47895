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
from . import family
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
#: the quantized arrays each format must hold
COEF_ARRAYS = {"f32": ("data", "static_bits", "static_values"),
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
    fitted: object = None      # a model its family read whole (the proxy's, :mod:`.proxy`)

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
    """Encode ``model`` as ``.aoz`` bytes (see the module docstring; the arrays and manifest
    entries are its family's, :mod:`.family`)."""
    arrays, fields = family.of(model).aoz_content(model, format, scheme)
    return _zip(arrays, {"format": FORMAT, "schema_version": SCHEMA_VERSION, **fields, "arrays": {}})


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
    return family.named(m.get("kind"), path).read_aoz(path, m, arr)


def load_aoz(path):
    """Load an ``.aoz`` as a fitted model (``RegionalAO``, ``ClusteredAO`` or a baseline;
    coefficients dequantized), with ``export_manifest_`` holding the file's manifest."""
    return read_aoz(path).model()
