"""The built-in procedural character: one closed surface, CMU bones, smooth weights, foldable."""

import time

import numpy as np
import pytest

from aomitsuba.character import load_character, procedural
from aomitsuba.character.skinning import skin_local

REQUIRED = ["Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head", "LHipJoint", "RHipJoint",
            *[f"{s}{b}" for s in ("Left", "Right") for b in
              ("UpLeg", "Leg", "Foot", "ToeBase", "Shoulder", "Arm", "ForeArm", "Hand")]]


@pytest.fixture(scope="module")
def char():
    return load_character("procedural")


def test_surface_is_one_closed_manifold(char):
    import trimesh
    assert 2000 <= char.n_vertices <= 5000
    m = trimesh.Trimesh(char.vertices, char.faces, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert len(m.split(only_watertight=False)) == 1
    assert m.euler_number == 2  # a sphere's topology: no handles (fused limbs would add some)
    assert m.volume > 0.03  # outward, counter-clockwise faces
    assert (m.area_faces > 0).all()


def test_proportions_and_orientation(char):
    v, s = char.vertices, char.skeleton
    assert 1.6 < np.ptp(v[:, 2]) < 1.85
    assert abs(v[:, 2].min()) < 0.01  # standing on z = 0
    assert s.heads[s.index("LeftHand"), 0] > 0.5 > -0.5 > s.heads[s.index("RightHand"), 0]  # left at +X
    toe = s.tails[s.index("LeftToeBase")] - s.heads[s.index("LeftFoot")]
    assert toe[1] < -0.1  # facing -Y
    # T-pose bind: arms horizontal, tpose identity
    arm = s.tails[s.index("LeftHand")] - s.heads[s.index("LeftArm")]
    assert abs(arm[2]) < 1e-9
    assert np.allclose(char.tpose, np.eye(3))


def test_bones(char):
    s = char.skeleton
    assert set(REQUIRED) <= set(s.names)
    assert all(p < j for j, p in enumerate(s.parents))
    parent = {n: (s.names[p] if p >= 0 else None) for n, p in zip(s.names, s.parents)}
    assert parent["LeftArm"] == "LeftShoulder" and parent["LeftShoulder"] == "Spine1"
    assert parent["RightUpLeg"] == "RHipJoint" and parent["Head"] == "Neck1" and parent["Hips"] is None
    # each bone's rest frame is Blender's: y axis along head -> tail
    y = s.rest_rotations[:, :, 1]
    d = s.tails - s.heads
    assert np.allclose(y, d / np.linalg.norm(d, axis=1, keepdims=True))


def test_weights_smooth_and_sparse(char):
    w, f = char.weights, char.faces
    assert np.allclose(w.sum(1), 1.0, atol=1e-6) and (w >= 0).all()
    assert (w > 0).sum(1).max() <= procedural.INFLUENCES
    # smooth: across an edge the weights change (L1) much less than a hard switch's 2
    jump = np.abs(w[f[:, 0]] - w[f[:, 1]]).sum(1)
    assert np.percentile(jump, 99) < 0.6 and jump.max() < 1.0
    # the legs share skin only at the crotch: one knee never drags the other
    left, right = char.skeleton.index("LeftUpLeg"), char.skeleton.index("RightUpLeg")
    shared = (w[:, left] > 0) & (w[:, right] > 0)
    assert shared.any() and char.vertices[shared, 2].min() > 0.7


def test_deterministic():
    a, b = procedural._build.__wrapped__(), procedural._build.__wrapped__()
    assert a.content_hash == b.content_hash
    for key in ("vertices", "faces", "weights"):
        assert getattr(a, key).tobytes() == getattr(b, key).tobytes()


def test_fast():
    t = time.perf_counter()
    procedural._build.__wrapped__()
    assert time.perf_counter() - t < 5.0  # ~0.3 s alone; generous on a loaded 2-core machine


def _min_distance(a, b):
    from scipy.spatial import cKDTree
    return cKDTree(b).query(a)[0].min()


def _turn(char, name, axis, degrees):
    s = char.skeleton
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.radians(degrees)
    rw = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
    j = s.index(name)
    rot = np.tile(np.eye(3), (1, len(s), 1, 1))
    rot[0, j] = s.rest_rotations[j].T @ rw @ s.rest_rotations[j]
    return skin_local(char, rot)[0][0]


def test_limbs_fold_onto_the_body(char):
    """Arm down brings the upper arm against the chest; a bent knee brings calf to thigh."""
    w, s = char.weights, char.skeleton
    upper_arm = w[:, s.index("LeftArm")] > 0.9
    arm = [s.index(n) for n in ("LeftArm", "LeftForeArm", "LeftHand")]
    x, z = char.vertices[:, 0], char.vertices[:, 2]
    chest = (w[:, arm].sum(1) == 0) & (x < 0.15) & (z > 1.0)  # torso skin the arm can't drag
    assert _min_distance(char.vertices[upper_arm], char.vertices[chest]) > 0.1  # apart at rest
    v = _turn(char, "LeftArm", [0, 1, 0], 85)  # +X arm turns down to -Z
    assert _min_distance(v[upper_arm], v[chest]) < 0.03
    calf = w[:, s.index("LeftLeg")] > 0.9
    thigh = w[:, s.index("LeftUpLeg")] > 0.9
    rest_gap = _min_distance(char.vertices[calf], char.vertices[thigh])
    v = _turn(char, "LeftLeg", [1, 0, 0], 140)  # knee bend: shin swings back (+Y)
    assert _min_distance(v[calf], v[thigh]) < 0.03 < rest_gap


def test_a_recorded_character_with_another_hash_is_refused():
    """Datasets and models record their character's content hash; loading it back checks it."""
    import pytest

    from aomitsuba.character import load_character, load_recorded_character
    from aomitsuba.errors import AomitsubaError
    ch = load_character("procedural")
    assert load_recorded_character("procedural", ch.content_hash, "ds.zarr").content_hash == ch.content_hash
    assert load_recorded_character("procedural", None, "old.zarr").n_vertices == ch.n_vertices
    with pytest.raises(AomitsubaError, match=r"ds\.zarr: character 'procedural' here .* not the one baked"):
        load_recorded_character("procedural", "beef", "ds.zarr")
