"""Reading a glTF 2.0 file (``.glb`` or ``.gltf``) with pygltflib: the document, its buffers and
decoded accessors, its scenes and the node graph's rest transforms.

- ``"model.glb#SCENE"`` names a scene by index or name (:func:`split_spec`); a file with more
  than one scene needs it. Files whose geometry needs a compression extension
  (:data:`UNREADABLE`) are refused, as is anything pygltflib cannot parse (one line).
- :meth:`GltfFile.accessor` decodes an accessor to [count, n] (sparse accessors applied,
  normalized integers as floats, MAT4 as [count,4,4] row-major).
- :func:`world_matrices`: every node's world matrix below the scene's roots, in glTF's Y-up
  axes (:data:`Y_UP_TO_Z_UP`, ``(x, y, z)_gltf -> (x, -z, y)``, and its 4x4 form
  :data:`Y_UP_TO_Z_UP4` turn them into the project's Z up).

Shared by the character loader (:mod:`.gltf`), animation sampling (:mod:`.gltf_anim`), the
motion importer (:mod:`aomitsuba.motion.gltf`) and ``export --into``.
"""

from __future__ import annotations

import base64
import warnings
from pathlib import Path

import numpy as np
import pygltflib as g

from ..errors import file_error
from .kinematics import quat_matrix

Y_UP_TO_Z_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)  # (x,y,z) -> (x,-z,y)
Y_UP_TO_Z_UP4 = np.eye(4)
Y_UP_TO_Z_UP4[:3, :3] = Y_UP_TO_Z_UP
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
UNREADABLE = ("KHR_draco_mesh_compression", "EXT_meshopt_compression")  # compressed geometry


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
