"""The geometric measurements of the real-motion error analysis, on shapes with known answers."""

import numpy as np
import trimesh

from aomitsuba.character.inside import inside_skin
from experiments.error_analysis import contact_distance, region_adjacency


def test_region_adjacency_follows_faces():
    regions = np.array([0, 0, 1, 2])
    faces = np.array([[0, 1, 2]])        # regions 0 and 1 share a face; 2 touches nothing
    adj = region_adjacency(regions, faces)
    assert adj[0, 1] and adj[1, 0] and not adj[0, 2] and not adj[1, 2] and adj[2, 2]


def test_contact_distance_skips_own_and_adjacent_regions():
    v = np.array([[0, 0, 0], [0.001, 0, 0], [0.05, 0, 0], [1.0, 0, 0]], float)
    regions = np.array([0, 1, 2, 2])
    adj = np.eye(14, dtype=bool)
    adj[0, 1] = adj[1, 0] = True         # 0 and 1 are joined: their 1 mm does not count
    d = contact_distance(v, regions, adj)
    assert np.allclose(d, [0.05, 0.049, 0.049, 0.999])


def test_inside_skin_finds_the_vertices_of_a_box_inside_another():
    outer = trimesh.creation.box(extents=(1, 1, 1))
    inner = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    inner.apply_translation((0.1, 0, 0))
    apart = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    apart.apply_translation((3, 0, 0))
    mesh = trimesh.util.concatenate([outer, inner, apart])
    inside = inside_skin(np.asarray(mesh.vertices), np.asarray(mesh.vertex_normals), np.asarray(mesh.faces))
    n = len(outer.vertices)
    assert not inside[:n].any() and inside[n:2 * n].all() and not inside[2 * n:].any()
