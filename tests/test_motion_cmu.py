"""The Character Creator BVH import and the shipped CMU library: selection, labels, credit,
and the limb check (the posed skin turns as the mocap bones do)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.bvh import Bvh, read_bvh, write_bvh
from aomitsuba.motion.cmu import (
    CREDIT,
    LIBRARY,
    cmu_library,
    convert_folder,
    label_class,
    label_subject,
    library_clips,
    read_library,
)
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.transfer import BUILTIN_TPOSES, bvh_to_motion, leading_tpose_frames
from aomitsuba.validate.limbs import check_bvh, motion_turns, skin_turns, summarize, turn_errors

RAW = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"
TPOSE_BVH = BUILTIN_TPOSES["character-creator"][0]
needs_raw = pytest.mark.skipif(not (RAW / "clips.csv").exists(), reason="no ../shared/mocap/cmu")


def test_library_ships_small_with_credit_and_one_sequence_per_clip():
    assert LIBRARY.stat().st_size < 10e6
    lib = read_library()
    assert str(lib["credit"]) == CREDIT
    m = cmu_library()
    clips = library_clips()
    assert len(clips) == 50 and m.fps == 30.0 and m.joints == CMU_JOINTS
    assert len(np.unique(m.sequence)) == 50
    assert {label_class(c) for c in m.classes()} == {"walk", "dance", "basketball", "climb"}
    assert {label_subject(c) for c in m.classes()} == {1, 3, 5, 6, 7}
    assert CREDIT in m.source
    # the ten prepended T-pose frames are gone, nothing else
    assert sum(c["dropped_tpose_frames"] for c in clips) == 10
    assert all(c["dropped_tpose_frames"] == (c["file"] >= "007_03") for c in clips)
    assert np.isfinite(m.rotations).all()


def test_library_selection():
    m = cmu_library(subjects="3,7", fps=15)
    assert m.fps == 15.0
    assert {label_subject(c) for c in m.classes()} == {3, 7}
    one = cmu_library(clips=["005_02.bvh"])
    assert set(one.labels) == {"dance:s5"} and len(np.unique(one.sequence)) == 1
    assert np.array_equal(cmu_library(clips="005_02", fps=10).frame_index, one.frame_index[::3])
    with pytest.raises(AomitsubaError, match="unknown CMU clip"):
        cmu_library(clips="009_01")
    with pytest.raises(AomitsubaError, match="unknown CMU subject"):
        cmu_library(subjects="2")
    with pytest.raises(AomitsubaError, match="fps"):
        cmu_library(fps=60)
    with pytest.raises(AomitsubaError, match="no CMU clip matches"):
        cmu_library(subjects="7", clips="005_02")


def test_cli_motion_cmu(tmp_path):
    out = tmp_path / "lib.npz"
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "motion", "cmu", "--out", str(out),
                        "--subjects", "1,6", "--fps", "10"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "mocap.cs.cmu.edu" in p.stdout
    info = json.loads(subprocess.run([sys.executable, "-m", "aomitsuba", "motion", "info", str(out),
                                      "--json"], capture_output=True, text=True).stdout)
    assert set(info["classes"]) == {"climb:s1", "basketball:s6", "walk:s6"}
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "motion", "cmu", "--out", str(out),
                        "--clips", "nope"], capture_output=True, text=True)
    assert p.returncode == 1 and "Traceback" not in p.stderr and len(p.stderr.splitlines()) == 1


def test_shipped_library_poses_the_skin_as_its_bones_turn(makehuman):
    """Limb check on the shipped data: frames of a dance, a climb, a dribble and a walk."""
    m = cmu_library(clips="005_04,001_08,006_02,007_05")
    frames = np.linspace(0, m.n_frames - 1, 16).round().astype(int)
    posed = m.subset(frames)
    s = summarize(turn_errors(skin_turns(makehuman, posed), motion_turns(posed)))
    assert s["median"] <= 3.0 and s["max"] <= 10.0, s


def _moved_tpose(angles: dict) -> Bvh:
    """The built-in T-pose BVH (a raw CC file) with two frames: the T-pose, then a pose with
    ``angles`` {joint: (channel, degrees)} added."""
    b = read_bvh(TPOSE_BVH)
    frames = np.repeat(b.frames, 2, axis=0)
    cols = b.channel_columns()
    for name, (channel, deg) in angles.items():
        j = b.names.index(name)
        frames[1, cols[j].start + b.channels[j].index(channel)] += deg
    return Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time, b.end_sites)


def test_cc_import_builtin_tpose_and_limb_check(tmp_path, makehuman):
    bvh = _moved_tpose({"CC_Base_L_Forearm": ("Zrotation", 60.0), "CC_Base_R_Thigh": ("Xrotation", -40.0),
                        "CC_Base_L_UpperarmTwist01": ("Yrotation", 30.0)})  # a helper: ignored
    path = tmp_path / "cc.bvh"
    write_bvh(bvh, path)
    m = bvh_to_motion(read_bvh(path))
    assert m.joints == CMU_JOINTS
    assert "T-pose: frame 0 of CMU 007_03.bvh (built-in)" in m.source
    assert leading_tpose_frames(m) == 1
    assert np.allclose(m.rotations[0], np.eye(3), atol=1e-6)  # the reference itself
    turned = {n for n, r in zip(m.joints, m.rotations[1]) if not np.allclose(r, np.eye(3), atol=1e-6)}
    assert turned == {"LeftForeArm", "RightUpLeg"}
    # an explicit reference frame of the same skeleton is the same thing
    explicit = bvh_to_motion(read_bvh(path), tpose=f"{TPOSE_BVH}:0")
    assert np.array_equal(explicit.rotations, m.rotations)
    r = check_bvh(makehuman, path, n_frames=2)
    assert r["median"] <= 3.0 and r["max"] <= 10.0 and r["direction"]["max"] <= 20.0, r
    # the check sees a wrong reference: the zero pose points hands and feet elsewhere
    wrong = check_bvh(makehuman, path, n_frames=2, tpose=None)
    assert wrong["direction"]["max"] > 45.0, wrong


def test_tpose_of_another_skeleton_is_one_line(tmp_path):
    from motion_cmu import cmu_bvh
    other = tmp_path / "cmu_mb.bvh"
    write_bvh(cmu_bvh(), other)
    cc = tmp_path / "cc.bvh"
    write_bvh(_moved_tpose({}), cc)
    for spec, msg in ((f"{other}:0", "has no joint"), (f"{TPOSE_BVH}:3", "out of range")):
        p = subprocess.run([sys.executable, "-m", "aomitsuba", "motion", "import", str(cc), "--out",
                            str(tmp_path / "m.npz"), "--tpose", spec], capture_output=True, text=True)
        assert p.returncode == 1 and msg in p.stderr and "Traceback" not in p.stderr, p.stderr
        assert not (tmp_path / "m.npz").exists()
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "motion", "info", str(cc), "--json"],
                       capture_output=True, text=True)
    info = json.loads(p.stdout)
    assert info["naming"] == "character-creator" and info["mapped"]["CC_Base_L_Calf"] == "LeftLeg"
    assert "CC_Base_L_UpperarmTwist01" in info["ignored"] and "built-in" in info["tpose"]


@needs_raw
def test_raw_clips_reconvert_to_the_shipped_library():
    arrays = convert_folder(RAW)
    lib = read_library()
    assert np.allclose(arrays["quaternions"], lib["quaternions"], atol=1e-6)
    assert np.array_equal(arrays["frame_index"], lib["frame_index"])
    assert json.loads(arrays["clips"]) == lib["clips"]


@needs_raw
def test_limb_check_on_raw_clips(makehuman):
    for name in ("005_04.bvh", "001_14.bvh", "006_12.bvh", "007_01.bvh"):  # 007_01: extra root
        r = check_bvh(makehuman, RAW / name, n_frames=8)
        assert r["median"] <= 3.0 and r["max"] <= 10.0 and r["direction"]["max"] <= 20.0, (name, r)


def test_scene_motion_specs():
    from aomitsuba.bake.scene import load_motion
    assert np.array_equal(load_motion("cmu:10").frame_index, cmu_library(fps=10).frame_index)
    m = load_motion({"cmu": {"subjects": [3], "fps": 5}})
    assert set(m.labels) == {"walk:s3"}
    with pytest.raises(AomitsubaError, match="cmu\\[:FPS\\]"):
        load_motion("cmu:fast")
