import numpy as np
import pytest

from aomitsuba.character.kinematics import forward_kinematics
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from aomitsuba.motion.bvh import Y_UP_TO_Z_UP, Bvh, bvh_to_motion
from aomitsuba.motion.retarget import leg_length, local_rotations, root_translation
from aomitsuba.motion.rotation import axis_rotation
from motion_cmu import UNIT, character_from_bvh, cmu_bvh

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


def test_tpose_bvh_gives_the_characters_tpose(character):
    m = bvh_to_motion(_standing_tpose_bvh())
    rot, trans = local_rotations(character, m), root_translation(character, m)
    got = forward_kinematics(character.skeleton, rot, trans)
    want = forward_kinematics(character.skeleton, character.tpose[None])
    assert np.abs(got - want).max() < 1e-6


def test_one_joint_turns_its_rig_bone_by_the_same_world_rotation(character):
    """LeftForeArm by Z 90, Y 30, X -45 (BVH Euler ZYX): the rig's forearm direction turns by
    exactly C R C^T in world, and bones outside the arm stay put."""
    b = cmu_bvh()
    frames = b.frames.copy()
    cols = dict(zip(b.names, b.channel_columns()))
    frames[0, cols["LeftForeArm"]] = [90.0, 30.0, -45.0]
    m = bvh_to_motion(_with_frames(frames))
    skel = character.skeleton
    posed = forward_kinematics(skel, local_rotations(character, m))[0]
    tpose = forward_kinematics(skel, character.tpose[None])[0]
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
