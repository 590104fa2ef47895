"""glTF 2.0 binary (``.glb``): the character's skinned rest mesh with the AO model attached.

Mesh: POSITION, NORMAL, indices, and the skin: one node per bone (hierarchy and rest
transforms from the skeleton), ``JOINTS_0``/``WEIGHTS_0`` the 4 largest influences
renormalized to sum 1, ``inverseBindMatrices`` the inverse rest matrices. aomitsuba is
Z up, glTF Y up: positions, normals and bone frames are written turned -90 deg about X,
``(x, y, z) -> (x, z, -y)`` (the character faces +Z, glTF's front), so viewers that do not
skin show it upright too.

AO model, under ``meshes[0].extras["aomitsuba"]``:

- per-vertex coefficients as custom attributes ``_AO_COEF0``, ``_AO_COEF1``, ... (VEC4):
  each vertex's [K, D+1] coefficients flattened cluster-major and zero-padded to a multiple
  of 4. Encoding ``float32`` (FLOAT), ``unorm8`` (normalized UNSIGNED_BYTE ``n = q/255``,
  ``c = q * scale[r*K+k,j] + offset[r*K+k,j]``, per-column parameters of the vertex's
  region r) or ``float16`` (UNSIGNED_SHORT holding IEEE half bits: glTF has no half-float
  accessors). Static vertices are not pruned here (attributes cover every vertex).
- R > 1 regions (a ``RegionalAO``): the vertex's region as the custom attribute
  ``_AO_REGION`` (SCALAR UNSIGNED_BYTE, byteStride 4 as glTF aligns vertex attributes);
  absent for one region (every vertex in region 0).
- the per-cluster arrays of every region (``centers_`` [R,K,P], ``pca_components_``
  [R,K,D,P], ``cluster_scale_``, ``feature_mean_``, ...: :mod:`.state`; the model's
  ``static_mask_`` bit-packed; u8 ``scale``/``offset``) as raw little-endian buffer views,
  each described as ``{"bufferView", "dtype", "shape"}``; the estimator parameters
  (``n_blend``, ``blend_width``, ...) and the blending formula.

:func:`read_glb` rebuilds the fitted model from such a file (schema 2, before regions, as R = 1).
"""

from __future__ import annotations

import numpy as np
import pygltflib as g

from ..character.gltf_file import Z_UP_TO_Y_UP
from ..character.skinning import top_influences, vertex_normals
from ..errors import AomitsubaError, file_error
from ..motion.rotation import matrix_quaternion
from . import family
from . import quantize as qz
from .aoz import write_atomic

SCHEMA_VERSION = 3  # 2: clamp ranges y_lo_, y_hi_; 3: R regions (2 reads as R = 1)
READS = (2, 3)
ENCODINGS = {"f32": "float32", "f16": "float16", "u8": "unorm8"}
FORMULA = ("AO = clamp(sum_i w_i (c[k_i,v,0] + c[k_i,v,1:] . y_i), 0, 1); idx, w, y of the vertex's "
            "region r (_AO_REGION, 0 if absent) from the pose and row r of the cluster arrays, "
            "as in aomitsuba.model.clustered.blend_weights")
FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
REGION_ATTRIBUTE = "_AO_REGION"
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
#: the mesh's own attributes a family may need to rebuild its model (the proxy's skin)
SKIN_ATTRIBUTES = ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0")


def coefficient_columns(q, format: str) -> list[tuple[np.ndarray, int, bool]]:
    """The ``_AO_COEF<i>`` attributes of quantized coefficients ``q`` (:mod:`.quantize`): each
    vertex's [K, D+1] flattened cluster-major, zero-padded to a multiple of 4, as [V,4] columns
    with their glTF component type and normalized flag (f32 FLOAT; f16 half bits in
    UNSIGNED_SHORT; u8 normalized UNSIGNED_BYTE)."""
    V = q.data.shape[0]
    K, _, D1 = q.shape
    flat = q.data.reshape(V, K * D1)
    flat = np.pad(flat, ((0, 0), (0, -flat.shape[1] % 4)))
    out = []
    for i in range(flat.shape[1] // 4):
        col = np.ascontiguousarray(flat[:, 4 * i:4 * i + 4])
        if format == "f32":
            out.append((col.astype(np.float32), FLOAT, False))
        elif format == "f16":
            out.append((col.view(np.uint16), USHORT, False))
        else:
            out.append((col, UBYTE, True))
    return out


class Blob:
    """The binary chunk: appends 4-byte aligned buffer views."""

    def __init__(self, gltf):
        self.gltf, self.data = gltf, bytearray()

    def view(self, a: np.ndarray, target: int | None = None, stride: int | None = None) -> int:
        raw = np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        self.data += b"\0" * (-len(self.data) % 4)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(self.data),
                                                  byteLength=len(raw), target=target,
                                                  byteStride=stride))
        self.data += raw
        return len(self.gltf.bufferViews) - 1

    def accessor(self, a: np.ndarray, ctype: int, atype: str, target: int | None,
                 normalized: bool = False, minmax: bool = False) -> int:
        acc = g.Accessor(bufferView=self.view(a, target), componentType=ctype, count=len(a),
                         type=atype, normalized=normalized or None)
        if minmax:
            acc.min = [float(v) for v in a.min(axis=0)]
            acc.max = [float(v) for v in a.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def glb_bytes(model, character, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
              animation=None, host_motion=None) -> bytes:
    """Encode the character's skinned rest mesh and ``model`` as a ``.glb``; ``animation``
    (:class:`.animation.Animation` or a list of them, optional) adds the motions as glTF
    animations; ``host_motion``: the reference motion of the clustered host layout
    (:func:`.host.layout`)."""
    if format == "u8" and scheme != "column":
        raise AomitsubaError("glTF export stores 8-bit coefficients with per-column parameters "
                             "only (scheme 'column')")
    V = character.n_vertices
    fam = family.of(model)
    q, region = fam.gltf_coefficients(model, format, scheme)
    if q.data.shape[0] != V:
        raise AomitsubaError(f"the model has {q.data.shape[0]} vertices, character {character.name!r} "
                             f"has {V}")
    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="aomitsuba"))
    blob = Blob(gl)

    # rest mesh, Y up
    c = Z_UP_TO_Y_UP
    pos = (np.asarray(character.vertices, np.float64) @ c.T).astype(np.float32)
    nrm = vertex_normals(character.vertices, character.faces).astype(np.float64)
    bad = np.linalg.norm(nrm, axis=1) < 0.5
    nrm[bad] = (0, 0, 1)  # vertices on no triangle: any unit normal (glTF requires unit length)
    nrm = (nrm @ c.T).astype(np.float32)
    faces = np.asarray(character.faces)
    idx_dtype, idx_type = (np.uint16, USHORT) if V < 65535 else (np.uint32, UINT)
    attrs = {"POSITION": blob.accessor(pos, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True),
             "NORMAL": blob.accessor(nrm, FLOAT, "VEC3", ARRAY_BUFFER)}
    joints, weights = top_influences(character.weights, 4)
    joints = np.pad(joints, ((0, 0), (0, 4 - joints.shape[1])))
    weights = np.pad(weights, ((0, 0), (0, 4 - weights.shape[1])))
    weights = (weights / weights.sum(1, keepdims=True)).astype(np.float32)
    J = len(character.skeleton)
    jtype, jdtype = (UBYTE, np.uint8) if J <= 256 else (USHORT, np.uint16)
    attrs["JOINTS_0"] = blob.accessor(joints.astype(jdtype), jtype, "VEC4", ARRAY_BUFFER)
    attrs["WEIGHTS_0"] = blob.accessor(weights, FLOAT, "VEC4", ARRAY_BUFFER)
    if region is not None:  # one byte per vertex, padded to the 4-byte attribute alignment
        padded = np.zeros((V, 4), np.uint8)
        padded[:, 0] = region
        gl.accessors.append(g.Accessor(bufferView=blob.view(padded, ARRAY_BUFFER, stride=4),
                                       componentType=UBYTE, count=V, type="SCALAR",
                                       min=[int(region.min())], max=[int(region.max())]))
        attrs[REGION_ATTRIBUTE] = len(gl.accessors) - 1

    # AO coefficients as custom attributes
    names = []
    for i, (col, ctype, normalized) in enumerate(coefficient_columns(q, format)):
        names.append(f"_AO_COEF{i}")
        attrs[names[-1]] = blob.accessor(col, ctype, "VEC4", ARRAY_BUFFER, normalized=normalized)

    extras = fam.gltf_extras(model, q, names, blob, character, host_motion)

    prim = g.Primitive(attributes=g.Attributes(**{k: v for k, v in attrs.items() if not k.startswith("_")}),
                       indices=blob.accessor(faces.astype(idx_dtype).reshape(-1), idx_type, "SCALAR",
                                             ELEMENT_ARRAY_BUFFER), mode=4)
    for k, v in attrs.items():
        if k.startswith("_"):
            setattr(prim.attributes, k, v)
    gl.meshes.append(g.Mesh(name=character.name, primitives=[prim], extras=extras))

    # skeleton: nodes 0..J-1 are the bones (rest frames in Y up), node J the skinned mesh
    sk = character.skeleton
    c4 = np.eye(4)
    c4[:3, :3] = c
    rest = c4 @ sk.rest_matrices
    roots = [j for j in range(J) if sk.parents[j] < 0]
    for j in range(J):
        p = sk.parents[j]
        local = rest[j] if p < 0 else np.linalg.solve(rest[p], rest[j])
        gl.nodes.append(g.Node(name=sk.names[j], translation=[float(v) for v in local[:3, 3]],
                               rotation=[float(v) for v in matrix_quaternion(local[:3, :3])],
                               children=sk.children(j) or None))
    ibm = np.linalg.inv(rest).transpose(0, 2, 1).astype(np.float32)  # column-major
    gl.skins.append(g.Skin(name="skeleton", joints=list(range(J)),
                           skeleton=roots[0] if len(roots) == 1 else None,
                           inverseBindMatrices=blob.accessor(ibm, FLOAT, "MAT4", None)))
    gl.nodes.append(g.Node(name=character.name, mesh=0, skin=0))
    gl.scenes.append(g.Scene(nodes=roots + [J]))
    gl.scene = 0
    for anim in [] if animation is None else animation if isinstance(animation, (list, tuple)) else [animation]:
        anim.write(gl, blob)
    gl.buffers.append(g.Buffer(byteLength=len(blob.data)))
    gl.set_binary_blob(bytes(blob.data))
    return b"".join(gl.save_to_bytes())


def save_glb(model, character, path, format: str = "f32", scheme: str = qz.DEFAULT_U8_SCHEME,
             animation=None) -> int:
    """Write the ``.glb`` atomically; returns its size in bytes."""
    data = glb_bytes(model, character, format, scheme, animation)
    write_atomic(path, data)
    return len(data)


def view_bytes(gl, blob: bytes, i: int) -> bytes:
    bv = gl.bufferViews[i]
    return blob[(bv.byteOffset or 0):(bv.byteOffset or 0) + bv.byteLength]


def accessor_array(gl, blob: bytes, index: int) -> np.ndarray:
    """An accessor's data [count, n] (tightly packed views, as :func:`glb_bytes` writes them)."""
    acc = gl.accessors[index]
    dtype = {FLOAT: np.float32, UBYTE: np.uint8, USHORT: np.uint16, UINT: np.uint32}[acc.componentType]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
    return np.frombuffer(view_bytes(gl, blob, acc.bufferView), dtype).reshape(acc.count, n)


def read_glb(path):
    """Rebuild the fitted model stored in a ``.glb`` written by :func:`save_glb` (its family's
    :func:`~.family.Family.read_gltf`)."""
    try:
        gl = g.GLTF2().load_binary(str(path))
        blob = gl.binary_blob()
        info = gl.meshes[0].extras["aomitsuba"]
        version = info["schema_version"]
        if version not in READS:
            raise file_error(path, f"unsupported aomitsuba glTF schema version {version!r} "
                                   f"(this aomitsuba reads versions {', '.join(map(str, READS))})")
        arrays = {n: np.frombuffer(view_bytes(gl, blob, d["bufferView"]), np.dtype(d["dtype"]).newbyteorder("<"))
                  .astype(d["dtype"]).reshape(d["shape"]) for n, d in info["arrays"].items()}
        fam = family.named(info.get("kind"), path)
        R, V = int(info["sizes"].get("R", 1)), int(info["sizes"]["V"])
        prim = gl.meshes[0].primitives[0]
        cols = [accessor_array(gl, blob, getattr(prim.attributes, n)) for n in info["coefficients"]["attributes"]]
        region = np.zeros(V, np.int32)
        if R > 1:
            acc = gl.accessors[getattr(prim.attributes, info["regions"]["attribute"])]
            bv = gl.bufferViews[acc.bufferView]
            if acc.componentType != UBYTE or acc.type != "SCALAR" or acc.count != V:
                raise file_error(path, f"{info['regions']['attribute']} must be {V} UNSIGNED_BYTE scalars")
            stride = bv.byteStride or 1
            raw = np.frombuffer(view_bytes(gl, blob, acc.bufferView), np.uint8)
            region = raw[(acc.byteOffset or 0)::stride][:V].astype(np.int32)
        attributes = {n: accessor_array(gl, blob, getattr(prim.attributes, n)) for n in SKIN_ATTRIBUTES}
    except AomitsubaError:
        raise
    except Exception as e:  # malformed glb/JSON/extras: one line naming the file
        raise file_error(path, f"not an aomitsuba glTF model ({type(e).__name__}: {e})") from None
    return fam.read_gltf(path, info, arrays, np.concatenate(cols, axis=1), region, attributes)

