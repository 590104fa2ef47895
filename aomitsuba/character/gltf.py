"""A user's skinned glTF 2.0 character (``.glb`` or ``.gltf``), read with pygltflib.

``load_gltf("model.glb")`` (``"model.glb#SCENE"``: a scene by index or name, needed when the file
has more than one) gives a :class:`~aomitsuba.character.Character`:

- Every triangle primitive of every mesh node of the scene is merged into one skin surface, in
  world space at the file's rest pose (the nodes' own TRS), metres, converted from glTF's Y up to
  the project's Z up, ``(x, y, z)_gltf -> (x, -z, y)`` (glTF's front +Z becomes -Y).
- Skinned primitives: ``v = sum_j w_j M_j IBM_j v_local`` (``M_j`` the joint node's world matrix,
  ``IBM_j`` the skin's inverse bind matrix; the mesh node's own transform is ignored, as the spec
  says). Meshes without a skin that hang under a joint node are skinned rigidly (weight 1) to
  their nearest joint ancestor; meshes under no joint are left out (and the loader says so).
- Weights (``JOINTS_n``/``WEIGHTS_n``) are normalized to sum 1 per vertex, as three.js does;
  the loader says so once when some did not.
- Vertices that coincide (within ``1e-6`` of the rest bounding-box diagonal) and carry the same
  weights are welded, so UV and normal seams, and primitives that meet, do not leak light;
  faces that collapse are dropped. ``source_indices[v]`` is the welded vertex's first source
  vertex in the merged order (:func:`gltf_layout` gives every source vertex's welded index).
- Skeleton: the skins' joints (union, by node), each joint's parent its nearest joint ancestor.
  Rest frame ``Rest_j``: the rotation of its world matrix at rest (scale divided out; a
  non-uniform scale is refused) and its origin as the head; the tail lies along the frame's +Y
  (glTF exporters point bones along +Y) at the distance of the farthest child joint along it.
  ``tpose`` is identity: the file's rest pose is the character's T-pose reference.

Morph targets are not applied (AO is baked on the base mesh). Animations are read by
:func:`joint_world` (sampling, used by :mod:`aomitsuba.motion.gltf`).
"""

from __future__ import annotations

import base64
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AomitsubaError, Note, file_error
from . import Character
from .kinematics import quat_matrix
from .skeleton import Skeleton

Y_UP_TO_Z_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)  # (x,y,z) -> (x,-z,y)
_C4 = np.eye(4)
_C4[:3, :3] = Y_UP_TO_Z_UP
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
WELD_TOL = 1e-6      # of the rest bounding-box diagonal
UNREADABLE = ("KHR_draco_mesh_compression", "EXT_meshopt_compression")  # compressed geometry
WEIGHT_TOL = 1e-4    # welded vertices must agree on every weight to this


def split_spec(spec) -> tuple[Path, str | None]:
    """``"model.glb#SCENE"`` -> (path, "SCENE"); without ``#``: (path, None)."""
    text = str(spec)
    if "#" in text:
        path, scene = text.rsplit("#", 1)
        return Path(path), scene
    return Path(text), None


def is_gltf(spec) -> bool:
    return split_spec(spec)[0].suffix.lower() in (".glb", ".gltf")


class GltfFile:
    """A parsed glTF file: the document, its buffers and decoded accessors."""

    def __init__(self, path):
        import pygltflib as g
        self.path = Path(path)
        if not self.path.is_file():
            raise file_error(self.path, "no such glTF file")
        try:
            with warnings.catch_warnings():  # pygltflib warns about what we report below
                warnings.simplefilter("ignore")
                self.doc = g.GLTF2().load(str(self.path))
        except Exception as e:  # malformed JSON or GLB container
            raise file_error(self.path, f"not a glTF 2.0 file ({type(e).__name__}: {e})") from None
        if self.doc is None:
            raise file_error(self.path, "not a glTF 2.0 file")
        compressed = [e for e in (self.doc.extensionsRequired or []) if e in UNREADABLE]
        if compressed:  # their accessors hold no plain data: reading them would give zeros
            raise file_error(self.path, f"requires {', '.join(compressed)}, which aomitsuba cannot decode "
                                        "(export without mesh compression)")
        self._buffers: dict[int, bytes] = {}

    def buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            uri = self.doc.buffers[i].uri
            if uri is None:
                self._buffers[i] = self.doc.binary_blob() or b""
            elif uri.startswith("data:"):
                self._buffers[i] = base64.b64decode(uri.split(",", 1)[1])
            else:
                self._buffers[i] = (self.path.parent / uri).read_bytes()
        return self._buffers[i]

    def accessor(self, i: int) -> np.ndarray:
        """Accessor ``i`` as [count, n] (normalized integers as floats in [0,1]/[-1,1];
        MAT4 as [count,4,4] row-major, i.e. transposed from glTF's column-major)."""
        try:
            acc = self.doc.accessors[i]
            dtype = np.dtype(_DTYPES[acc.componentType]).newbyteorder("<")
            n = _WIDTH[acc.type]
            out = np.zeros((acc.count, n), dtype)
            if acc.bufferView is not None:
                bv = self.doc.bufferViews[acc.bufferView]
                raw = self.buffer(bv.buffer)
                start = (bv.byteOffset or 0) + (acc.byteOffset or 0)
                stride = bv.byteStride or dtype.itemsize * n
                rows = np.ndarray((acc.count, n), dtype, raw, start, (stride, dtype.itemsize))
                out = rows.copy()
            if acc.sparse is not None:
                s = acc.sparse
                ib, vb = self.doc.bufferViews[s.indices.bufferView], self.doc.bufferViews[s.values.bufferView]
                idx = np.frombuffer(self.buffer(ib.buffer), _DTYPES[s.indices.componentType], s.count,
                                    (ib.byteOffset or 0) + (s.indices.byteOffset or 0))
                out[idx.astype(np.int64)] = np.frombuffer(
                    self.buffer(vb.buffer), dtype, s.count * n,
                    (vb.byteOffset or 0) + (s.values.byteOffset or 0)).reshape(-1, n)
        except Exception as e:
            raise file_error(self.path, f"accessor {i} cannot be read ({type(e).__name__}: {e})") from None
        if acc.normalized and dtype.kind in "iu":
            info = np.iinfo(dtype)
            return np.maximum(out.astype(np.float64) / info.max, -1.0)
        out = out.astype(np.float64) if dtype.kind == "f" else out.astype(np.int64)
        return out.reshape(acc.count, 4, 4).transpose(0, 2, 1) if n == 16 else out

    def scene_roots(self, scene: str | None) -> list[int]:
        scenes = self.doc.scenes or []
        if not scenes:
            return [i for i in range(len(self.doc.nodes)) if i not in self.parents()]
        if scene is None:
            if len(scenes) > 1:
                names = ", ".join(s.name or str(i) for i, s in enumerate(scenes))
                raise file_error(self.path, f"has {len(scenes)} scenes ({names}); choose one with "
                                            f"{self.path}#INDEX or #NAME")
            return list(scenes[0].nodes or [])
        for i, s in enumerate(scenes):
            if scene == str(i) or scene == s.name:
                return list(s.nodes or [])
        raise file_error(self.path, f"no scene {scene!r} (it has {len(scenes)})")

    def parents(self) -> dict[int, int]:
        return {c: p for p, n in enumerate(self.doc.nodes) for c in (n.children or [])}


def node_trs(node) -> tuple[np.ndarray, np.ndarray, np.ndarray] | np.ndarray:
    """A node's rest local transform: its ``matrix`` [4,4], or (T [3], R quaternion [4], S [3])."""
    if node.matrix is not None:
        return np.asarray(node.matrix, np.float64).reshape(4, 4).T
    return (np.asarray(node.translation or (0, 0, 0), np.float64),
            np.asarray(node.rotation or (0, 0, 0, 1), np.float64),
            np.asarray(node.scale or (1, 1, 1), np.float64))


def trs_matrix(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """[...,4,4] ``T @ R @ S`` from translations [...,3], quaternions [...,4], scales [...,3]."""
    t, r, s = (np.asarray(a, np.float64) for a in (t, r, s))
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-1], s.shape[:-1])
    m = np.zeros(shape + (4, 4))
    m[..., :3, :3] = quat_matrix(np.broadcast_to(r, shape + (4,))) * np.broadcast_to(s, shape + (3,))[..., None, :]
    m[..., :3, 3] = np.broadcast_to(t, shape + (3,))
    m[..., 3, 3] = 1.0
    return m


def world_matrices(f: GltfFile, roots, local: dict | None = None, frames: int | None = None) -> dict:
    """{node: world matrix [4,4] (or [F,4,4] with ``frames``)} of every node below ``roots``, in
    glTF's Y-up axes. ``local``: {node: [F,4,4]} local transforms overriding the rest ones."""
    out = {}
    stack = [(r, None) for r in roots]
    while stack:
        n, parent = stack.pop()
        if local is not None and n in local:
            m = local[n]
        else:
            trs = node_trs(f.doc.nodes[n])
            m = trs if isinstance(trs, np.ndarray) else trs_matrix(*trs)
            if frames is not None:
                m = np.broadcast_to(m, (frames, 4, 4))
        out[n] = m if parent is None else out[parent] @ m
        stack.extend((c, n) for c in (f.doc.nodes[n].children or []))
    return out


@dataclass
class Layout:
    """Where the merged skin came from: per primitive ``(node, mesh, primitive, count)`` in merged
    order, and ``welded`` [N] (N = all source vertices) each source vertex's welded index."""

    primitives: list
    welded: np.ndarray
    joints: list        # joint node indices, in skeleton order


def rigid_frame(m: np.ndarray, where: str) -> np.ndarray:
    """[4,4] rigid part of a similarity transform [4,4] (uniform scale divided out)."""
    lin = m[:3, :3]
    scale = np.linalg.norm(lin, axis=0)
    if not np.allclose(scale, scale.mean(), rtol=1e-3):
        raise AomitsubaError(f"{where} has a non-uniform scale {np.round(scale, 6).tolist()}; "
                             "aomitsuba skins rigid bone frames only")
    u, _, vt = np.linalg.svd(lin / scale.mean())
    out = np.eye(4)
    out[:3, :3] = u @ vt if np.linalg.det(u @ vt) > 0 else lin / scale.mean()
    out[:3, 3] = m[:3, 3]
    return out


def _skeleton(f: GltfFile, roots, world: dict) -> tuple[Skeleton, list[int]]:
    """The skins' joints (used by the scene's mesh nodes) as a Skeleton in Z-up, and their nodes."""
    parents = f.parents()
    used = [n for n in world if f.doc.nodes[n].mesh is not None and f.doc.nodes[n].skin is not None]
    joint_set = {j for n in used for j in f.doc.skins[f.doc.nodes[n].skin].joints}
    order = []  # depth-first from the roots: every parent before its children
    stack = list(reversed(roots))
    while stack:
        n = stack.pop()
        if n in joint_set:
            order.append(n)
        stack.extend(reversed(f.doc.nodes[n].children or []))
    missing = joint_set - set(order)
    if missing:
        raise file_error(f.path, f"joint node {sorted(missing)[0]} is not in the scene")
    index = {n: i for i, n in enumerate(order)}

    def joint_parent(n):
        p = parents.get(n)
        while p is not None and p not in index:
            p = parents.get(p)
        return -1 if p is None else index[p]

    par = np.array([joint_parent(n) for n in order], np.int64)
    names = [f.doc.nodes[n].name or f"joint{n}" for n in order]
    dup = {x for x in names if names.count(x) > 1}
    names = [f"{x}#{n}" if x in dup else x for x, n in zip(names, order)]
    rest = np.stack([_C4 @ rigid_frame(world[n], f"{f.path}: joint {names[i]!r}")
                     for i, n in enumerate(order)])
    heads = rest[:, :3, 3]
    length = np.zeros(len(order))
    for j in range(len(order)):
        kids = np.flatnonzero(par == j)
        along = (heads[kids] - heads[j]) @ rest[j, :3, 1] if len(kids) else np.zeros(0)
        length[j] = along.max() if len(along) and along.max() > 0 else 0.0
    for j in range(len(order)):  # leaves: half the parent's length (or 1 cm)
        if length[j] <= 0:
            length[j] = 0.5 * length[par[j]] if par[j] >= 0 and length[par[j]] > 0 else 0.01
    tails = heads + rest[:, :3, 1] * length[:, None]
    return Skeleton(tuple(names), par, heads, tails, rest[:, :3, :3]), order


def _primitives(f: GltfFile, world: dict, joint_index: dict):
    """Per triangle primitive of the scene: (node, mesh, prim, positions [n,3] world Y-up,
    weights [n,J], faces [t,3] local). Also the nodes left out."""
    parents = f.parents()
    J = len(joint_index)
    out, skipped = [], []
    for node in world:
        nd = f.doc.nodes[node]
        if nd.mesh is None:
            continue
        owner = None
        if nd.skin is None:
            p = parents.get(node)
            while p is not None and p not in joint_index:
                p = parents.get(p)
            if p is None:
                skipped.append(nd.name or str(node))
                continue
            owner = joint_index[p]
        for k, prim in enumerate(f.doc.meshes[nd.mesh].primitives):
            if prim.mode not in (None, 4):
                skipped.append(f"{nd.name or node} primitive {k} (mode {prim.mode}, not triangles)")
                continue
            pos = f.accessor(prim.attributes.POSITION)
            n = len(pos)
            faces = (np.arange(n) if prim.indices is None else f.accessor(prim.indices).ravel()).reshape(-1, 3)
            w = np.zeros((n, J))
            if owner is not None:
                w[:, owner] = 1.0
                v = pos @ world[node][:3, :3].T + world[node][:3, 3]
            else:
                skin = f.doc.skins[nd.skin]
                nodes = np.array([joint_index[j] for j in skin.joints])
                ibm = (f.accessor(skin.inverseBindMatrices) if skin.inverseBindMatrices is not None
                       else np.tile(np.eye(4), (len(nodes), 1, 1)))
                s = 0
                while getattr(prim.attributes, f"JOINTS_{s}", None) is not None:
                    jj = f.accessor(getattr(prim.attributes, f"JOINTS_{s}"))
                    ww = f.accessor(getattr(prim.attributes, f"WEIGHTS_{s}"))
                    if jj.max(initial=0) >= len(nodes):
                        raise file_error(f.path, f"mesh {nd.mesh} JOINTS_{s} names joint {jj.max()} "
                                                 f"of a skin with {len(nodes)}")
                    np.add.at(w, (np.arange(n)[:, None], nodes[jj]), ww)
                    s += 1
                if s == 0:
                    raise file_error(f.path, f"mesh {nd.mesh} of skinned node {nd.name or node!r} "
                                             "has no JOINTS_0/WEIGHTS_0")
                total = w.sum(1, keepdims=True)
                if (total <= 0).any():
                    raise file_error(f.path, f"mesh {nd.mesh}: {int((total <= 0).sum())} vertices "
                                             "have no skin weight")
                mats = np.stack([world[j] for j in skin.joints]) @ ibm       # [Js,4,4]
                full = np.zeros((J, 4, 4))
                full[nodes] = mats
                blend = np.einsum("vj,jab->vab", w / total, full)
                v = np.einsum("vab,vb->va", blend[:, :3, :3], pos) + blend[:, :3, 3]
            out.append((node, nd.mesh, k, v, w, faces))
    return out, skipped


def weld(vertices: np.ndarray, weights: np.ndarray, tol: float) -> np.ndarray:
    """[N] welded index of each vertex: vertices within ``tol`` (grid-rounded) whose weights agree
    to :data:`WEIGHT_TOL` share one index; indices in order of first appearance."""
    key = np.round(vertices / tol).astype(np.int64)
    wkey = np.round(weights / WEIGHT_TOL).astype(np.int64)
    _, first, inverse = np.unique(np.concatenate([key, wkey], 1), axis=0, return_index=True,
                                  return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(first)            # renumber by first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse]


def read_gltf(spec) -> tuple[Character, Layout]:
    """The character of a glTF file (see the module docstring) and where its vertices came from."""
    path, scene = split_spec(spec)
    f = GltfFile(path)
    roots = f.scene_roots(scene)
    world = world_matrices(f, roots)
    if not any(f.doc.nodes[n].skin is not None and f.doc.nodes[n].mesh is not None for n in world):
        raise file_error(path, "has no skinned mesh (no node with both a mesh and a skin)")
    skel, order = _skeleton(f, roots, world)
    prims, skipped = _primitives(f, world, {n: i for i, n in enumerate(order)})
    if skipped:
        warnings.warn(f"{path}: left out (not skinned, under no joint, or not triangles): "
                      f"{', '.join(skipped)}", Note, stacklevel=2)
    verts = np.concatenate([p[3] for p in prims]) @ Y_UP_TO_Z_UP.T
    weights = np.concatenate([p[4] for p in prims])
    sums = weights.sum(1)
    if np.abs(sums - 1).max() > 1e-3:
        warnings.warn(f"{path}: skin weights of {int((np.abs(sums - 1) > 1e-3).sum())} vertices sum to "
                      f"{sums.min():.3g}..{sums.max():.3g}; normalized to 1", Note, stacklevel=2)
    weights = weights / sums[:, None]
    offsets = np.cumsum([0] + [len(p[3]) for p in prims])
    faces = np.concatenate([p[5] + o for p, o in zip(prims, offsets)])
    if faces.size and (faces.max() >= len(verts) or faces.min() < 0):
        raise file_error(path, "a primitive's indices point past its vertices")
    diag = float(np.linalg.norm(verts.max(0) - verts.min(0)))
    welded = weld(verts, weights, WELD_TOL * max(diag, 1e-12))
    n = int(welded.max()) + 1
    first = np.full(n, len(welded))
    np.minimum.at(first, welded, np.arange(len(welded)))
    faces = welded[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    name = str(spec)
    ch = Character(name, verts[first], faces.astype(np.int32), skel, weights[first].astype(np.float32),
                   np.tile(np.eye(3), (len(skel), 1, 1)), first.astype(np.int64))
    layout = Layout([(p[0], p[1], p[2], len(p[3])) for p in prims], welded, order)
    return ch, layout


def load_gltf(spec) -> Character:
    """:func:`read_gltf`'s character."""
    return read_gltf(spec)[0]


def load_gltf_file(toml_path, spec: dict) -> Character:
    """A glTF character described by a character TOML file (``--character robot.toml``):
    ``gltf`` (path relative to the TOML file, ``#SCENE`` allowed), optional ``tpose``
    (``"ANIMATION:KEY"``: the pose at that animation's KEY-th keyframe is the T-pose that
    canonical motions start from; default the rest pose) and ``[joint_map]`` (bone ->
    canonical CMU joint, for canonical motions). Named after the TOML path."""
    import dataclasses
    toml_path = Path(toml_path)
    unknown = set(spec) - {"gltf", "tpose", "joint_map"}
    if unknown:
        raise file_error(toml_path, f"unknown key {sorted(unknown)[0]!r} (a glTF character takes "
                                    "gltf, tpose, joint_map)")
    if not isinstance(spec["gltf"], str):
        raise file_error(toml_path, "gltf must be a path string")
    gpath, scene = split_spec(spec["gltf"])
    source = str(toml_path.parent / gpath) + (f"#{scene}" if scene is not None else "")
    ch, layout = read_gltf(source)
    jm = spec.get("joint_map")
    if jm is not None:
        if not isinstance(jm, dict) or not all(isinstance(v, str) for v in jm.values()):
            raise file_error(toml_path, "joint_map must be a table of bone = \"CanonicalJoint\"")
        bad = [k for k in jm if k not in ch.skeleton.names]
        if bad:  # the canonical names are checked where motions are retargeted
            raise file_error(toml_path, f"joint_map: {bad[0]!r} is not a bone of {gpath}")
    tpose = ch.tpose
    if "tpose" in spec:
        from .gltf_anim import tpose_from_frame
        anim, _, key = str(spec["tpose"]).rpartition(":")
        if not anim or not key.isdigit():
            raise file_error(toml_path, f"tpose must be \"ANIMATION:KEY\", got {spec['tpose']!r}")
        f = GltfFile(split_spec(source)[0])
        tpose = tpose_from_frame(f, f.scene_roots(scene), ch.skeleton, layout.joints, anim, int(key))
    return dataclasses.replace(ch, name=str(toml_path), tpose=tpose, joint_map=dict(jm) if jm else None)
