import json
import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from aomitsuba.motion.features import FEATURE_VERSION, pose_features
from aomitsuba.motion.rotation import axis_rotation
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def motion():
    return synthesize(frames=600, seed=1)


def _moved(m, yaw, shift):
    """The same motion turned about +Z by ``yaw`` (whole body) and shifted on the ground."""
    r = m.rotations.astype(np.float64).copy()
    r[:, 0] = axis_rotation("Z", yaw) @ r[:, 0]
    t = m.root_translation @ axis_rotation("Z", yaw).T + shift
    return Motion(m.joints, r, t, m.fps, m.labels, m.sequence, m.frame_index, m.source, m.leg_length)


def test_shape_and_layout(motion):
    f = pose_features(motion)
    assert f.dtype == np.float32 and f.shape == (600, 6 * 30) and FEATURE_VERSION == 2
    # Without a ground the root (joint 0) is left out: joint 3 (LeftLeg) is the third block,
    # 6D = first two columns of its canonical local rotation.
    r = motion.rotations[:, 3]
    assert np.allclose(f[:, 12:18], np.concatenate([r[:, :, 0], r[:, :, 1]], 1), atol=1e-7)
    g = pose_features(motion, with_root=True)
    assert g.shape == (600, 6 * 31 + 1)
    assert np.allclose(g[:, 18:24], f[:, 12:18])
    assert np.allclose(g[:, -1], motion.root_translation[:, 2] / motion.leg_length)


@pytest.mark.parametrize("yaw", [0.3, np.pi, -2.5])
def test_heading_and_translation_invariant(motion, yaw):
    a = pose_features(motion, with_root=True)
    b = pose_features(_moved(motion, yaw, [3.0, -7.0, 0.0]), with_root=True)
    assert np.abs(a - b).max() < 1e-5


def _tilted(m, angle):
    r = m.rotations.astype(np.float64).copy()
    r[:, 0] = axis_rotation("X", angle) @ r[:, 0]
    return Motion(m.joints, r, m.root_translation, m.fps, m.labels, m.sequence, m.frame_index, m.source)


def test_whole_body_rotation_is_left_out_without_ground(motion):
    """No ground: pitching the whole body (a character lying down) changes no feature; with
    a ground it is no heading change, and the features see it."""
    m = motion.subset(slice(0, 10))
    assert np.abs(pose_features(_tilted(m, 1.4)) - pose_features(m)).max() < 1e-6
    assert np.abs(pose_features(_tilted(m, 0.3), with_root=True)
                  - pose_features(m, with_root=True)).max() > 0.1


def test_whole_body_rotation_does_not_change_the_ao(motion):
    """Why the root is left out: without a ground the skin's AO is invariant to a rigid turn
    of the whole character. Tilting it by 80 degrees leaves every vertex's AO within noise."""
    from aomitsuba.bake.ao import mesh_epsilon, vertex_ao
    from aomitsuba.character import load_character
    from aomitsuba.motion.retarget import skin
    ch = load_character("procedural")
    m = motion.subset(slice(100, 101))
    out = []
    for pose in (m, _tilted(m, 1.4)):
        v, n = skin(ch, pose)
        out.append(vertex_ao(v[0], n[0], ch.faces, 256, seed=0, epsilon=mesh_epsilon(ch.vertices)))
    (a, sa), (b, sb) = out
    se = np.sqrt(sa ** 2 + sb ** 2)
    assert abs(float((a - b).mean())) < 3 * np.sqrt((se ** 2).sum()) / se.size + 1e-4
    assert np.mean(np.abs(a - b) <= 4 * se + 1e-3) > 0.99


def test_continuous_through_heading_wraparound():
    """A character turning on the spot through +-180 deg: the features do not jump."""
    n = 200
    yaw = np.linspace(0, 4 * np.pi, n)
    r = np.tile(np.eye(3), (n, 31, 1, 1))
    r[:, 0] = axis_rotation("Z", yaw) @ axis_rotation("X", 0.2 + 0.1 * np.sin(yaw))
    r[:, 3] = axis_rotation("X", 0.5 + 0.4 * np.sin(yaw))
    m = Motion(synthesize(frames=5).joints, r, np.zeros((n, 3)), 30.0, ["x"] * n, [0] * n,
               np.arange(n), "turn")
    f = pose_features(m)
    step = np.abs(np.diff(f, axis=0)).max()
    assert step < 0.05  # 0.06 rad of pose change per frame at most
    # And on the synthetic library, within each sequence.
    s = synthesize(frames=600, seed=2)
    fs = pose_features(s)
    same = s.sequence[1:] == s.sequence[:-1]
    assert np.abs(np.diff(fs, axis=0))[same].max() < 0.5  # < ~25 deg/frame (see test_synth)


def test_motion_save_load_round_trip(tmp_path, motion):
    p = tmp_path / "m.npz"
    motion.save(p)
    m = Motion.load(p)
    assert m.joints == motion.joints and m.source == motion.source and m.fps == motion.fps
    for key in ("rotations", "root_translation", "labels", "sequence", "frame_index"):
        assert np.array_equal(getattr(m, key), getattr(motion, key)), key
    assert m.leg_length == motion.leg_length


def test_corrupt_motion_file_is_clear_error(tmp_path, motion):
    p = tmp_path / "m.npz"
    motion.save(p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(AomitsubaError, match=f"{p}: corrupt motion file"):
        Motion.load(p)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "aomitsuba", "motion", *args], capture_output=True,
                          text=True)


def test_cli_synth_info_import(tmp_path):
    out = tmp_path / "s.npz"
    p = _cli("synth", "--out", str(out), "--frames", "200", "--seed", "3", "--classes", "walk,reach")
    assert p.returncode == 0, p.stderr
    p = _cli("info", str(out), "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info == {"frames": 200, "fps": 30.0, "classes": {"reach": 100, "walk": 100},
                    "joints": list(synthesize(frames=5).joints),
                    "source": "synth seed=3 classes=walk,reach"}
    p = _cli("info", str(out))
    assert p.returncode == 0 and "walk" in p.stdout
    # import: a BVH written by the library, with a label; bad input -> one line, exit 1.
    from motion_cmu import cmu_bvh

    from aomitsuba.motion.bvh import write_bvh
    write_bvh(cmu_bvh(n_frames=3), tmp_path / "t.bvh")
    p = _cli("import", str(tmp_path / "t.bvh"), "--out", str(tmp_path / "t.npz"), "--label", "pose",
             "--character", "procedural")
    assert p.returncode == 0, p.stderr
    assert Motion.load(tmp_path / "t.npz").classes() == {"pose": 3}
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    p = _cli("import", str(tmp_path / "bad.bvh"), "--out", str(tmp_path / "b.npz"))
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and "bad.bvh:3" in p.stderr, p.stderr
    assert not (tmp_path / "b.npz").exists()
    p = _cli("synth", "--out", str(tmp_path / "x.npz"), "--classes", "walk,swim")
    assert p.returncode == 1 and "swim" in p.stderr and "Traceback" not in p.stderr
