"""Writing posed meshes: Wavefront OBJ (text) and binary PLY, atomically (temp file + rename)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import atomic
from ..errors import AomitsubaError

FORMATS = (".obj", ".ply")


def obj_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    """OBJ text of [V,3] vertices, [T,3] 0-based faces and optional [V,3] normals."""
    lines = ["# aomitsuba posed mesh: metres, Z up"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(vertices, np.float64)]
    if normals is not None:
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(normals, np.float64)]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in np.asarray(faces, np.int64) + 1]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in np.asarray(faces, np.int64) + 1]
    return ("\n".join(lines) + "\n").encode()


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY of [V,3] vertices (float32), [T,3] faces, optional [V,3] normals."""
    v = np.asarray(vertices, np.float32)
    f = np.asarray(faces, np.int32)
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    vdata = v if normals is None else np.concatenate([v, np.asarray(normals, np.float32)], 1)
    header = ["ply", "format binary_little_endian 1.0", "comment aomitsuba posed mesh: metres, Z up",
              f"element vertex {len(v)}", *[f"property float {p}" for p in props],
              f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    fdata = np.zeros(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    fdata["n"], fdata["idx"] = 3, f
    return ("\n".join(header) + "\n").encode() + vdata.astype("<f4").tobytes() + fdata.tobytes()


def write_mesh(path, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> Path:
    """Write a triangle mesh as ``.obj`` or ``.ply`` (chosen by the suffix), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise AomitsubaError(f"{path}: unsupported mesh format {suffix!r} (use .obj or .ply)")
    data = (obj_bytes if suffix == ".obj" else ply_bytes)(vertices, faces, normals)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(path, data)
    return path
