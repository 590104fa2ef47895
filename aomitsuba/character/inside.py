"""Inside test of a posed skin: which vertices lie inside the (closed) skin surface.

Used to measure interpenetration of retargeted motion (a hanging hand inside the thigh of a
character wider than the actor) and by :mod:`aomitsuba.motion.clearance` to keep the arms out
of the body. Ray parity (trimesh's ``contains``; Embree where installed) on the posed mesh,
with each point nudged 1 mm along its normal so a vertex is not tested on its own surface.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

#: metres a vertex is moved along its normal before the inside test
NUDGE = 1e-3


def inside_skin(vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray,
                which: np.ndarray | None = None) -> np.ndarray:
    """Inside flags of skin vertices.

    Args:
        vertices: [V,3] posed positions; normals: [V,3] unit normals; faces: [T,3] int.
        which: optional [N] int vertex indices to test (default all).
    Returns:
        [V] bool (or [N] for ``which``): the vertex, nudged :data:`NUDGE` along its normal,
        is inside the skin by ray parity.
    """
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    idx = slice(None) if which is None else which
    return mesh.contains(vertices[idx] + NUDGE * normals[idx])


def entered_part(vertices: np.ndarray, regions: np.ndarray, points: np.ndarray, part: int) -> np.ndarray:
    """[N] the region of the nearest vertex not of ``part`` for each of ``points`` [N,3]
    (``vertices`` [V,3], ``regions`` [V] int): the part a point inside the skin has entered."""
    foreign = np.flatnonzero(regions != part)
    _, i = cKDTree(vertices[foreign]).query(points)
    return regions[foreign][i]
