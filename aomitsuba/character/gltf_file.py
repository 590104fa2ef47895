"""Reading a glTF 2.0 file (``.glb`` or ``.gltf``) with pygltflib: the document, its buffers and
decoded accessors, its scenes and the node graph's rest transforms.

- ``"model.glb#SCENE"`` names a scene by index or name (:func:`split_spec`); a file with more
  than one scene needs it. Files whose geometry needs a compression extension
  (:data:`UNREADABLE`) are refused, as is anything pygltflib cannot parse (one line).
- :meth:`GltfFile.accessor` decodes an accessor to [count, n] (sparse accessors applied,
  normalized integers as floats, MAT4 as [count,4,4] row-major).
- Untrusted files are read bounded: the file is a regular file; a buffer ``uri`` is a
  ``data:`` URI or a relative path to a regular file inside the glTF file's folder (no absolute
  paths, ``..``, devices or FIFOs), at least ``byteLength`` long, of which ``byteLength`` bytes
  are read; every accessor lies inside its bufferView and every bufferView inside its buffer
  (checked before anything is allocated); an accessor without a bufferView (zeros) declares
  at most :func:`aomitsuba.bounded.max_bytes`; the node graph is a forest (child indices in
  range, one parent each, no cycle).
- :func:`world_matrices`: every node's world matrix below the scene's roots, in glTF's Y-up
  axes (:data:`Y_UP_TO_Z_UP`, ``(x, y, z)_gltf -> (x, -z, y)``, and its 4x4 form
  :data:`Y_UP_TO_Z_UP4` turn them into the project's Z up).

Shared by the character loader (:mod:`.gltf`), animation sampling (:mod:`.gltf_anim`), the
motion importer (:mod:`aomitsuba.motion.gltf`) and ``export --into``.
"""

from __future__ import annotations

import base64
import binascii
import urllib.parse
import warnings
from pathlib import Path

import numpy as np
import pygltflib as g

from ..bounded import max_bytes, regular_file
from ..errors import AomitsubaError, file_error
from .kinematics import quat_matrix

Y_UP_TO_Z_UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)  # (x,y,z) -> (x,-z,y)
Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T  # (x,y,z) -> (x,z,-y): what the exporters write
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
        regular_file(self.path, "glTF file")   # not a FIFO or device (pygltflib would hang on it)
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
        self._check_nodes()
        self._check_references()

    def _check_nodes(self) -> None:
        """The node graph must be a forest: children in range, one parent each, no cycle."""
        nodes = self.doc.nodes or []
        seen: dict[int, int] = {}
        for p, node in enumerate(nodes):
            for c in node.children or []:
                if not isinstance(c, int) or isinstance(c, bool) or not 0 <= c < len(nodes):
                    raise file_error(self.path, f"node {p} has child {c!r}, not a node of the {len(nodes)}")
                if c == p or c in seen:
                    raise file_error(self.path, f"node {c} has two parents ({seen.get(c, p)} and {p}) "
                                                "or is its own child: the node graph must be a tree")
                seen[c] = p
        for start in range(len(nodes)):   # one parent each: a cycle is a parent chain that comes back
            n, steps = start, 0
            while n in seen:
                n, steps = seen[n], steps + 1
                if steps > len(nodes):
                    raise file_error(self.path, f"node {start} is its own ancestor: the node graph has a cycle")
        for s, scene in enumerate(self.doc.scenes or []):
            for r in scene.nodes or []:
                if not isinstance(r, int) or isinstance(r, bool) or not 0 <= r < len(nodes):
                    raise file_error(self.path, f"scene {s} names node {r!r}, not a node of the {len(nodes)}")

    def _check_references(self) -> None:
        """Every index the document holds names an existing object of the right kind, and a
        primitive's attributes agree on their vertex count (before anything is decoded)."""
        d = self.doc
        n_acc, n_nodes = len(d.accessors or []), len(d.nodes or [])

        def index(value, count, what, optional=True):
            if value is None and optional:
                return
            if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < count:
                raise file_error(self.path, f"{what} is {value!r}, not an index below {count}")
        for i, a in enumerate(d.accessors or []):   # (component types are checked when decoded)
            index(a.bufferView, len(d.bufferViews or []), f"accessor {i}'s bufferView")
        for i, v in enumerate(d.bufferViews or []):
            index(v.buffer, len(d.buffers or []), f"bufferView {i}'s buffer", optional=False)
        for i, n in enumerate(d.nodes or []):
            index(n.mesh, len(d.meshes or []), f"node {i}'s mesh")
            index(n.skin, len(d.skins or []), f"node {i}'s skin")
        for i, s in enumerate(d.skins or []):
            if not isinstance(s.joints, list) or not s.joints or len(set(map(repr, s.joints))) != len(s.joints):
                raise file_error(self.path, f"skin {i}'s joints must be a non-empty list of distinct nodes")
            for j in s.joints:
                index(j, n_nodes, f"a joint of skin {i}", optional=False)
            index(s.inverseBindMatrices, n_acc, f"skin {i}'s inverseBindMatrices")
            index(s.skeleton, n_nodes, f"skin {i}'s skeleton")
            if s.inverseBindMatrices is not None and d.accessors[s.inverseBindMatrices].count != len(s.joints):
                raise file_error(self.path, f"skin {i} has {len(s.joints)} joints but "
                                            f"{d.accessors[s.inverseBindMatrices].count} inverse bind matrices")
        for i, m in enumerate(d.meshes or []):
            if not isinstance(m.primitives, list) or not m.primitives:
                raise file_error(self.path, f"mesh {i} has no primitives")
            for k, p in enumerate(m.primitives):
                if not isinstance(p, g.Primitive) or p.attributes is None:
                    raise file_error(self.path, f"mesh {i} primitive {k} is not a primitive")
                attrs = {name: a for name, a in vars(p.attributes).items() if a is not None}
                for name, a in attrs.items():
                    index(a, n_acc, f"mesh {i} primitive {k}'s {name}", optional=False)
                index(p.indices, n_acc, f"mesh {i} primitive {k}'s indices")
                counts = {d.accessors[a].count for a in attrs.values()}
                if len(counts) > 1:
                    raise file_error(self.path, f"mesh {i} primitive {k}'s attributes disagree on the vertex "
                                                f"count ({', '.join(f'{n} {d.accessors[a].count}' for n, a in attrs.items())})")

    def _external(self, i: int, uri: str, length: int) -> bytes:
        """The first ``length`` bytes of buffer ``i``'s external file ``uri`` (checked: relative,
        inside the glTF file's folder, a regular file at least that long)."""
        rel = urllib.parse.unquote(uri)
        p = Path(rel)
        if "://" in uri or p.is_absolute() or ".." in p.parts or rel.startswith(("/", "\\")) \
                or (len(rel) > 1 and rel[1] == ":"):
            raise file_error(self.path, f"buffer {i} uri {uri!r} must be a relative path inside "
                                        f"{self.path.parent} (no absolute path, URL or '..')")
        full = self.path.parent / p
        folder = self.path.parent.resolve()
        if folder not in full.resolve().parents:
            raise file_error(self.path, f"buffer {i} uri {uri!r} leads outside {self.path.parent}")
        size = regular_file(full, f"buffer {i} file")
        if size < length:
            raise file_error(full, f"holds {size:,} bytes; buffer {i} of {self.path.name} declares {length:,}")
        with open(full, "rb") as fh:
            return fh.read(length)

    def buffer(self, i: int) -> bytes:
        """Buffer ``i``'s bytes (exactly its ``byteLength``; the GLB chunk may pad); one-line
        errors for a missing, short, unsafe or oversized buffer."""
        if i not in self._buffers:
            buffers = self.doc.buffers or []
            if not isinstance(i, int) or not 0 <= i < len(buffers):
                raise file_error(self.path, f"buffer {i!r} does not exist (the file has {len(buffers)})")
            b = buffers[i]
            length = b.byteLength
            if not isinstance(length, int) or isinstance(length, bool) or not 0 <= length <= max_bytes():
                raise file_error(self.path, f"buffer {i} declares byteLength {length!r}, not in "
                                            f"[0, {max_bytes():,}]")
            uri = b.uri
            if uri is None:
                data = self.doc.binary_blob() or b""
            elif not isinstance(uri, str):
                raise file_error(self.path, f"buffer {i} uri must be a string, got {uri!r}")
            elif uri.startswith("data:"):
                text = uri.split(",", 1)[1] if "," in uri else ""
                if len(text) > 4 * (length // 3 + 2) + 4:
                    raise file_error(self.path, f"buffer {i}'s data URI is longer than its byteLength {length:,}")
                try:
                    data = base64.b64decode(text)
                except (binascii.Error, ValueError) as e:
                    raise file_error(self.path, f"buffer {i}'s data URI is not base64 ({e})") from None
            else:
                data = self._external(i, uri, length)
            if len(data) < length:
                raise file_error(self.path, f"buffer {i} holds {len(data):,} bytes, declares {length:,}")
            self._buffers[i] = data[:length]
        return self._buffers[i]

    def _view(self, index, what: str):
        """bufferView ``index`` (checked: inside its buffer) and its buffer's bytes."""
        views = self.doc.bufferViews or []
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(views):
            raise ValueError(f"{what} names bufferView {index!r} (the file has {len(views)})")
        bv = views[index]
        raw = self.buffer(bv.buffer)
        off, length = bv.byteOffset or 0, bv.byteLength
        if not all(isinstance(x, int) and x >= 0 for x in (off, length)) or off + length > len(raw):
            raise ValueError(f"bufferView {index} (offset {off!r}, length {length!r}) lies outside its "
                             f"buffer of {len(raw):,} bytes")
        return bv, raw

    def _check_accessor(self, acc, dtype, n: int) -> None:
        """Before anything is allocated: a plausible count, the data inside its bufferView."""
        count = acc.count
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise ValueError(f"count {count!r} is not a non-negative integer")
        elem = dtype.itemsize * n
        if acc.bufferView is None:
            if count * elem > max_bytes():
                raise ValueError(f"count {count:,} without a bufferView declares {count * elem:,} bytes of "
                                 f"zeros, over the limit of {max_bytes():,}")
        else:
            bv, _ = self._view(acc.bufferView, "the accessor")
            stride = bv.byteStride or elem
            off = acc.byteOffset or 0
            if not (isinstance(stride, int) and stride >= elem and isinstance(off, int) and off >= 0):
                raise ValueError(f"byteStride {bv.byteStride!r} / byteOffset {acc.byteOffset!r} are not valid")
            end = off + (stride * (count - 1) + elem if count else 0)
            if end > bv.byteLength:
                raise ValueError(f"{count:,} elements of {elem} bytes (stride {stride}) from offset {off} "
                                 f"need {end:,} bytes; its bufferView has {bv.byteLength:,}")
        if acc.sparse is not None:
            s = acc.sparse
            if not isinstance(s.count, int) or not 0 < s.count <= count:
                raise ValueError(f"sparse count {s.count!r} is not in [1, {count}]")
            for part, size in ((s.indices, np.dtype(_DTYPES[s.indices.componentType]).itemsize),
                               (s.values, elem)):
                bv, _ = self._view(part.bufferView, "the sparse accessor")
                if (part.byteOffset or 0) + s.count * size > bv.byteLength:
                    raise ValueError(f"sparse data of {s.count} elements lies outside bufferView {part.bufferView}")

    def accessor(self, i: int) -> np.ndarray:
        """Accessor ``i`` as [count, n] (normalized integers as floats in [0,1]/[-1,1];
        MAT4 as [count,4,4] row-major, i.e. transposed from glTF's column-major). Float data
        must be finite (NaN positions, weights, key times or matrices are one-line errors)."""
        try:
            if not isinstance(i, int) or isinstance(i, bool) or i < 0:
                raise IndexError(f"accessor index {i!r}")
            acc = self.doc.accessors[i]
            dtype = np.dtype(_DTYPES[acc.componentType]).newbyteorder("<")
            n = _WIDTH[acc.type]
            self._check_accessor(acc, dtype, n)
            out = np.zeros((acc.count, n), dtype)
            if acc.bufferView is not None:
                bv, raw = self._view(acc.bufferView, "the accessor")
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
        except AomitsubaError:
            raise
        except Exception as e:
            raise file_error(self.path, f"accessor {i} cannot be read ({type(e).__name__}: {e})") from None
        if dtype.kind == "f" and not np.isfinite(out).all():   # glTF 2.0 forbids them
            raise file_error(self.path, f"accessor {i} holds NaN or infinite values")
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
