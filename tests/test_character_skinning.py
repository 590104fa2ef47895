"""Linear blend skinning and normals (numpy reference vs Dr.Jit) on the procedural character."""

import numpy as np
import pytest

from aomitsuba.character.kinematics import forward_kinematics, skinning_matrices
from aomitsuba.character.procedural import build_procedural
from aomitsuba.character.skinning import lbs_drjit, lbs_numpy, skin_local, top_influences, vertex_normals
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.retarget import skin


def random_rotations(rng, shape, scale):
    """[*shape,3,3] rotations about random axes by N(0, scale) radians (Rodrigues)."""
    axis = rng.normal(size=shape + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.normal(0, scale, shape)[..., None, None]
    k = np.zeros(shape + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k



def _axis(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def world_pose(character, bone_rotations):
    """Local rotations [1,J,3,3] that turn the named bones by world rotations (others at rest)."""
    s = character.skeleton
    rot = np.tile(np.eye(3), (1, len(s), 1, 1))
    for name, rw in bone_rotations.items():
        j = s.index(name)
        rot[0, j] = s.rest_rotations[j].T @ rw @ s.rest_rotations[j]  # parent at rest
    return rot


@pytest.fixture(scope="module")
def char():
    return build_procedural()


@pytest.mark.parametrize("backend", ["numpy", "drjit"])
def test_rest_pose_reproduces_rest_mesh(char, backend):
    rot = np.tile(np.eye(3), (2, len(char.skeleton), 1, 1))
    shift = np.array([[0, 0, 0], [0.5, -1.0, 0.25]])
    verts, normals = skin_local(char, rot, shift, backend=backend)
    assert verts.dtype == np.float32 and verts.shape == (2, char.n_vertices, 3)
    assert np.abs(verts[0] - char.vertices).max() < 1e-6
    assert np.abs(verts[1] - (char.vertices + shift[1])).max() < 1e-6
    # translation leaves normals alone (up to float32 rounding of the moved positions)
    assert np.abs(normals[0] - normals[1]).max() < 1e-4


def test_one_bone_moves_only_its_subtree(char):
    s = char.skeleton
    j = s.index("LeftForeArm")
    rot = np.tile(np.eye(3), (1, len(s), 1, 1))
    rot[0, j] = _axis([1, 0, 0], 70)
    verts, _ = skin_local(char, rot)
    moved = np.linalg.norm(verts[0] - char.vertices, axis=1) > 1e-6
    subtree = s.descendants(j)
    influenced = char.weights[:, subtree].sum(1) > 0
    assert moved.any()
    assert not (moved & ~influenced).any()
    assert moved[char.weights[:, j] > 0.5].all()


def test_rigid_segments_keep_lengths(char):
    rng = np.random.default_rng(1)
    rot = random_rotations(rng, (3, len(char.skeleton)), 0.6)
    verts, _ = skin_local(char, rot, rng.normal(size=(3, 3)))
    for bone in ("LeftForeArm", "RightLeg", "Head", "LeftUpLeg"):
        rigid = np.flatnonzero(char.weights[:, char.skeleton.index(bone)] > 0.999)
        assert len(rigid) > 20, bone
        a, b = rigid[::2][:40], rigid[1::2][:40]
        n = min(len(a), len(b))
        rest = np.linalg.norm(char.vertices[a[:n]] - char.vertices[b[:n]], axis=1)
        posed = np.linalg.norm(verts[:, a[:n]] - verts[:, b[:n]], axis=2)
        assert np.abs(posed - rest).max() < 1e-5, bone


def test_numpy_and_drjit_agree(char):
    rng = np.random.default_rng(2)
    f = 5
    rot = random_rotations(rng, (f, len(char.skeleton)), 0.8)
    root = rng.normal(size=(f, 3))
    a = skinning_matrices(char.skeleton, forward_kinematics(char.skeleton, rot, root))
    ref = lbs_numpy(char.vertices, char.weights, a)
    assert np.abs(lbs_drjit(char.vertices, char.weights, a) - ref).max() < 1e-5
    v_np, n_np = skin_local(char, rot, root, backend="numpy")
    v_dr, n_dr = skin_local(char, rot, root, backend="drjit")
    assert np.abs(v_np - v_dr).max() < 1e-5
    assert np.abs(n_np - n_dr).max() < 1e-5


def test_drjit_with_many_influences_matches_reference():
    """Dense random weights (all J bones per vertex) with k >= J is exact LBS."""
    rng = np.random.default_rng(3)
    v = rng.normal(size=(300, 3))
    w = rng.random((300, 6))
    w /= w.sum(1, keepdims=True)
    a = np.tile(np.eye(4), (4, 6, 1, 1))
    a[:, :, :3, :3] = random_rotations(rng, (4, 6), 1.0)
    a[:, :, :3, 3] = rng.normal(size=(4, 6, 3))
    assert np.abs(lbs_drjit(v, w, a, k=8) - lbs_numpy(v, w, a)).max() < 1e-5
    idx, top = top_influences(w, k=2)  # truncated: the two largest, rows keep their total
    assert idx.shape == (300, 2) and np.allclose(top.sum(1), 1.0)
    assert np.all(np.take_along_axis(w, idx[:, :1], 1)[:, 0] == w.max(1))


def test_vertex_normals_of_a_sphere_are_radial():
    import trimesh
    sphere = trimesh.creation.icosphere(subdivisions=3)
    n = vertex_normals(np.asarray(sphere.vertices)[None], np.asarray(sphere.faces))
    assert np.allclose(np.linalg.norm(n[0], axis=1), 1.0, atol=1e-6)
    assert (np.einsum("ij,ij->i", n[0], sphere.vertices) > 0.99).all()
    # single-frame form
    assert np.allclose(vertex_normals(np.asarray(sphere.vertices), np.asarray(sphere.faces)), n[0])


@pytest.mark.parametrize("backend", ["numpy", "drjit"])
def test_normals_unit_and_outward(char, backend):
    rng = np.random.default_rng(4)
    rot = random_rotations(rng, (2, len(char.skeleton)), 0.3)
    verts, normals = skin_local(char, rot, backend=backend)
    assert np.allclose(np.linalg.norm(normals, axis=2), 1.0, atol=1e-5)
    for v, n in zip(verts, normals):
        assert np.einsum("ij,ij->", n, v - v.mean(0)) > 0
        t = v[char.faces]
        assert np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() > 0


def test_bad_rotation_shape_and_backend(char):
    with pytest.raises(AomitsubaError, match="expected"):
        skin_local(char, np.tile(np.eye(3), (1, 3, 1, 1)))
    with pytest.raises(AomitsubaError, match="backend"):
        skin_local(char, char.tpose[None], backend="cuda")


def test_skin_identity_motion_is_tpose_with_scaled_root(char):
    from aomitsuba.motion import Motion
    from aomitsuba.motion.retarget import leg_length
    f = 3
    m = Motion(("Hips", "LeftArm"), np.tile(np.eye(3), (f, 2, 1, 1)),
               np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.2, 0]]), 30.0, ["walk"] * f,
               np.zeros(f), np.arange(f), "test", leg_length=0.8)
    verts, normals = skin(char, m, frames=[1, 2])
    scale = leg_length(char) / 0.8
    assert np.abs(verts[0] - (char.vertices + [0.1 * scale, 0, 0])).max() < 1e-5
    assert np.abs(verts[1] - (char.vertices + [0, 0.2 * scale, 0])).max() < 1e-5
