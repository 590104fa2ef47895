import numpy as np
import pytest
from motion_cmu import UNIT, bvh_from_character, character_from_bvh, cmu_bvh, standing_frame

from aomitsuba.character.kinematics import forward_kinematics
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from aomitsuba.motion.bvh import Y_UP_TO_Z_UP, Bvh
from aomitsuba.motion.jointmap import LIMB_BONES
from aomitsuba.motion.retarget import leg_length, local_rotations, root_translation, tpose_rotations
from aomitsuba.motion.rotation import axis_rotation, minimal_rotation
from aomitsuba.motion.transfer import bvh_to_motion

C = Y_UP_TO_Z_UP


def _with_frames(frames):
    b = cmu_bvh()
    return Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time, b.end_sites, b.path)


def _standing_tpose_bvh():
    """All rotations zero, the Hips at standing height (the zero pose's feet on y = 0)."""
    b = cmu_bvh()
    frames = b.frames.copy()
    frames[0, 1] = -b.rest_points()[:, 1].min()
    return _with_frames(frames)


@pytest.fixture(scope="module", params=["test-rig", "test-rig-apose", "procedural", "makehuman"])
def character(request):
    """Hand-made rigs from the BVH (bind = T-pose, and an A-pose bind), plus the real ones
    where they are available (MakeHuman needs `aomitsuba assets fetch`)."""
    if request.param.startswith("test-rig"):
        return character_from_bvh(cmu_bvh(), a_pose=request.param.endswith("apose"))
    from aomitsuba.character import load_character
    try:
        return load_character(request.param)
    except (AomitsubaError, ImportError) as e:
        pytest.skip(f"{request.param} not available: {e}")


def _angle(a, b):
    """[...] angle (radians) between vectors a, b [...,3] (atan2: accurate near 0)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _true_tpose_bvh(character):
    """A BVH whose zero pose is the character's T-pose, the Hips at standing height."""
    if character.name == "test-cmu":
        return _standing_tpose_bvh()
    b = bvh_from_character(character)
    frames = b.frames.copy()
    frames[0, 1] = -b.rest_points()[:, 1].min()
    return Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time, b.end_sites, b.path)


def test_tpose_bvh_gives_the_characters_tpose(character):
    m = bvh_to_motion(_true_tpose_bvh(character))
    assert m.rest_directions is not None
    rot, trans = local_rotations(character, m), root_translation(character, m)
    got = forward_kinematics(character.skeleton, rot, trans)
    want = forward_kinematics(character.skeleton, character.tpose[None])
    assert np.abs(got - want).max() < 1e-6


def test_rest_directions_of_a_tpose_bvh_are_the_rig_bone_directions(character):
    """The child rule picks the bone the rig uses at forks (Spine1 -> Neck, not a shoulder;
    a hand -> its finger base, not the thumb): for a BVH built from the rig's T-pose every
    defined rest direction is that rig bone's T-pose direction, and only the root is NaN."""
    m = bvh_to_motion(_true_tpose_bvh(character))
    tpose = tpose_rotations(character)
    for name, d in zip(m.joints, m.rest_directions):
        if name not in character.skeleton.names:  # not in the BVH either: padded, undefined
            assert np.isnan(d).all(), name
            continue
        if name == "Hips" or (character.name == "test-cmu" and name in ("Spine1", "LeftHand",
                                                                     "RightHand")):
            assert np.isnan(d).all(), name  # root; zero-length bones in the CMU offsets
            continue
        j = character.skeleton.index(name)
        assert np.degrees(_angle(d, tpose[j][:, 1])) < 1e-4, name


def test_one_joint_turns_its_rig_bone_by_the_same_world_rotation(character):
    """LeftForeArm by Z 90, Y 30, X -45 (BVH Euler ZYX) against the zero frame: the rig's
    forearm frame turns by exactly C R C^T in world, and bones outside the arm stay put."""
    b = cmu_bvh(n_frames=2)
    frames = b.frames.copy()
    cols = dict(zip(b.names, b.channel_columns()))
    frames[1, cols["LeftForeArm"]] = [90.0, 30.0, -45.0]
    m = bvh_to_motion(_with_frames(frames))
    skel = character.skeleton
    tpose, posed = forward_kinematics(skel, local_rotations(character, m))
    r = C @ (axis_rotation("Z", np.radians(90)) @ axis_rotation("Y", np.radians(30))
             @ axis_rotation("X", np.radians(-45))) @ C.T
    for name in ("LeftForeArm", "LeftHand"):
        j = skel.index(name)
        d0, d1 = tpose[j, :3, 1], posed[j, :3, 1]  # bone y axis = head -> tail
        angle = np.arctan2(np.linalg.norm(np.cross(d1, r @ d0)), d1 @ (r @ d0))
        assert angle < 1e-5, (name, angle)
        assert np.allclose(posed[j, :3, :3], r @ tpose[j, :3, :3], atol=1e-6)
    for name in ("LeftArm", "RightForeArm", "Head", "LeftLeg"):
        j = skel.index(name)
        assert np.allclose(posed[j], tpose[j], atol=1e-6)


def _bvh_bone_directions(bvh, names):
    """{rig name: [F,3]} Z-up unit direction of each named BVH joint's bone (to its child)."""
    _, pos = bvh.global_transforms()
    out = {}
    for name in names:
        j = bvh.names.index(name)
        child = next(k for k, p in enumerate(bvh.parents) if p == j)
        d = (pos[:, child] - pos[:, j]) @ C.T
        out[name] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return out


def test_limbs_point_along_the_mocap_bones(character):
    """CMU offsets (legs ~20 deg apart in the zero pose, unlike the real rigs' T-poses) and
    random poses: every limb of the rig points exactly along its BVH bone."""
    rng = np.random.default_rng(5)
    b = cmu_bvh()
    frames = rng.uniform(-120, 120, (8, b.n_channels))
    frames[:, :3] = rng.uniform(-30, 30, (8, 3))
    bvh = _with_frames(frames)
    m = bvh_to_motion(bvh)
    skel = character.skeleton
    posed = forward_kinematics(skel, local_rotations(character, m), root_translation(character, m))
    want = _bvh_bone_directions(bvh, LIMB_BONES)
    for name in LIMB_BONES:
        err = np.degrees(_angle(posed[:, skel.index(name), :3, 1], want[name]))
        assert err.max() < 0.5, (name, err.max())


def test_limb_corrections_do_not_change_frame_to_frame_rotations(character):
    """The fixed zero-pose correction leaves each bone's rotation between two frames equal
    to its mocap joint's: W_j(f1) W_j(f0)^-1 = G_j(f1) G_j(f0)^-1."""
    rng = np.random.default_rng(6)
    b = cmu_bvh()
    bvh = _with_frames(rng.uniform(-90, 90, (2, b.n_channels)))
    m = bvh_to_motion(bvh)
    skel = character.skeleton
    w = forward_kinematics(skel, local_rotations(character, m))[:, :, :3, :3]
    rot, _ = bvh.global_transforms()
    for name in LIMB_BONES:
        g = C @ rot[:, bvh.names.index(name)] @ C.T
        assert np.allclose(w[1, skel.index(name)] @ w[0, skel.index(name)].T, g[1] @ g[0].T,
                           atol=1e-5)


@pytest.mark.parametrize("name", ["procedural", "makehuman"])
def test_standing_cmu_frame_poses_the_character_standing(name):
    """A CMU frame with the legs hanging straight down gives vertical legs, knees on their own
    side of the midline, and (MakeHuman) a 1.4-2.0 m tall skin without NaN."""
    from aomitsuba.character import load_character
    from aomitsuba.motion.retarget import skin
    try:
        ch = load_character(name)
    except (AomitsubaError, ImportError) as e:
        pytest.skip(f"{name} not available: {e}")
    b = cmu_bvh()
    bvh = _with_frames(standing_frame(b)[None])
    mocap = _bvh_bone_directions(bvh, LIMB_BONES)
    for leg in ("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"):
        assert np.degrees(_angle(mocap[leg][0], [0, 0, -1])) < 1e-3  # the frame is as described
    m = bvh_to_motion(bvh)
    skel = ch.skeleton
    g = forward_kinematics(skel, local_rotations(ch, m), root_translation(ch, m))[0]
    for leg in ("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"):
        assert np.degrees(_angle(g[skel.index(leg), :3, 1], [0, 0, -1])) < 0.5, leg
    assert g[skel.index("LeftLeg"), 0, 3] > 0.03 and g[skel.index("RightLeg"), 0, 3] < -0.03
    assert g[skel.index("LeftFoot"), 0, 3] > 0.03 and g[skel.index("RightFoot"), 0, 3] < -0.03
    verts, normals = skin(ch, m, backend="numpy")
    assert np.isfinite(verts).all() and np.isfinite(normals).all()
    if name == "makehuman":
        height = verts[0, :, 2].max() - verts[0, :, 2].min()
        assert 1.4 < height < 2.0, height


def test_synthetic_motions_need_no_correction(character):
    """No rest directions (synthetic motions): the zero frame is exactly the T-pose."""
    m = Motion(("LeftArm",), np.eye(3)[None, None], np.zeros((1, 3)), 30.0, ["x"], [0], [0], "t")
    assert m.rest_directions is None
    got = forward_kinematics(character.skeleton, local_rotations(character, m))
    want = forward_kinematics(character.skeleton, character.tpose[None])
    assert np.abs(got - want).max() < 1e-9


def test_minimal_rotation():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 200, 3))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    b[0], b[1] = -a[0], a[1]  # opposite (half turn) and equal (identity)
    r = minimal_rotation(a, b)
    assert np.allclose(np.einsum("nij,nj->ni", r, a), b, atol=1e-12)
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[1], np.eye(3))
    # Minimal: the axis is normal to both, so the angle is the angle between a and b.
    axis_dot = np.einsum("nij,nj->ni", r, np.cross(a, b))
    assert np.allclose(axis_dot[2:], np.cross(a, b)[2:], atol=1e-12)


def test_random_pose_reproduces_the_bvh_skeleton():
    """End to end on a rig built from the BVH (A-pose bind, random rolls): every rig joint
    lands where the BVH's own forward kinematics puts it, converted to metres and Z up."""
    rng = np.random.default_rng(3)
    b = cmu_bvh()
    frames = rng.uniform(-120, 120, (6, b.n_channels))
    frames[:, :3] = rng.uniform(-30, 30, (6, 3))
    bvh = _with_frames(frames)
    ch = character_from_bvh(cmu_bvh(), a_pose=True)
    m = bvh_to_motion(bvh)
    got = forward_kinematics(ch.skeleton, local_rotations(ch, m), root_translation(ch, m))
    _, pos = bvh.global_transforms()
    want = pos @ C.T * UNIT
    assert np.abs(got[:, :, :3, 3] - want).max() < 1e-5  # motion rotations are float32


def test_joints_absent_from_the_motion_follow_their_parent():
    ch = character_from_bvh(cmu_bvh(), a_pose=True)
    r = axis_rotation("X", 0.7)[None, None]
    m = Motion(("LeftArm",), r, np.zeros((1, 3)), 30.0, ["x"], [0], [0], "test")
    posed = forward_kinematics(ch.skeleton, local_rotations(ch, m))[0]
    tpose = forward_kinematics(ch.skeleton, ch.tpose[None])[0]
    for name in ("LeftArm", "LeftForeArm", "LeftHand", "LThumb"):
        j = ch.skeleton.index(name)
        assert np.allclose(posed[j, :3, :3], r[0, 0] @ tpose[j, :3, :3], atol=1e-12)
    j = ch.skeleton.index("RightArm")
    assert np.allclose(posed[j], tpose[j])


def test_root_translation_scales_with_leg_length():
    ch = character_from_bvh(cmu_bvh())
    m = bvh_to_motion(cmu_bvh())
    assert leg_length(ch) / m.leg_length == pytest.approx(UNIT)
    m.root_translation[:] = [1.0, 2.0, 3.0]
    assert np.allclose(root_translation(ch, m), [[UNIT, 2 * UNIT, 3 * UNIT]])


def test_non_canonical_motion_joint_is_an_error():
    ch = character_from_bvh(cmu_bvh())
    m = Motion(("Pelvis",), np.eye(3)[None, None], np.zeros((1, 3)), 30.0, ["x"], [0], [0], "odd")
    with pytest.raises(AomitsubaError, match="Pelvis"):
        local_rotations(ch, m)
