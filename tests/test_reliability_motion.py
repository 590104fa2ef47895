"""Issue 34, item 4: motions that cannot be posed (no frames, absurd fps, non-rotations, absurd
translations, duplicate joints, bad parents) are refused with one line at load, import, save
and bake (``Motion.check``); nothing is written."""

import math
from dataclasses import replace

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion import Motion
from aomitsuba.motion.synth import synthesize


@pytest.fixture(scope="module")
def motion():
    return synthesize(frames=6, seed=0)


def _with(m, **kw):
    return replace(m, **kw)


def _rotations(m, value, frame=2, joint=3):
    r = m.rotations.copy()
    r[frame, joint] = value
    return r


BAD = {
    "nan rotation": (lambda m: _with(m, rotations=_rotations(m, np.nan)), "frame 2 joint .*NaN/inf"),
    "inf rotation": (lambda m: _with(m, rotations=_rotations(m, np.inf)), "NaN/inf"),
    "zero rotation": (lambda m: _with(m, rotations=_rotations(m, 0.0)), "not a rotation matrix"),
    "x1000 rotation": (lambda m: _with(m, rotations=m.rotations * 1000), "frame 0 joint .*not a rotation"),
    "reflection": (lambda m: _with(m, rotations=_rotations(m, -np.eye(3))), "not a rotation matrix"),
    "fps 0": (lambda m: _with(m, fps=0.0), "fps must be in"),
    "fps inf": (lambda m: _with(m, fps=math.inf), "fps must be in"),
    "fps nan": (lambda m: _with(m, fps=math.nan), "fps must be in"),
    "fps 1e300": (lambda m: _with(m, fps=1e300), "fps must be in"),
    "no frames": (lambda m: m.subset(slice(0, 0)), "has no frames"),
    "duplicate joints": (lambda m: _with(m, joints=(m.joints[1],) + m.joints[1:]), "duplicate joint names"),
    "nan translation": (lambda m: _with(m, root_translation=np.where(np.arange(3) == 1, np.nan,
                                                                     m.root_translation)), "frame 0: root_translation"),
    "far translation": (lambda m: _with(m, root_translation=m.root_translation + 1e9), "leg lengths"),
    "leg length 0": (lambda m: _with(m, leg_length=0.0), "leg_length must be positive"),
}


def test_a_good_motion_passes(motion):
    assert motion.check() is motion


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_motions_are_refused_at_save_and_load(tmp_path, motion, case):
    make, problem = BAD[case]
    bad = make(motion)
    with pytest.raises(AomitsubaError, match=problem):
        bad.check()
    p = tmp_path / "m.npz"
    with pytest.raises(AomitsubaError, match=problem):
        bad.save(p)
    assert list(tmp_path.iterdir()) == []
    # written by something else (an older aomitsuba, a hand-made file): refused at load
    Motion.check, saved = (lambda self, where=None: self), Motion.check
    try:
        bad.save(p)
    finally:
        Motion.check = saved
    with pytest.raises(AomitsubaError, match=f"{p}: .*{problem}") as e:
        Motion.load(p)
    assert "\n" not in str(e.value)


def test_bad_parents_are_refused(motion):
    with pytest.raises(AomitsubaError, match="parents must list"):
        _with(motion, parents=(0,) * len(motion.joints))


def test_the_bake_refuses_a_bad_motion_and_writes_nothing(tmp_path, motion):
    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    bad = BAD["x1000 rotation"][0](motion)
    with pytest.raises(AomitsubaError, match="not a rotation matrix"):
        bake(load_character("procedural"), [bad], tmp_path / "ds.zarr", spp=8)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frame_time", ["0", "1e-300", "-0.01", "nan", "inf", "1e6"])
def test_bvh_frame_times_are_bounded(tmp_path, frame_time):
    from aomitsuba.motion.bvh import read_bvh
    p = tmp_path / "m.bvh"
    p.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n"
                 "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 1\n"
                 f"Frame Time: {frame_time}\n0 0 0\n")
    with pytest.raises(AomitsubaError, match=rf"{p}:13: frame time must be in \[0.0001, 10\] seconds"):
        read_bvh(p)


def test_the_cli_refuses_a_zero_frame_motion_in_one_line(tmp_path, capsys, motion):
    from aomitsuba.cli import main
    p = tmp_path / "empty.npz"
    Motion.check, saved = (lambda self, where=None: self), Motion.check
    try:
        motion.subset(slice(0, 0)).save(p)
    finally:
        Motion.check = saved
    assert main(["bake", "--character", "procedural", "--motion", str(p), "--out", str(tmp_path / "ds.zarr"),
                 "--spp", "8"]) == 1
    err = capsys.readouterr().err
    assert err == f"aomitsuba: error: {p}: has no frames\n"
    assert not (tmp_path / "ds.zarr").exists()
