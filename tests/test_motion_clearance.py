"""Arm clearance (aomitsuba.motion.clearance): arms turned out of the body by the smallest angle."""

import numpy as np
import pytest

from aomitsuba.character import load_character
from aomitsuba.cli import main
from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from aomitsuba.motion.clearance import _widen, abduct, arm_penetration, clear_arms
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.retarget import skin
from aomitsuba.motion.rotation import axis_angle


@pytest.fixture(scope="module")
def procedural():
    return load_character("procedural")


def tpose(frames: int, sequence=None) -> Motion:
    seq = np.zeros(frames, int) if sequence is None else np.asarray(sequence)
    return Motion(CMU_JOINTS, np.tile(np.eye(3), (frames, len(CMU_JOINTS), 1, 1)), np.zeros((frames, 3)),
                  30.0, ["t"] * frames, seq, np.arange(frames), "t-pose")


def test_axis_angle_is_rodrigues():
    r = axis_angle(np.array([[0.0, 0.0, 2.0]]), np.array([np.pi / 2]))[0]
    np.testing.assert_allclose(r @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_abduct_turns_only_the_arms_outwards(procedural):
    m = abduct(tpose(2), np.radians([[-90.0, -90.0], [-90.0, -90.0]]))   # arms hanging
    out = abduct(m, np.radians([[0.0, 0.0], [20.0, 20.0]]))
    np.testing.assert_array_equal(out.rotations[0], m.rotations[0])      # angle 0: unchanged
    v0, _ = skin(procedural, m)
    v1, _ = skin(procedural, out)
    arm = procedural.weights[:, [procedural.skeleton.index(n) for n in ("LeftHand", "RightHand")]].sum(1) > 0.5
    legs = procedural.weights[:, procedural.skeleton.index("LeftUpLeg")] > 0.99
    assert np.all(np.abs(v1[1, arm, 0]) > np.abs(v0[1, arm, 0]) + 0.02)   # hands move away from x = 0
    np.testing.assert_allclose(v1[1, legs], v0[1, legs], atol=1e-6)       # the legs do not move
    with pytest.raises(AomitsubaError, match="shape"):
        abduct(m, np.zeros((3, 2)))


def test_widen_keeps_every_frame_at_least_its_angle_and_smooths():
    rng = np.random.default_rng(0)
    x = np.where(rng.random((60, 2)) < 0.2, rng.random((60, 2)), 0.0)
    y = _widen(x, 4)
    assert y.shape == x.shape and np.all(y >= x - 1e-12)
    assert np.abs(np.diff(y, axis=0)).max() <= x.max() / 9 + 1e-12     # a mean over 9 frames
    np.testing.assert_array_equal(_widen(np.full((5, 2), 0.3), 2), np.full((5, 2), 0.3))


def test_clear_arms_finds_the_smallest_clearing_angle(procedural):
    inward = abduct(tpose(4, [0, 0, 1, 1]), np.radians(np.full((4, 2), -100.0)))  # hands in the thighs
    assert (arm_penetration(procedural, inward) > 0).all()
    cleared, angles = clear_arms(procedural, inward, step=2.0, max_angle=30.0, stride=1, smooth=0.0)
    assert "arms cleared for" in cleared.source
    assert (arm_penetration(procedural, cleared) == 0).all()
    assert np.all(angles > 0) and np.all(np.degrees(angles) <= 30.0 + 1e-9)
    less = abduct(inward, angles - np.radians(2.0))                       # one grid step less
    assert (arm_penetration(procedural, less) > 0).all()
    untouched, zero = clear_arms(procedural, abduct(tpose(2), np.radians(np.full((2, 2), -60.0))), stride=1)
    assert not zero.any()


def test_cli_clear_arms(tmp_path, procedural, capsys):
    src = tmp_path / "m.npz"
    abduct(tpose(3), np.radians(np.full((3, 2), -100.0))).save(src)
    out = tmp_path / "c.npz"
    assert main(["motion", "clear-arms", str(src), "--character", "procedural", "--out", str(out)]) == 0
    assert "arms turned out in 100% of frames" in capsys.readouterr().out
    assert (arm_penetration(procedural, Motion.load(out)) == 0).all()
    before = src.read_bytes()
    assert main(["motion", "clear-arms", str(src), "--character", "procedural", "--out", str(src)]) == 1
    assert "would overwrite the input" in capsys.readouterr().err and src.read_bytes() == before
    bad = tmp_path / "x.npz"
    assert main(["motion", "clear-arms", str(src), "--character", "procedural", "--out", str(bad),
                 "--step", "0"]) == 1
    err = capsys.readouterr().err
    assert "step" in err and len(err.strip().splitlines()) == 1 and not bad.exists()


def test_prefilter_finds_what_the_full_inside_test_finds(procedural):
    from aomitsuba.motion.clearance import _Parts
    parts = _Parts(procedural)
    m = abduct(tpose(4), np.radians([[-100.0, -95.0], [-90.0, -80.0], [-60.0, -105.0], [0.0, 0.0]]))
    verts, normals = skin(procedural, m)
    for v, n in zip(verts, normals):
        np.testing.assert_array_equal(parts.counts(v, n), parts.counts(v, n, prefilter=False))
