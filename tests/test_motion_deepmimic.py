"""DeepMimic clips: frame layout, axes, joint splitting, limb directions, errors, CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.character import load_character
from aomitsuba.character.kinematics import forward_kinematics
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.deepmimic import (
    CLIPS,
    DEEPMIMIC,
    DM_TO_CANONICAL,
    N_VALUES,
    STANDING_ROOT,
    mocap_library,
    read_deepmimic,
)
from aomitsuba.motion.features import pose_features
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.retarget import global_deltas, local_rotations, root_translation
from aomitsuba.motion.rotation import axis_rotation, rotation_angle

IDENTITY = [1.0, 0.0, 0.0, 0.0]


def _frame(root=(0.0, STANDING_ROOT, 0.0), **joints):
    """One frame: the zero pose, with ``joints`` overriding (quaternion w x y z, or an angle)."""
    parts = {"root_rot": IDENTITY, "chest": IDENTITY, "neck": IDENTITY, "right_hip": IDENTITY,
             "right_knee": [0.0], "right_ankle": IDENTITY, "right_shoulder": IDENTITY,
             "right_elbow": [0.0], "left_hip": IDENTITY, "left_knee": [0.0],
             "left_ankle": IDENTITY, "left_shoulder": IDENTITY, "left_elbow": [0.0]}
    for k, v in joints.items():
        parts[k] = list(np.atleast_1d(v))
    row = [1 / 30, *root, *[x for v in parts.values() for x in v]]
    assert len(row) == N_VALUES
    return row


def _quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return [np.cos(angle / 2), *(np.sin(angle / 2) * axis)]


def _clip(tmp_path, frames, name="humanoid3d_test.txt"):
    p = tmp_path / name
    p.write_text(json.dumps({"Loop": "wrap", "Frames": frames}, indent=1))
    return p


@pytest.fixture(scope="module")
def character():
    return load_character("procedural")


def test_zero_pose_is_the_tpose_with_the_arms_lowered(tmp_path):
    frames = [_frame(), _frame()]
    frames[-1][0] = 0.0  # DeepMimic's last frame has no duration
    m = read_deepmimic(_clip(tmp_path, frames))
    assert m.joints == CMU_JOINTS and m.n_frames == 2 and m.fps == pytest.approx(30)
    assert m.rest_directions is None and (m.labels == "test").all()
    assert np.allclose(m.root_translation, 0, atol=1e-7)
    lowered = {"LeftArm": axis_rotation("Y", np.pi / 2), "RightArm": axis_rotation("Y", -np.pi / 2)}
    for k, name in enumerate(CMU_JOINTS):  # only the arms turn; the rest of the chains follow
        assert np.allclose(m.rotations[:, k], lowered.get(name, np.eye(3)), atol=1e-7), name
    g = global_deltas(m)[0]
    assert np.allclose(g[CMU_JOINTS.index("LeftHand")] @ [1, 0, 0], [0, 0, -1], atol=1e-7)
    assert np.allclose(g[CMU_JOINTS.index("RThumb")] @ [-1, 0, 0], [0, 0, -1], atol=1e-7)


def test_axes_walking_forward_is_canonical_forward(tmp_path):
    """DeepMimic faces +X with Y up; canonical faces -Y with Z up, its left at +X."""
    m = read_deepmimic(_clip(tmp_path, [_frame(root=(1.0, STANDING_ROOT + 0.1, 0.5))]))
    assert np.allclose(m.root_translation[0], [-0.5, -1.0, 0.1], atol=1e-6)
    assert np.allclose(DM_TO_CANONICAL @ [0, 0, 1], [-1, 0, 0])  # DeepMimic right -> canonical right
    assert np.isclose(np.linalg.det(DM_TO_CANONICAL), 1.0)


def test_chest_is_split_evenly_over_the_spine(tmp_path):
    q = _quat([0.3, 0.2, 1.0], 0.9)
    m = read_deepmimic(_clip(tmp_path, [_frame(chest=q)]))
    parts = [m.rotations[0, CMU_JOINTS.index(n)] for n in ("LowerBack", "Spine", "Spine1")]
    assert np.allclose(rotation_angle(np.stack(parts)), 0.3)
    g = global_deltas(m)[0]
    r_dm = read_deepmimic(_clip(tmp_path, [_frame(root_rot=q)])).rotations[0, 0]  # same quaternion on the root
    assert np.allclose(g[CMU_JOINTS.index("Spine1")], r_dm, atol=1e-6)
    assert np.allclose(g[CMU_JOINTS.index("LeftShoulder")], r_dm, atol=1e-6)  # arms ride on the chest
    left_arm = g[CMU_JOINTS.index("LeftArm")] @ [1, 0, 0]
    assert np.allclose(left_arm, r_dm @ [0, 0, -1], atol=1e-6)  # still hanging, turned with the chest


def test_knee_flexion_moves_the_foot_back_and_arms_hang_down(tmp_path, character):
    """On a real rig: limbs hang straight down in the zero pose, the hand follows the forearm
    (DeepMimic's wrists are fixed), knees bend backwards and elbows forwards."""
    m = read_deepmimic(_clip(tmp_path, [_frame(right_knee=-1.0, left_elbow=1.2)]))
    posed = forward_kinematics(character.skeleton, local_rotations(character, m),
                               root_translation(character, m))[0]
    s = character.skeleton
    y = lambda n: posed[s.index(n), :3, 1]  # noqa: E731  bone direction (head -> tail)
    assert np.allclose(y("LeftArm"), [0, 0, -1], atol=1e-6)   # zero pose: arms hang down
    assert np.allclose(y("LeftUpLeg"), [0, 0, -1], atol=1e-6)
    assert np.allclose(y("LeftHand"), y("LeftForeArm"), atol=1e-6)
    shin = y("RightLeg")
    assert shin[1] > 0.8 and shin[2] < 0  # foot swings back (+Y is behind: the character faces -Y)
    forearm = y("LeftForeArm")
    assert forearm[1] < -0.9  # the elbow bends the forearm forward
    assert np.allclose(shin, axis_rotation("X", 1.0) @ [0, 0, -1], atol=1e-6)


@pytest.mark.parametrize("content, problem", [
    ("{ not json", "invalid JSON"),
    ('{"Loop": "wrap"}', "no non-empty \"Frames\""),
    ('{"Frames": [[1, 2, 3]]}', "frame 0 has 3 values, expected 44"),
])
def test_malformed_clip_is_one_clear_error(tmp_path, content, problem):
    p = tmp_path / "bad.txt"
    p.write_text(content)
    with pytest.raises(AomitsubaError, match="bad.txt") as e:
        read_deepmimic(p)
    assert problem in str(e.value) and "\n" not in str(e.value)


def test_bad_values_are_rejected(tmp_path):
    zero = _frame(chest=[0.0, 0.0, 0.0, 0.0])
    with pytest.raises(AomitsubaError, match="chest has a zero quaternion"):
        read_deepmimic(_clip(tmp_path, [zero]))
    neg = _frame()
    neg[0] = -0.1
    with pytest.raises(AomitsubaError, match="durations"):
        read_deepmimic(_clip(tmp_path, [neg, _frame()]))
    nan = _frame()
    nan[5] = float("nan")
    with pytest.raises(AomitsubaError, match="frame 1 has a non-finite value"):
        read_deepmimic(_clip(tmp_path, [_frame(), nan]))


def test_cli_imports_a_clip_and_rejects_bad_ones(tmp_path):
    clip = _clip(tmp_path, [_frame(right_knee=-0.5), _frame()])
    out = tmp_path / "m.npz"
    run = lambda *a: subprocess.run([sys.executable, "-m", "aomitsuba", "motion", *a],  # noqa: E731
                                    capture_output=True, text=True)
    p = run("import", str(clip), "--out", str(out), "--label", "kneel")
    assert p.returncode == 0, p.stderr
    assert "2 frames" in p.stdout and out.is_file()
    bad = tmp_path / "bad.txt"
    bad.write_text('{"Frames": 3}')
    p = run("import", str(bad), "--out", str(tmp_path / "x.npz"))
    assert p.returncode == 1 and "Traceback" not in p.stderr and "bad.txt" in p.stderr
    assert not (tmp_path / "x.npz").exists()
    p = run("mocap", "--out", str(tmp_path / "y.npz"), "--clips", "walk,moonwalk")
    assert p.returncode == 1 and "moonwalk" in p.stderr and "Traceback" not in p.stderr


@pytest.fixture(scope="module")
def clips():
    if not DEEPMIMIC.complete():
        pytest.skip("DeepMimic clips not cached (aomitsuba assets fetch --mocap)")
    return mocap_library()


def test_real_clips_load_with_plausible_joints(clips):
    assert set(clips.classes()) == set(CLIPS)
    assert len(np.unique(clips.sequence)) == len(CLIPS)
    assert pose_features(clips).shape == (clips.n_frames, 6 * (len(CMU_JOINTS) - 1))  # root left out
    walk = clips.subset(clips.labels == "walk")
    knee = rotation_angle(walk.rotations[:, walk.joints.index("LeftLeg")])
    assert 0.5 < knee.max() < 1.6  # a walking knee bends 30-90 deg
    forward = walk.root_translation[-1] - walk.root_translation[0]
    assert forward[1] < -0.5 and abs(forward[0]) < 0.3 * abs(forward[1])  # walks towards -Y
