"""The CC0 MakeHuman (mpfb2 hm08) body with its 31-bone ``cmu_mb`` rig.

Files come from the cache filled by :func:`aomitsuba.character.assets.fetch_assets`:

- ``3dobjs/base.obj``: decimetres, Y up, facing +Z. Only the ``body`` group is used (the
  rest are helper and proxy geometry); its vertices keep their ascending OBJ order
  (``Character.source_indices``) and quads are split into two triangles.
- ``rigs/standard/rig.cmu_mb.json``: bone heads/tails (metres, Z up), parent and roll.
- ``rigs/standard/weights.cmu_mb.json``: per bone, ``[obj_vertex_index, weight]`` pairs.
- ``poses/cmu_mb_fk/t-pose.json``: Euler XYZ angles (``R = Rz Ry Rx``) of bones in their
  own rest frames that turn the A-shaped bind pose into a T-pose.

Coordinates: ``(x, y, z)_rig = 0.1 (x, -z, y)_obj`` (a proper rotation, so winding is kept).
"""

from __future__ import annotations

import io
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..bounded import open_regular
from ..errors import AomitsubaError, file_error
from ..tomlfile import read_json, read_toml
from . import Character
from .assets import asset_path
from .gltf import load_gltf_file
from .skeleton import Skeleton

OBJ = "3dobjs/base.obj"
RIG = "rigs/standard/rig.cmu_mb.json"
WEIGHTS = "rigs/standard/weights.cmu_mb.json"
TPOSE = "poses/cmu_mb_fk/t-pose.json"
BODY_GROUP = "body"


def read_obj_group(path: Path, group: str) -> tuple[np.ndarray, np.ndarray]:
    """All vertices of an OBJ and the faces of one group, triangulated.

    Returns:
        vertices [N,3] float64 (every ``v`` of the file, file order),
        faces [T,3] int64 (0-based indices into ``vertices``; polygons fanned from their first corner).
    """
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    current, seen_group = None, False
    with io.TextIOWrapper(open_regular(path, "mesh (.obj) file"), encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            key = parts[0]
            if key == "v":
                try:
                    verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
                except (IndexError, ValueError):
                    raise file_error(path, f"bad vertex {line.strip()!r} (need 3 numbers)", lineno)
            elif key == "g":
                current = " ".join(parts[1:])
                seen_group |= current == group
            elif key == "f" and current == group:
                if len(parts) < 4:
                    raise file_error(path, f"face with fewer than 3 corners: {line.strip()!r}", lineno)
                idx = []
                for tok in parts[1:]:
                    try:
                        i = int(tok.split("/", 1)[0])
                    except ValueError:
                        raise file_error(path, f"bad face index {tok!r}", lineno)
                    i = i - 1 if i > 0 else len(verts) + i  # OBJ: 1-based, negative = relative
                    if not 0 <= i < len(verts):
                        raise file_error(path, f"face index {tok!r} out of range "
                                               f"({len(verts)} vertices so far)", lineno)
                    idx.append(i)
                faces.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
    if not seen_group or not faces:
        raise file_error(path, f"no faces in group {group!r}")
    return np.asarray(verts, np.float64), np.asarray(faces, np.int64)


def _read_json(path: Path):
    return read_json(path, "MakeHuman JSON file")


def read_rig(path: Path) -> Skeleton:
    """Skeleton from an mpfb2 rig JSON; bones reordered so that parents come first (DFS)."""
    rig = _read_json(path)
    try:
        names = list(rig)
        parent = {n: rig[n]["parent"] or None for n in names}
        head = {n: [float(x) for x in rig[n]["head"]["default_position"]] for n in names}
        tail = {n: [float(x) for x in rig[n]["tail"]["default_position"]] for n in names}
        roll = {n: float(rig[n]["roll"]) for n in names}
    except (KeyError, TypeError, ValueError) as e:
        raise file_error(path, f"bone entry lacks a valid field ({e!r})")
    for n, p in parent.items():
        if p is not None and p not in parent:
            raise file_error(path, f"bone {n!r} has unknown parent {p!r}")
        if len(head[n]) != 3 or len(tail[n]) != 3:
            raise file_error(path, f"bone {n!r}: head and tail need 3 coordinates")
    order: list[str] = []

    def visit(n):
        order.append(n)
        for c in names:
            if parent[c] == n:
                visit(c)

    for n in names:
        if parent[n] is None:
            visit(n)
    if len(order) != len(names):
        raise file_error(path, "bone hierarchy has a cycle")
    parents = [-1 if parent[n] is None else order.index(parent[n]) for n in order]
    return Skeleton.from_head_tail_roll(order, parents, [head[n] for n in order],
                                        [tail[n] for n in order], [roll[n] for n in order])


def read_weights(path: Path, bone_names, source_indices: np.ndarray, n_source: int) -> np.ndarray:
    """[V,J] float32 weights, rows renormalized to sum 1, for the OBJ vertices ``source_indices``."""
    data = _read_json(path)
    try:
        table = data["weights"]
        items = list(table.items())
    except (KeyError, TypeError, AttributeError):
        raise file_error(path, "no 'weights' table")
    remap = np.full(n_source, -1, np.int64)
    remap[source_indices] = np.arange(len(source_indices))
    w = np.zeros((len(source_indices), len(bone_names)), np.float64)
    col = {n: j for j, n in enumerate(bone_names)}
    for bone, pairs in items:
        if bone not in col:
            raise file_error(path, f"weights for unknown bone {bone!r}")
        try:
            arr = np.asarray(pairs, np.float64).reshape(-1, 2)
        except (ValueError, TypeError):
            raise file_error(path, f"bone {bone!r}: weights are not [vertex, weight] pairs")
        vi = arr[:, 0].astype(np.int64)
        if (vi < 0).any() or (vi >= n_source).any() or (arr[:, 1] < 0).any():
            raise file_error(path, f"bone {bone!r}: vertex index out of range or negative weight")
        rows = remap[vi]
        keep = rows >= 0
        np.add.at(w[:, col[bone]], rows[keep], arr[keep, 1])
    total = w.sum(1)
    if (total <= 0).any():
        bad = int(source_indices[np.argmax(total <= 0)])
        raise file_error(path, f"OBJ vertex {bad} has no skin weight")
    return (w / total[:, None]).astype(np.float32)


def euler_xyz(angles: np.ndarray) -> np.ndarray:
    """[...,3] Euler XYZ angles (radians) -> [...,3,3] rotations ``Rz @ Ry @ Rx``."""
    a = np.asarray(angles, np.float64)
    cx, cy, cz = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sx, sy, sz = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    r = np.empty(a.shape[:-1] + (3, 3))
    r[..., 0, 0] = cz * cy
    r[..., 0, 1] = cz * sy * sx - sz * cx
    r[..., 0, 2] = cz * sy * cx + sz * sx
    r[..., 1, 0] = sz * cy
    r[..., 1, 1] = sz * sy * sx + cz * cx
    r[..., 1, 2] = sz * sy * cx - cz * sx
    r[..., 2, 0] = -sy
    r[..., 2, 1] = cy * sx
    r[..., 2, 2] = cy * cx
    return r


def read_pose(path: Path, bone_names) -> np.ndarray:
    """[J,3,3] local bone rotations from an mpfb2 pose JSON (identity for bones not listed)."""
    data = _read_json(path)
    out = np.tile(np.eye(3), (len(bone_names), 1, 1))
    try:
        items = list(data["bone_rotations"].items())
    except (KeyError, TypeError, AttributeError):
        raise file_error(path, "no 'bone_rotations' table")
    for bone, angles in items:
        if bone not in bone_names:
            raise file_error(path, f"rotation for unknown bone {bone!r}")
        try:
            a = np.asarray(angles, np.float64).reshape(3)
        except (ValueError, TypeError):
            raise file_error(path, f"bone {bone!r}: rotation is not 3 Euler angles")
        out[bone_names.index(bone)] = euler_xyz(a)
    return out


def _parse(paths: dict[str, Path], group: str = BODY_GROUP) -> dict[str, np.ndarray]:
    obj_verts, faces = read_obj_group(paths[OBJ], group)
    source = np.unique(faces)
    remap = np.full(len(obj_verts), -1, np.int64)
    remap[source] = np.arange(len(source))
    v = obj_verts[source]
    vertices = 0.1 * np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    skel = read_rig(paths[RIG])
    weights = read_weights(paths[WEIGHTS], skel.names, source, len(obj_verts))
    tpose = read_pose(paths[TPOSE], skel.names) if paths.get(TPOSE) else np.tile(np.eye(3), (len(skel), 1, 1))
    return {"vertices": vertices, "faces": remap[faces].astype(np.int32), "weights": weights,
            "tpose": tpose, "source_indices": source, "names": np.asarray(skel.names),
            "parents": skel.parents, "heads": skel.heads, "tails": skel.tails,
            "rest_rotations": skel.rest_rotations}


def _character(name: str, data: dict[str, np.ndarray]) -> Character:
    for a in data.values():
        a.flags.writeable = False  # shared between callers
    skel = Skeleton(tuple(str(n) for n in data["names"]), data["parents"], data["heads"],
                    data["tails"], data["rest_rotations"])
    return Character(name, data["vertices"], data["faces"], skel, data["weights"],
                     data["tpose"], data["source_indices"])


@lru_cache(maxsize=1)
def _load(key: tuple) -> Character:
    return _character("makehuman", _parse({name: asset_path(name) for name in (OBJ, RIG, WEIGHTS, TPOSE)}))


def load_character_file(path) -> Character:
    """A user's character described by a TOML file in the MakeHuman formats.

    Keys (paths relative to the TOML file): ``obj`` (decimetres, Y up, like MakeHuman's
    ``base.obj``), ``group`` (OBJ group of the skin, default "body"), ``rig`` (MakeHuman rig
    JSON: bones with parent, head/tail ``default_position`` in metres Z up, roll), ``weights``
    (MakeHuman weights JSON), optional ``tpose`` (MakeHuman pose JSON; default: the bind pose is
    the T-pose). The character's name is the TOML path, so datasets and models find it again.
    A file with a ``gltf`` key describes a glTF character instead
    (:func:`aomitsuba.character.gltf.load_gltf_file`).
    """
    path = Path(path)
    spec = read_toml(path, what="character file")
    if "gltf" in spec:  # a skinned glTF with its T-pose and joint map
        return load_gltf_file(path, spec)
    missing = [k for k in ("obj", "rig", "weights") if k not in spec]
    if missing:
        raise file_error(path, f"character file lacks {', '.join(missing)}")
    for key in ("obj", "rig", "weights", "tpose", "group"):
        if key in spec and not isinstance(spec[key], str):
            raise file_error(path, f"{key} must be a string (a path or a name), got {spec[key]!r}")
    paths = {OBJ: path.parent / spec["obj"], RIG: path.parent / spec["rig"],
             WEIGHTS: path.parent / spec["weights"]}
    if "tpose" in spec:
        paths[TPOSE] = path.parent / spec["tpose"]
    for p in paths.values():
        if not p.exists():
            raise file_error(path, f"{p}: no such file")
    try:
        return _character(str(path), _parse(paths, spec.get("group", BODY_GROUP)))
    except ValueError as e:
        raise AomitsubaError(f"{paths[RIG]}: {e}")


def load_makehuman() -> Character:
    """The MakeHuman body (13,380 vertices, 26,756 triangles, 31 bones) from the asset cache.

    Raises AomitsubaError when the assets are missing (run ``aomitsuba assets fetch``) or a
    file is malformed (names the file and line). Arrays are read-only and shared between calls.
    """
    paths = {name: asset_path(name) for name in (OBJ, RIG, WEIGHTS, TPOSE)}
    key = tuple((str(p), p.stat().st_mtime_ns) for p in paths.values())
    try:
        return _load(key)  # parsing takes ~0.3 s; keep one copy per process
    except ValueError as e:  # e.g. Skeleton's parent-order check
        raise AomitsubaError(f"{paths[RIG]}: {e}")
