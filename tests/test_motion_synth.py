import time

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.retarget import global_deltas
from aomitsuba.motion.rotation import rotation_angle
from aomitsuba.motion.synth import CLASSES, synthesize
from aomitsuba.motion.synth.dofs import joint_angles, limits_table
from aomitsuba.motion.synth.generators import FPS


@pytest.fixture(scope="module")
def motion():
    return synthesize()


def test_default_library(motion):
    assert motion.n_frames == 4130 and motion.fps == FPS
    assert motion.classes() == {c: 826 for c in CLASSES}
    assert motion.joints == CMU_JOINTS
    assert np.isfinite(motion.rotations).all() and np.isfinite(motion.root_translation).all()
    # Many sequences per class, each one class, 2-4 s long, frame_index counting from 0.
    for seq in np.unique(motion.sequence):
        sel = motion.sequence == seq
        assert len(set(motion.labels[sel])) == 1
        assert 2 * FPS - 1 <= sel.sum() <= 4 * FPS + 1
        assert np.array_equal(motion.frame_index[sel], np.arange(sel.sum()))
    for c in CLASSES:
        assert len(np.unique(motion.sequence[motion.labels == c])) >= 5


def test_rotations_are_orthonormal(motion):
    r = motion.rotations.astype(np.float64)
    assert np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max() < 1e-5
    assert np.abs(np.linalg.det(r) - 1).max() < 1e-5


def test_joint_limits(motion):
    r = motion.rotations.astype(np.float64)
    rows = limits_table()
    for joint in {row[0] for row in rows} - {"Hips"}:  # the root's heading is free
        angles, residual = joint_angles(r[:, CMU_JOINTS.index(joint)], joint)
        assert residual.max() < 1e-3, joint  # no rotation about an axis without a DOF
        for _, dof, _, _, lo, hi in (row for row in rows if row[0] == joint):
            assert lo - 1e-3 <= angles[dof].min() and angles[dof].max() <= hi + 1e-3, (joint, dof)
    # Joints without DOFs stay at the T-pose.
    free = {row[0] for row in rows}
    for j, name in enumerate(CMU_JOINTS):
        if name not in free:
            assert np.allclose(r[:, j], np.eye(3), atol=1e-6), name


def test_knee_and_elbow_bend_the_anatomical_way(motion):
    """Geometric check, independent of the DOF table: knees fold the shin backwards (+Y in
    the thigh's frame), elbows fold the forearm forward (-Y), within 0..150 degrees."""
    g = global_deltas(motion)
    for side in ("Left", "Right"):
        thigh = g[:, CMU_JOINTS.index(f"{side}UpLeg")]
        shin_local = np.swapaxes(thigh, -1, -2) @ g[:, CMU_JOINTS.index(f"{side}Leg")]
        d = shin_local @ [0, 0, -1.0]  # shin direction in the thigh's T-pose frame
        angle = np.degrees(np.arccos(np.clip(-d[:, 2], -1, 1)))
        assert angle.max() <= 150.01 and (d[:, 1] > -1e-6).all()
        up = g[:, CMU_JOINTS.index(f"{side}Arm")]
        fore = np.swapaxes(up, -1, -2) @ g[:, CMU_JOINTS.index(f"{side}ForeArm")]
        lateral = 1.0 if side == "Left" else -1.0
        d = fore @ [lateral, 0, 0]
        angle = np.degrees(np.arccos(np.clip(lateral * d[:, 0], -1, 1)))
        assert angle.max() <= 150.01 and (d[:, 1] < 1e-6).all()
    # Walking and running: arms hang at the sides (upper arm within 25 deg of the chest's
    # sagittal plane, i.e. little abduction), where the armpit and torso occlude each other.
    sel = np.isin(motion.labels, ["walk", "run"])
    chest = g[sel, CMU_JOINTS.index("Spine1")]
    for side in ("Left", "Right"):
        lateral = 1.0 if side == "Left" else -1.0
        arm = np.swapaxes(chest, -1, -2) @ g[sel, CMU_JOINTS.index(f"{side}Arm")] @ [lateral, 0, 0]
        assert np.degrees(np.arcsin(lateral * arm[:, 0])).max() < 25
        assert (arm[:, 2] < -0.7).all()  # pointing down


def test_smooth_within_sequences(motion):
    """Per-frame rotation of every joint stays below 25 deg (750 deg/s at 30 fps, about
    the peak of human joint speeds) and below 15 deg for walking (450 deg/s); its change
    from one frame to the next (angular acceleration) stays below 20 deg/frame^2."""
    r = motion.rotations.astype(np.float64)
    step = np.swapaxes(r[:-1], -1, -2) @ r[1:]
    same = motion.sequence[1:] == motion.sequence[:-1]
    speed = np.degrees(rotation_angle(step))[same]
    assert speed.max() < 25
    assert speed[motion.labels[1:][same] == "walk"].max() < 15
    accel = np.degrees(rotation_angle(np.swapaxes(step[:-1], -1, -2) @ step[1:]))
    assert accel[same[1:] & same[:-1]].max() < 20
    dt = np.diff(motion.root_translation, axis=0)[same]
    assert np.linalg.norm(dt, axis=1).max() < 0.2  # 6 m/s
    # Sequences do start fresh: some boundary jumps are larger than any in-sequence step.
    assert np.degrees(rotation_angle(step))[~same].max() > speed.max()


def test_deterministic_fast_and_seeded():
    t = time.perf_counter()
    a = synthesize(seed=5)
    assert time.perf_counter() - t < 2.0
    b = synthesize(seed=5)
    c = synthesize(seed=6)
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.root_translation, b.root_translation)
    assert not np.allclose(a.rotations, c.rotations)


def test_class_subsets_and_frame_split():
    m = synthesize(frames=101, classes=("crouch", "walk"))
    assert m.classes() == {"crouch": 51, "walk": 50}
    assert list(m.labels[:51]) == ["crouch"] * 51
    with pytest.raises(AomitsubaError, match="unknown motion class"):
        synthesize(classes=("walk", "fly"))
    with pytest.raises(AomitsubaError, match="cannot cover"):
        synthesize(frames=3)


def test_feet_stay_near_the_ground(motion):
    """Root height follows the legs: crouching lowers the hips, walking keeps them near rest."""
    z = motion.root_translation[:, 2]
    assert z[motion.labels == "crouch"].min() < -0.25
    assert -0.1 < z[motion.labels == "walk"].min() and z[motion.labels == "walk"].max() < 0.02


def test_range_of_motion_class_sweeps_every_dof_within_limits():
    """`rom` (on request, not in the default library): each DOF of both sides covers most of
    its interval, stays inside it, rests at its T-pose value part of the time, and is smooth."""
    from aomitsuba.motion.synth import EXTRA_CLASSES
    assert "rom" in EXTRA_CLASSES and "rom" not in CLASSES
    m = synthesize(frames=826, seed=0, classes=("rom",))
    r = m.rotations.astype(np.float64)
    rows = [row for row in limits_table() if row[0] != "Hips"]
    for joint in {row[0] for row in rows}:
        angles, residual = joint_angles(r[:, CMU_JOINTS.index(joint)], joint)
        assert residual.max() < 1e-3, joint
        for _, dof, _, _, lo, hi in (row for row in rows if row[0] == joint):
            q = angles[dof]
            assert lo - 1e-3 <= q.min() and q.max() <= hi + 1e-3, (joint, dof)
            assert np.ptp(q) > 0.5 * (hi - lo), (joint, dof)
            assert np.mean(np.abs(q - np.clip(0.0, lo, hi)) < 1.0) > 0.05, (joint, dof)
    same = m.sequence[1:] == m.sequence[:-1]
    step = rotation_angle(np.swapaxes(r[1:], -1, -2) @ r[:-1])[same]
    assert np.degrees(step).max() < 15.0
    assert np.array_equal(synthesize(frames=100, seed=3, classes=("rom",)).rotations,
                          synthesize(frames=100, seed=3, classes=("rom",)).rotations)
