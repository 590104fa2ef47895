"""The AO model written back into the user's own glTF file (``export --format gltf --into``).

``into_bytes(model, source)`` copies the user's ``.glb`` (a character loaded with
:func:`aomitsuba.character.gltf.read_gltf`) and adds, without touching anything else (nodes,
meshes' existing attributes, materials, textures, images, morph targets, skins, animations,
extensions):

- to every primitive that went into the character's skin, the per-vertex coefficients as custom
  attributes ``_AO_COEF0``, ``_AO_COEF1``, ... (and ``_AO_REGION`` when R > 1) with the encoding
  and layout of :mod:`aomitsuba.export.gltf`: a source vertex carries the coefficients of the
  welded vertex it was merged into, so seam duplicates get equal AO;
- the model under the document's ``extras["aomitsuba"]``: the block :mod:`aomitsuba.export.gltf`
  writes under ``meshes[0].extras`` (schema 3: sizes, parameters, formula, cluster arrays as
  buffer views), plus ``"into"``: ``primitives`` (``[mesh, primitive]`` per carrying
  primitive, in the character's merged order, each once), ``vertex_map`` (a buffer view, u32
  [N]: each of those primitives' vertices' welded index, one primitive after another) and the pose
  features' joints (``joints``: the skeleton's joint names; a native motion's features come
  from these joints, :func:`aomitsuba.motion.features.pose_features`).

New data is appended to the file's one binary buffer, 4-byte aligned. A mesh used by two nodes
that load as different vertices would need two attribute sets and is refused, as are files
with more than one buffer or external buffers. :func:`read_into` rebuilds the model from such a file.

The proxy model (kind "proxy", :mod:`.proxy`'s extras) adds its sphere rig: the spheres, their
[J,S] group table, each merged vertex's dominant bone, and the merged skin it was fitted on
(``vertices``, ``normals`` in Y up, ``joints``, ``weights``: 4 influences, bone indices in
skeleton order); ``into.joint_nodes`` gives each skeleton bone's glTF node, so an engine finds
the joint matrices a sphere (``sphere_bone``) follows.

The live step's layout (:mod:`.host`, as in a viewer ``.glb``) is the model block's ``host``:
for a proxy model ``inverse_bind`` (the inverse of each bone's world matrix at the file's rest,
its scale included: a Mixamo file's centimetres under a 0.01 armature) and ``root``; for a
clustered one the feature blocks of the file's own rig (its rest T-pose,
:func:`~aomitsuba.character.humanoid.rest_tpose`). Bone ``j`` of these arrays, of ``sphere_bone``
and ``vertex_bone`` is the skeleton's, node ``into.joint_nodes[j]``: an engine maps it to its
skin's joint order. :func:`read_layout` reads the layout back for :mod:`.host_step`;
``AOModel.fromGLTF`` (``aomitsuba-ao.js``) drives every carrying primitive from it.
"""

from __future__ import annotations

import warnings

import numpy as np
import pygltflib as g

from ..character.gltf import read_gltf
from ..character.gltf_file import GltfFile, split_spec, world_matrices
from ..errors import AomitsubaError, Note, file_error
from . import family
from . import gltf as gx
from . import host as hst
from . import quantize as qz

INTO_KEY = "into"


def _normalize_weights(gl, blob, done) -> int:
    """Give every skinned primitive of ``done`` new ``WEIGHTS_n`` accessors whose rows sum to 1
    (the old ones stay in the file, unused); returns how many primitives needed it."""
    reader = GltfFile.__new__(GltfFile)
    reader.doc, reader._buffers = gl, {0: bytes(blob.data)}
    fixed = 0
    for mesh, prim in done:
        p = gl.meshes[mesh].primitives[prim]
        sets = []
        while getattr(p.attributes, f"WEIGHTS_{len(sets)}", None) is not None:
            sets.append(reader.accessor(getattr(p.attributes, f"WEIGHTS_{len(sets)}")))
        if not sets:
            continue
        total = sum(w.sum(1) for w in sets)
        if np.abs(total - 1).max() <= 2e-7:
            continue
        fixed += 1
        for k, w in enumerate(sets):
            setattr(p.attributes, f"WEIGHTS_{k}",
                    blob.accessor((w / total[:, None]).astype(np.float32), gx.FLOAT, "VEC4", gx.ARRAY_BUFFER))
    return fixed


def into_bytes(model, source, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
               normalize_weights: bool = False) -> bytes:
    """The user's glTF file ``source`` (path, ``#SCENE`` allowed) with ``model`` added;
    ``normalize_weights``: also replace skin weights that do not sum to 1 (as the loader
    normalizes them) by normalized float copies, so the validator has nothing to say."""
    path = split_spec(source)[0]
    fam = family.of(model)
    if format == "u8" and scheme != "column":
        raise AomitsubaError("glTF export stores 8-bit coefficients with per-column parameters only "
                             "(scheme 'column')")
    with warnings.catch_warnings():  # the loader's notes were given when the character was loaded
        warnings.simplefilter("ignore", Note)
        character, layout = read_gltf(source)
    q, region = fam.gltf_coefficients(model, format, scheme)
    if q.data.shape[0] != character.n_vertices:
        raise AomitsubaError(f"the model has {q.data.shape[0]} vertices, {source} loads as "
                             f"{character.n_vertices}")
    gl = g.GLTF2().load(str(path))
    if len(gl.buffers) != 1 or gl.buffers[0].uri is not None:
        raise file_error(path, "--into needs a .glb with its one binary buffer (no external buffers)")
    cols = gx.coefficient_columns(q, format)
    blob = gx.Blob(gl)
    blob.data = bytearray(gl.binary_blob() or b"")
    done: dict[tuple[int, int], np.ndarray] = {}  # (mesh, primitive) -> welded index [n]
    offset = 0
    names = [f"_AO_COEF{i}" for i in range(len(cols))]
    for node, mesh, prim, count in layout.primitives:
        welded = layout.welded[offset:offset + count]
        offset += count
        if (mesh, prim) in done:
            if not np.array_equal(done[(mesh, prim)], welded):
                raise file_error(path, f"mesh {mesh} is used by several nodes that load as different "
                                       "vertices; --into cannot give one primitive two AO sets")
            continue
        done[(mesh, prim)] = welded
        p = gl.meshes[mesh].primitives[prim]
        for name, (data, ctype, norm) in zip(names, cols):
            setattr(p.attributes, name, blob.accessor(data[welded], ctype, "VEC4", gx.ARRAY_BUFFER,
                                                      normalized=norm))
        if region is not None:
            padded = np.zeros((count, 4), np.uint8)
            padded[:, 0] = region[welded]
            gl.accessors.append(g.Accessor(bufferView=blob.view(padded, gx.ARRAY_BUFFER, stride=4),
                                           componentType=gx.UBYTE, count=count, type="SCALAR",
                                           min=[int(padded[:, 0].min())], max=[int(padded[:, 0].max())]))
            setattr(p.attributes, gx.REGION_ATTRIBUTE, len(gl.accessors) - 1)
    if normalize_weights:
        _normalize_weights(gl, blob, done)
    vmap = np.concatenate(list(done.values())).astype(np.uint32)
    info = fam.into_extras(model, q, names, blob, character, lambda: rest_world(source, layout.joints))
    info[INTO_KEY] = {"primitives": [[int(m), int(k)] for (m, k) in done],
                      "vertex_map": {"bufferView": blob.view(vmap), "dtype": "uint32",
                                     "shape": [int(len(vmap))]},
                      "joints": list(character.skeleton.names),
                      "joint_nodes": [int(n) for n in layout.joints]}
    extras = gl.extras if isinstance(gl.extras, dict) else {}
    gl.extras = {**extras, "aomitsuba": info}
    gl.buffers[0].byteLength = len(blob.data)
    gl.set_binary_blob(bytes(blob.data))
    return b"".join(gl.save_to_bytes())


def rest_world(source, joints) -> np.ndarray:
    """[J,4,4] the world matrices (glTF Y up, the file's units and scales) of the joint nodes
    ``joints`` at the rest pose of the file ``source`` (``#SCENE`` allowed): what the live
    step's proxy ``inverse_bind`` inverts."""
    path, scene = split_spec(source)
    f = GltfFile(path)
    world = world_matrices(f, f.scene_roots(scene))
    return np.stack([world[n] for n in joints])


def save_into(model, source, out, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
              normalize_weights: bool = False) -> int:
    """Write :func:`into_bytes` to ``out`` atomically; returns its size in bytes."""
    data = into_bytes(model, source, format, scheme, normalize_weights)
    gx.write_atomic(out, data)
    return len(data)


def read_into(path):
    """The model stored in a file written by :func:`save_into` (predicts as the exported one)."""
    try:
        gl = g.GLTF2().load_binary(str(path))
        blob = gl.binary_blob()
        info = gl.extras["aomitsuba"]
        into = info[INTO_KEY]
        arrays = {n: np.frombuffer(gx.view_bytes(gl, blob, d["bufferView"]), np.dtype(d["dtype"]).newbyteorder("<"))
                  .astype(d["dtype"]).reshape(d["shape"]) for n, d in info["arrays"].items()}
        vmap = np.frombuffer(gx.view_bytes(gl, blob, into["vertex_map"]["bufferView"]), "<u4").astype(np.int64)
        V, R = int(info["sizes"]["V"]), int(info["sizes"].get("R", 1))
        fam = family.named(info.get("kind"), path)
        names = info["coefficients"]["attributes"]
        flat, region, offset = None, np.zeros(V, np.int32), 0
        for mesh, prim in into["primitives"]:
            p = gl.meshes[mesh].primitives[prim]
            cols = np.concatenate([gx.accessor_array(gl, blob, getattr(p.attributes, n)) for n in names], 1)
            welded = vmap[offset:offset + len(cols)]
            offset += len(cols)
            if flat is None:
                flat = np.zeros((V, cols.shape[1]), cols.dtype)
            flat[welded] = cols
            if R > 1:
                acc = gl.accessors[getattr(p.attributes, gx.REGION_ATTRIBUTE)]
                raw = np.frombuffer(gx.view_bytes(gl, blob, acc.bufferView), np.uint8)
                region[welded] = raw[::gl.bufferViews[acc.bufferView].byteStride or 1][:len(cols)]
    except AomitsubaError:
        raise
    except Exception as e:  # not written by save_into, or damaged
        raise file_error(path, f"holds no aomitsuba model written with --into ({type(e).__name__}: {e})") from None
    attributes = {n: arrays.get(a) for n, a in zip(gx.SKIN_ATTRIBUTES, ("vertices", "normals", "joints", "weights"))}
    return fam.read_gltf(path, info, arrays, flat, region, attributes)


def read_layout(path) -> dict:
    """The live step's layout (:mod:`.host_step`) stored in an aomitsuba ``.glb``: a file
    written by :func:`save_into` (the document's ``extras``) or a viewer / export ``.glb``
    (``meshes[0].extras``). Bone ``j`` is the skeleton's (``bone_names``; a --into file's
    ``joint_nodes[j]``); one-line errors naming ``path`` for a file without one."""
    try:
        gl = g.GLTF2().load_binary(str(path))
        blob = gl.binary_blob()
        doc = gl.extras.get("aomitsuba") if isinstance(gl.extras, dict) else None
        info = doc if doc is not None else gl.meshes[0].extras["aomitsuba"]

        def read(described):
            return {n: np.frombuffer(gx.view_bytes(gl, blob, d["bufferView"]), np.dtype(d["dtype"]).newbyteorder("<"))
                    .astype(d["dtype"]).reshape(d["shape"]) for n, d in described.items()}
        arrays, host = read(info["arrays"]), read(info["host"]["arrays"])
        joints = info[INTO_KEY]["joints"] if INTO_KEY in info else [gl.nodes[n].name for n in gl.skins[0].joints]
        fam = family.named(info.get("kind"), path)
        out = {"bone_names": np.array(joints), "to_rig": hst.TO_RIG.copy(),
               **{n: a.astype(np.int32 if a.dtype.kind in "iu" else np.float64) for n, a in host.items()}}
        out.update(fam.gltf_layout(info, arrays, out))
    except AomitsubaError:
        raise
    except Exception as e:  # no aomitsuba model, or one without a live step
        raise file_error(path, f"holds no aomitsuba host layout ({type(e).__name__}: {e})") from None
    return out
