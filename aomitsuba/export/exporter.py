"""One export: trim (optional), quantize, write ``.aoz`` / ``.glb`` / ``.glsl``, and measure.

``--format glsl`` writes the specialized shader ``PATH`` (``.glsl``) and, next to it, the
``.aoz`` its texture buffers and per-frame uniforms come from (the ``coef.data`` array is
the ``ao_coef`` buffer texel for texel, ``region`` the ``ao_region`` buffer).

Every step takes a ``ClusteredAO`` (or baseline) and a ``RegionalAO`` alike (:mod:`.state`:
a ClusteredAO is one region); ``max_bytes`` trims every region at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..character import load_recorded_character
from ..errors import AomitsubaError
from ..model import state as st
from ..validate.metrics import mean_abs_error
from . import aoz, glsl, gltf, proxy
from . import quantize as qz

FORMATS = {"aoz": ".aoz", "gltf": ".glb", "glsl": ".glsl"}


@dataclass
class ExportResult:
    """What an export wrote: ``files`` (path -> bytes), the exported model as loaded back
    from the written file, and the trimming steps taken."""

    files: dict[str, int]
    model: object
    n_vertices: int
    trim_steps: list[str] = field(default_factory=list)

    @property
    def size(self) -> int:
        return sum(self.files.values())

    @property
    def bytes_per_vertex(self) -> float:
        return self.size / self.n_vertices


def _character(model, name: str | None):
    meta = getattr(model, "meta_", {}) or {}
    name = name or meta.get("character")
    if not name:
        raise AomitsubaError("the model does not record its character; pass --character")
    return load_recorded_character(name, meta.get("character_hash"), "export", "the model was fitted on")


def _encode(model, fmt: str, quant: str, scheme: str, character) -> dict[str, bytes]:
    if hasattr(model, "rig") and fmt != "gltf":      # ProxyAO
        blobs = {".aoz": aoz.aoz_bytes(model, quant)}
        if fmt == "glsl":
            blobs = {".glsl": proxy.shader_source(proxy.quantize(model, quant), model.rig_).encode(), **blobs}
        return blobs
    if fmt == "aoz":
        return {".aoz": aoz.aoz_bytes(model, quant, scheme)}
    if fmt == "gltf":
        return {".glb": gltf.glb_bytes(model, character, quant, scheme)}
    q = qz.quantize(model.coef_, model.static_mask_, quant, scheme, region=st.model_state(model)["region_"])
    src = glsl.shader_source(q, glsl.n_active(model), model.n_regions)
    return {".glsl": src.encode(), ".aoz": aoz.aoz_bytes(model, quant, scheme)}


def export(model, out, format: str, quantize: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
           max_bytes: int | None = None, character: str | None = None) -> ExportResult:
    """Export ``model`` to ``out`` (see the module docstring); ``max_bytes`` trims the model
    (:func:`~.quantize.trim_to_budget`) until everything written fits."""
    out = Path(out)
    if format not in FORMATS:
        raise AomitsubaError(f"unknown export format {format!r} (choose from {', '.join(FORMATS)})")
    if out.suffix != FORMATS[format]:
        raise AomitsubaError(f"{out}: --format {format} writes a {FORMATS[format]} file")
    if quantize not in qz.FORMATS:
        raise AomitsubaError(f"unknown quantization {quantize!r} (choose from {', '.join(qz.FORMATS)})")
    ch = _character(model, character) if format == "gltf" else None
    steps = []
    if max_bytes is not None and hasattr(model, "rig"):
        raise AomitsubaError("--max-bytes trims clusters and dims; the proxy model has neither "
                             "(use --quantize u8 or f16 to make it smaller)")
    if max_bytes is not None:
        size = lambda m: sum(len(b) for b in _encode(m, format, quantize, scheme, ch).values())
        model, steps = qz.trim_to_budget(model, int(max_bytes), size)
    blobs = _encode(model, format, quantize, scheme, ch)
    files = {}
    for suffix, data in blobs.items():
        path = out.with_suffix(suffix)
        aoz.write_atomic(path, data)
        files[str(path)] = len(data)
    loaded = gltf.read_glb(out) if format == "gltf" else aoz.load_aoz(out.with_suffix(".aoz"))
    return ExportResult(files, loaded, int(np.shape(model.coef_)[-2]), steps)


def error_increase(reference, exported, features, ao) -> dict:
    """Mean abs error against ``ao`` [F,V] of the float32 ``reference`` and the ``exported``
    model, their difference, and the largest |exported - reference| over the frames."""
    ref = reference.predict(features)
    exp = exported.predict(features)
    e_ref, e_exp = mean_abs_error(ref, ao), mean_abs_error(exp, ao)
    return {"frames": int(len(ao)), "mean_abs_error_f32": e_ref, "mean_abs_error": e_exp,
            "increase": e_exp - e_ref, "max_abs_diff_vs_f32": float(np.abs(exp - ref).max()),
            "mean_abs_diff_vs_f32": mean_abs_error(exp, ref)}
