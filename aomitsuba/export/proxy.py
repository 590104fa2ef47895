"""Export of the proxy-sphere model (:class:`~aomitsuba.model.proxy.ProxyAO`): ``.aoz`` and GLSL.

``.aoz`` (kind "proxy", the container of :mod:`.aoz`): manifest ``"kind": "proxy"``,
``sizes`` {V, S, J}, the rig as ``rig.<field>`` (:class:`~aomitsuba.model.spheres.ProxyRig`;
the vertex fields are the mesh and its 4-influence skin, the rest the spheres and their
[J,S] group table, as fitted: each bone's list cut; ``rig.sphere_group_uncut`` the table
before the cut, the model's ``rig`` parameter) and the coefficients ``coef_`` [V,21] quantized by :func:`quantize`
(``coef.*`` as in :mod:`.quantize`, K = 1, D = 20; u8: one scale/offset per dominant bone
and coefficient, so a bone's vertices share a 256-level grid).

GLSL: ``ao_proxy_vertex.glsl`` holding the formula's chunk (``shaders/proxy_ao.glsl``, the
text three.js's shader includes too: :mod:`.chunks`), specialized by :func:`shader_source`; per
frame the bone matrices and sphere centres (:func:`frame_uniforms`: 12 J + 4 S components,
checked against the 1024 a GL 3.3 driver guarantees), per vertex its texture buffers and per
bone its sphere list (:func:`shader_buffers`, :func:`sphere_lists`): a vertex loops over its bone's list only.
:func:`shader_agreement` runs it headless and compares with the Python model.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..errors import AomitsubaError, file_error
from ..model.proxy import ProxyAO
from ..model.spheres import IGNORED, N_COEF, ProxyRig
from . import host as hst
from . import quantize as qz
from .aoz import BOUND_TEXT, Aoz
from .chunks import assemble
from .family import Family, register
from .glsl import run_shader
from .gltf import ENCODINGS, SCHEMA_VERSION, Z_UP_TO_Y_UP

KIND = "proxy"
_FORMAT_CODE = {"f32": 0, "f16": 1, "u8": 2}
MIN_VERTEX_UNIFORM_COMPONENTS = 1024


def quantize(model, fmt: str) -> qz.QuantizedCoef:
    """``coef_`` [V,21] as stored (K = 1, D = 20; u8 columns per dominant bone)."""
    region = np.asarray(model.rig_.vertex_bone) if fmt == "u8" else None
    return qz.quantize(model.coef_[None], None, fmt, region=region, prune=False)


def _fitted(rig, params: dict, q: qz.QuantizedCoef, meta: dict, ridge_=None, uncut=None, where="model"):
    """A ProxyAO evaluating ``rig`` (its fitted, possibly cut, sphere lists: ``rig_``) with the
    parameters ``params`` (ridge, sphere_share, monotone, mirror, loss; missing: older files'
    "auto", every sphere, False, False, "squared") predicting
    with the coefficients ``q`` stands for; ``uncut`` [J,S] u8: the group table before the cut
    (the ``rig`` parameter's; None: ``rig``'s own), checked, errors naming ``where``."""
    params = params if isinstance(params, dict) else {}
    given = rig if uncut is None else ProxyRig.from_arrays({**rig.arrays(), "sphere_group": np.asarray(uncut)}, where)
    out = ProxyAO(given, params.get("ridge", "auto"), params.get("sphere_share", 1.0), params.get("monotone", False),
                  params.get("mirror", False), params.get("loss", "squared"))
    out.rig_ = rig
    out.coef_ = qz.dequantize(q)[0].astype(np.float32)
    out.ridge_ = np.zeros(len(out.coef_), np.float32) if ridge_ is None else ridge_
    out.meta_ = dict(meta or {})
    return out


def _stored(path, fmt: str, rig, data, scale=None, offset=None, s_scale=None, s_offset=None) -> qz.QuantizedCoef:
    """The stored coefficients of a file as a QuantizedCoef (u8: scale/offset per dominant bone
    and coefficient, checked); one-line errors naming ``path``."""
    if fmt == "u8":
        rows = int(rig.vertex_bone.max()) + 1
        if any(a is None or a.shape != (rows, N_COEF) or a.dtype != np.float32 for a in (scale, offset)):
            raise file_error(path, f"coef.scale/offset must be float32 [{rows},{N_COEF}] "
                                   "(per dominant bone and coefficient)")
    v = len(rig.vertices)
    return qz.QuantizedCoef(fmt, "column" if fmt == "u8" else "", np.zeros(v, bool), np.zeros(0, data.dtype),
                            np.ascontiguousarray(data), scale, offset,
                            (np.float32(1) if s_scale is None else s_scale) if fmt == "u8" else None,
                            (np.float32(0) if s_offset is None else s_offset) if fmt == "u8" else None,
                            np.asarray(rig.vertex_bone) if fmt == "u8" else None)


def dequantized_model(model, q: qz.QuantizedCoef):
    """A copy of ``model`` predicting with the coefficients ``q`` stands for."""
    return _fitted(model.rig_, file_params(model), q, getattr(model, "meta_", {}), getattr(model, "ridge_", None),
                   model.rig.sphere_group)


def file_params(model) -> dict:
    """The parameters a proxy file records (the rig is stored as arrays)."""
    return {"ridge": model.ridge, "sphere_share": model.sphere_share, "monotone": bool(model.monotone),
            "mirror": model.mirror if model.mirror == "auto" else bool(model.mirror), "loss": str(model.loss)}


def aoz_content(model, fmt: str, scheme: str = "") -> tuple[dict, dict]:
    """(arrays, manifest fields) of a proxy ``.aoz`` (``scheme``: unused, u8 columns are per
    dominant bone)."""
    q = quantize(model, fmt)
    arrays = {f"rig.{k}": v for k, v in model.rig_.arrays().items()}     # the cut lists: what renders
    arrays["rig.sphere_group_uncut"] = model.rig.sphere_group            # the rig parameter's, for a refit
    arrays.update({f"coef.{n}": a for n, a in q.arrays().items()})
    rig = model.rig_
    fields = {"kind": KIND, "sizes": {"V": len(rig.vertices), "S": len(rig.sphere_bone), "J": rig.n_joints},
              "quantization": {"format": q.format, "scheme": q.scheme, "n_static": 0,
                               "error_bound": BOUND_TEXT[q.format]}}
    meta = dict(getattr(model, "meta_", {}) or {})
    fields["model"] = {"class": type(model).__name__, "params": file_params(model), "meta": meta}
    fields["character"] = {"name": meta.get("character"), "hash": meta.get("character_hash")}
    return arrays, fields


def read_aoz(path, manifest: dict, arr: dict) -> Aoz:
    """The contents of a proxy ``.aoz`` (``arr``: its arrays by name), its ProxyAO read whole;
    one-line errors naming ``path``."""
    need = [f"rig.{f}" for f in ProxyRig.FIELDS] + ["coef.data", "coef.static_bits", "coef.static_values"]
    fmt = manifest.get("quantization", {}).get("format")
    if fmt not in qz.FORMATS:
        raise file_error(path, f"unknown quantization format {fmt!r}")
    if fmt == "u8":
        need += ["coef.scale", "coef.offset", "coef.static_scale", "coef.static_offset"]
    missing = [n for n in need if n not in arr]
    if missing:
        raise file_error(path, f"missing arrays {', '.join(missing)}")
    rig = ProxyRig.from_arrays({f: arr[f"rig.{f}"] for f in ProxyRig.FIELDS}, path)
    v = len(rig.vertices)
    value = {"f32": np.float32, "f16": np.float16, "u8": np.uint8}[fmt]
    if arr["coef.data"].shape != (v, 1, N_COEF) or arr["coef.data"].dtype != value:
        raise file_error(path, f"array 'coef.data' must be {np.dtype(value)} [{v},1,{N_COEF}], got "
                               f"{arr['coef.data'].dtype}{list(arr['coef.data'].shape)}")
    u8 = {n: arr[f"coef.{n}"] for n in ("scale", "offset", "static_scale", "static_offset")} if fmt == "u8" else {}
    q = _stored(path, fmt, rig, arr["coef.data"], u8.get("scale"), u8.get("offset"),
                u8.get("static_scale"), u8.get("static_offset"))
    params = manifest.get("model", {}).get("params", {})
    model = _fitted(rig, params, q, manifest.get("model", {}).get("meta"), None,
                    arr.get("rig.sphere_group_uncut"), path)
    if not np.isfinite(model.coef_).all():
        raise file_error(path, "coefficients hold NaN or inf")
    model.export_manifest_ = manifest
    return Aoz(str(path), {}, None, manifest, model)


def uniform_components(n_joints: int, n_spheres: int) -> int:
    """Default-block uniform components: 3 vec4 per bone, one per sphere, the mat4."""
    return 12 * n_joints + 4 * n_spheres + 16


def shader_source(q: qz.QuantizedCoef, rig, every_sphere: bool = False) -> str:
    """The shader for coefficients ``q`` of a model with proxy rig ``rig`` (``every_sphere``:
    sized for :func:`sphere_lists` ``every_sphere`` buffers, a timing peer)."""
    need = uniform_components(rig.n_joints, len(rig.sphere_bone))
    if need > MIN_VERTEX_UNIFORM_COMPONENTS:
        raise AomitsubaError(f"the proxy AO shader needs {need} vertex uniform components ({rig.n_joints} "
                             f"bones, {len(rig.sphere_bone)} spheres), more than the "
                             f"{MIN_VERTEX_UNIFORM_COMPONENTS} OpenGL 3.3 guarantees; fit with fewer spheres")
    src = resources.files(__package__).joinpath("ao_proxy_vertex.glsl").read_text()
    defines = "\n".join([f"#define AO_S {len(rig.sphere_bone)}", f"#define AO_J {rig.n_joints}",
                         f"#define AO_L {sphere_lists(rig, every_sphere)[0].shape[1]}",
                         f"#define AO_FORMAT {_FORMAT_CODE[q.format]}", f"#define AO_C {N_COEF}"])
    return assemble(src, KIND, "ao_proxy_vertex.glsl").replace("// @DEFINES@", defines)


def sphere_lists(rig, every_sphere: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Each bone's sphere list for the shader: ``lists`` [J,L] u8 (the spheres its table row
    lists, in index order, zero-padded; L the longest list, at least 1) and ``counts`` [J] u8.
    ``every_sphere``: every sphere for every bone (the loop before lists were cut; the table
    still skips the unlisted ones). Fails for more than 255 spheres (u8 indices)."""
    t = np.asarray(rig.sphere_group)
    if t.shape[1] > 255:
        raise AomitsubaError(f"the proxy AO shader indexes spheres with 8 bits: {t.shape[1]} spheres is too many")
    rows = [np.arange(t.shape[1]) if every_sphere else np.flatnonzero(r != IGNORED) for r in t]
    width = max(1, max(len(r) for r in rows))
    lists = np.zeros((len(rows), width), np.uint8)
    for j, r in enumerate(rows):
        lists[j, :len(r)] = r
    return lists, np.array([len(r) for r in rows], np.uint8)


def shader_buffers(q: qz.QuantizedCoef, rig, every_sphere: bool = False) -> dict[str, tuple[np.ndarray, str]]:
    """Texture buffer contents: name -> (flat array, GL internal format); ``every_sphere``: see
    :func:`sphere_lists`."""
    lists, counts = sphere_lists(rig, every_sphere)
    fmt = {"f32": "R32F", "f16": "R16F", "u8": "R8UI"}[q.format]
    out = {"ao_rest": (rig.vertices.ravel(), "R32F"), "ao_normal": (rig.normals.ravel(), "R32F"),
           "ao_joint": (rig.joints.astype(np.int32).ravel(), "R32I"), "ao_weight": (rig.weights.ravel(), "R32F"),
           "ao_bone": (rig.vertex_bone.astype(np.uint8), "R8UI"),
           "ao_group": (np.ascontiguousarray(rig.sphere_group).ravel(), "R8UI"),
           "ao_count": (counts, "R8UI"), "ao_list": (lists.ravel(), "R8UI"),
           "ao_parent": (rig.bone_parent.astype(np.uint8), "R8UI"),
           "ao_coef": (np.ascontiguousarray(q.data).ravel(), fmt)}
    if q.format == "u8":
        out["ao_scale"] = (np.ascontiguousarray(q.scale).ravel(), "R32F")
        out["ao_offset"] = (np.ascontiguousarray(q.offset).ravel(), "R32F")
    return out


def frame_uniforms(rig, inputs) -> dict[str, np.ndarray]:
    """Per-frame uniforms for skin inputs [F,12J]: ``ao_bones`` [F,3J,4] (the matrix rows)
    and ``ao_spheres`` [F,S,4] (posed centre, radius^2)."""
    x = np.asarray(inputs, np.float32)
    c = rig.sphere_centres(x)
    r2 = np.broadcast_to((rig.sphere_radius ** 2)[None, :, None], c.shape[:2] + (1,))
    return {"ao_bones": x.reshape(len(x), -1, 4), "ao_spheres": np.concatenate([c, r2], -1).astype(np.float32)}


def shader_agreement(model, q: qz.QuantizedCoef, inputs) -> dict:
    """Run the shader on skin inputs [F,12J]; compare with the same quantized model in
    Python and with the float32 ``model``."""
    gpu = run_shader(shader_source(q, model.rig_), shader_buffers(q, model.rig_),
                     frame_uniforms(model.rig_, inputs), len(model.rig_.vertices))
    py = dequantized_model(model, q).predict(inputs)
    f32 = model.predict(inputs)
    return {"frames": int(len(gpu)), "vertices": int(gpu.shape[1]),
            "max_abs_vs_python": float(np.abs(gpu.astype(np.float64) - py).max()),
            "max_abs_vs_f32": float(np.abs(gpu.astype(np.float64) - f32).max())}


def glsl_source(model, fmt: str, scheme: str = "") -> str:
    """:func:`shader_source` of ``model`` quantized as ``fmt``."""
    return shader_source(quantize(model, fmt), model.rig_)


def gltf_coefficients(model, fmt: str, scheme: str = ""):
    """(the coefficients the ``_AO_COEF*`` attributes hold, None: one region)."""
    return quantize(model, fmt), None


def gltf_extras(model, q: qz.QuantizedCoef, names: list[str], blob, character, host_motion=None,
                rest_world=None) -> dict:
    """``meshes[0].extras`` of a proxy ``.glb``: the spheres (centres in the glTF's Y-up rest
    frame, as the engine's joint matrices move them), the group table, the dominant bone per
    vertex and, for u8, the per-bone dequantization; the mesh, its normals and its 4-influence
    skin are the primitive's own POSITION, NORMAL, JOINTS_0, WEIGHTS_0. ``host``: the live
    step's layout (:func:`.host.gltf_arrays`: ``inverse_bind``, the inverse of each bone's rest
    world matrix ``rest_world``, default :func:`.host.rest_frames`; ``root``)."""
    rig = model.rig_
    arrays = {"sphere_bone": rig.sphere_bone, "sphere_center": (rig.sphere_center @ Z_UP_TO_Y_UP.T.astype(np.float32)),
              "sphere_radius": rig.sphere_radius, "sphere_group": rig.sphere_group,
              "sphere_group_uncut": model.rig.sphere_group, "vertex_bone": rig.vertex_bone.astype(np.uint8),
              "bone_parent": rig.bone_parent.astype(np.uint8)}
    if q.format == "u8":
        arrays["scale"], arrays["offset"] = q.scale, q.offset
    described = {n: {"bufferView": blob.view(np.ascontiguousarray(a)), "dtype": str(a.dtype), "shape": list(a.shape)}
                 for n, a in arrays.items()}
    meta = dict(getattr(model, "meta_", {}) or {})
    lay = hst.layout(model, character, rest_world=rest_world)   # host_motion: poses need no reference
    host = {"step": "aomitsuba.export.host_step (layout of aomitsuba.export.host)",
            "arrays": {n: {"bufferView": blob.view(a), "dtype": str(a.dtype), "shape": list(a.shape)}
                       for n, a in hst.gltf_arrays(lay).items()}}
    return {"aomitsuba": {
        "schema_version": SCHEMA_VERSION, "kind": KIND, "host": host,
        "model": {"class": type(model).__name__, "params": file_params(model), "meta": meta},
        "character": {"name": character.name, "hash": character.content_hash},
        "sizes": {"V": len(rig.vertices), "S": len(rig.sphere_bone), "J": rig.n_joints, "C": N_COEF},
        "formula": "AO = clamp(c0 + c1..c7 . g + c8 (g0+..+g5)^2 + c9..c11 . h + c12..c20 . B, 0, 1), g the "
                   "grouped sphere occlusion, h the penetration sums, B = R_p^T R_b - I the dominant bone's "
                   "bend (p = bone_parent[b]) (aomitsuba.model.spheres); see ao_proxy_vertex.glsl",
        "coefficients": {"attributes": names, "encoding": ENCODINGS[q.format],
                         "layout": f"per vertex the {N_COEF} coefficients, zero-padded to a multiple of 4",
                         "dequantize": {"f32": "c = value", "f16": "c = half(bits)",
                                        "u8": "c = round(n * 255) * scale[b,i] + offset[b,i], b the "
                                              "vertex's dominant bone (vertex_bone)"}[q.format]},
        "arrays": described}}


def into_extras(model, q: qz.QuantizedCoef, names: list[str], blob, character, rest_world) -> dict:
    """The ``aomitsuba`` block of a user's file: :func:`gltf_extras` with the live step's
    ``inverse_bind`` from the file's joints at rest (``rest_world()`` [J,4,4]) and the merged
    skin the spheres were fitted to (``vertices``, ``normals`` Y up, ``joints``, ``weights``;
    the file's own skin is per primitive)."""
    info = gltf_extras(model, q, names, blob, character, rest_world=rest_world())["aomitsuba"]
    c = Z_UP_TO_Y_UP.astype(np.float32)
    rig = model.rig_
    for name, a in (("vertices", rig.vertices @ c.T), ("normals", rig.normals @ c.T),
                    ("joints", rig.joints.astype(np.uint16)), ("weights", rig.weights)):
        a = np.ascontiguousarray(a)
        info["arrays"][name] = {"bufferView": blob.view(a), "dtype": str(a.dtype), "shape": list(a.shape)}
    return info


def gltf_layout(info: dict, arrays: dict, host: dict) -> dict:
    """The model part of the live step's layout stored in a glTF file's ``aomitsuba`` block
    (``host``: its host arrays): the spheres back in the rig's Z-up frame."""
    return {"kind": KIND, "root": np.int32(np.asarray(host["root"]).reshape(-1)[0]),
            "sphere_bone": arrays["sphere_bone"].astype(np.int32),
            "sphere_center": arrays["sphere_center"].astype(np.float64) @ Z_UP_TO_Y_UP,   # Y up -> Z up
            "sphere_radius": arrays["sphere_radius"].astype(np.float64)}


def trim(model, max_bytes: int, size):
    """Refused: the proxy model has no clusters or dims to trim."""
    raise AomitsubaError("--max-bytes trims clusters and dims; the proxy model has neither "
                         "(use --quantize u8 or f16 to make it smaller)")


def read_gltf(path, info: dict, arrays: dict, flat: np.ndarray, region=None, attributes=None):
    """The ProxyAO of a proxy ``aomitsuba`` block (``attributes``: POSITION, NORMAL, JOINTS_0,
    WEIGHTS_0 of the skin it was fitted to, as arrays; ``flat``: the coefficient attributes
    side by side [V,4n]; ``region``: unused)."""
    fmt = {v: k for k, v in ENCODINGS.items()}.get(info["coefficients"]["encoding"])
    if fmt is None:
        raise file_error(path, f"unknown coefficient encoding {info['coefficients']['encoding']!r}")
    missing = [n for n in ("vertex_bone", "sphere_bone", "sphere_center", "sphere_radius", "sphere_group",
                           "bone_parent") if n not in arrays]
    if missing:
        raise file_error(path, f"the proxy extras lack {', '.join(missing)} (written by an older aomitsuba? "
                               "export the model again)")
    if flat.shape[1] < N_COEF:
        raise file_error(path, f"{flat.shape[1]} coefficients per vertex, expected {N_COEF}")
    c = Z_UP_TO_Y_UP.astype(np.float32)          # v_y = C v_z, so a row v_z = v_y @ C
    rig = ProxyRig.from_arrays({
        "vertices": (attributes["POSITION"] @ c).astype(np.float32),
        "normals": (attributes["NORMAL"] @ c).astype(np.float32),
        "joints": attributes["JOINTS_0"].astype(np.int32), "weights": attributes["WEIGHTS_0"].astype(np.float32),
        "vertex_bone": arrays["vertex_bone"].astype(np.int32), "sphere_bone": arrays["sphere_bone"],
        "sphere_center": (arrays["sphere_center"] @ c).astype(np.float32),
        "sphere_radius": arrays["sphere_radius"], "sphere_group": arrays["sphere_group"],
        "bone_parent": arrays["bone_parent"].astype(np.int32)}, path)
    flat = flat[:, :N_COEF]
    data = (flat.view(np.float16) if fmt == "f16" else flat).reshape(len(rig.vertices), 1, N_COEF)
    q = _stored(path, fmt, rig, data, arrays.get("scale"), arrays.get("offset"))
    return _fitted(rig, info["model"].get("params", {}), q, info["model"].get("meta"), None,
                   arrays.get("sphere_group_uncut"), path)


FAMILY = register(Family(KIND, aoz_content, read_aoz, glsl_source, gltf_coefficients, gltf_extras,
                         into_extras, read_gltf, hst.proxy_layout, gltf_layout, trim))
