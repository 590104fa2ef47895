"""One export: trim (optional), quantize, write ``.aoz`` / ``.glb`` / ``.glsl``, and measure.

``--format glsl`` writes the specialized shader ``PATH`` (``.glsl``) and, next to it, the
``.aoz`` its texture buffers come from (the ``coef.data`` array is the ``ao_coef`` buffer texel
for texel, ``region`` the ``ao_region`` buffer) and the per-frame host step that feeds its
uniforms from the skeleton's bone matrices: ``NAME_host.py`` (:mod:`.host_step`) with its layout
``NAME.host.npz`` (:mod:`.host`; needs the model's character, and for a clustered model fitted on
canonical motions the reference motion's rest directions: :func:`reference_motion`). A model
whose character is unknown or whose inputs are no pose of it gets no host step, and the result
says why (``ExportResult.notes``).

Every step takes a ``ClusteredAO`` (or baseline) and a ``RegionalAO`` alike (:mod:`.state`:
a ClusteredAO is one region); ``max_bytes`` trims every region at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bake.dataset import Dataset
from ..character import load_recorded_character
from ..errors import AomitsubaError
from ..model.evaluate import mean_abs_error
from . import aoz, family, gltf, host
from . import quantize as qz

FORMATS = {"aoz": ".aoz", "gltf": ".glb", "glsl": ".glsl"}
#: what a glsl export writes beside the shader (:func:`export_path` keys)
GLSL_EXTRA = (".aoz", ".host.npz", "_host.py")


@dataclass
class ExportResult:
    """What an export wrote: ``files`` (path -> bytes), the exported model as loaded back
    from the written file, and the trimming steps taken."""

    files: dict[str, int]
    model: object
    n_vertices: int
    trim_steps: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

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


def reference_motion(model, dataset=None):
    """The motion whose rest directions the host step assumes (:mod:`.host`): the first motion
    of the bake dataset ``dataset``, else of the model's training dataset (``meta_``) when that
    is a bake folder here, else None (canonical motions without rest directions: the synthetic
    library's convention)."""
    meta = getattr(model, "meta_", {}) or {}
    for path in (dataset, meta.get("train_dataset")):
        if path is not None and Path(path).is_dir():
            motions = Dataset.open(path).motions()
            if motions:
                return motions[0]
    return None


def _host(model, character, reference) -> tuple[dict[str, bytes], list[str]]:
    """The host step's files (:mod:`.host`) or, where it cannot be had, a note saying why."""
    try:
        lay = host.layout(model, _character(model, character), reference)
    except AomitsubaError as e:
        return {}, [f"no host step written: {e}"]
    return {".host.npz": host.save_layout(lay, None), "_host.py": host.host_source()}, []


def export_path(out: Path, key: str) -> Path:
    """Where an export's file ``key`` goes: a suffix (``.aoz``) or a name tail (``_host.py``)."""
    return out.with_name(out.stem + key) if key.startswith("_") else out.with_suffix(key)


def _encode(model, fmt: str, quant: str, scheme: str, character) -> dict[str, bytes]:
    if fmt == "gltf":
        return {".glb": gltf.glb_bytes(model, character, quant, scheme)}
    blobs = {".aoz": aoz.aoz_bytes(model, quant, scheme)}
    if fmt == "glsl":
        blobs = {".glsl": family.of(model).shader_source(model, quant, scheme).encode(), **blobs}
    return blobs


def export(model, out, format: str, quantize: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
           max_bytes: int | None = None, character: str | None = None, reference=None) -> ExportResult:
    """Export ``model`` to ``out`` (see the module docstring); ``max_bytes`` trims the model
    (:func:`~.quantize.trim_to_budget`) until everything written fits; ``reference``: the host
    step's reference motion (glsl; default :func:`reference_motion` of the model)."""
    out = Path(out)
    if format not in FORMATS:
        raise AomitsubaError(f"unknown export format {format!r} (choose from {', '.join(FORMATS)})")
    if out.suffix != FORMATS[format]:
        raise AomitsubaError(f"{out}: --format {format} writes a {FORMATS[format]} file")
    if quantize not in qz.FORMATS:
        raise AomitsubaError(f"unknown quantization {quantize!r} (choose from {', '.join(qz.FORMATS)})")
    ch = _character(model, character) if format == "gltf" else None
    steps = []
    if max_bytes is not None:
        size = lambda m: sum(len(b) for b in _encode(m, format, quantize, scheme, ch).values())
        model, steps = family.of(model).trim(model, int(max_bytes), size)
    blobs = _encode(model, format, quantize, scheme, ch)
    notes = []
    if format == "glsl":
        extra, notes = _host(model, character, reference if reference is not None else reference_motion(model))
        blobs.update(extra)
    files = {}
    for suffix, data in blobs.items():
        path = export_path(out, suffix)
        aoz.write_atomic(path, data)
        files[str(path)] = len(data)
    loaded = gltf.read_glb(out) if format == "gltf" else aoz.load_aoz(out.with_suffix(".aoz"))
    return ExportResult(files, loaded, int(np.shape(model.coef_)[-2]), steps, notes)


def error_increase(reference, exported, features, ao) -> dict:
    """Mean abs error against ``ao`` [F,V] of the float32 ``reference`` and the ``exported``
    model, their difference, and the largest |exported - reference| over the frames."""
    ref = reference.predict(features)
    exp = exported.predict(features)
    e_ref, e_exp = mean_abs_error(ref, ao), mean_abs_error(exp, ao)
    return {"frames": int(len(ao)), "mean_abs_error_f32": e_ref, "mean_abs_error": e_exp,
            "increase": e_exp - e_ref, "max_abs_diff_vs_f32": float(np.abs(exp - ref).max()),
            "mean_abs_diff_vs_f32": mean_abs_error(exp, ref)}
