import json
import warnings

import numpy as np
import pytest
from motion_cmu import cmu_bvh, rig_name

from aomitsuba.errors import AomitsubaError
from aomitsuba.motion.bvh import Bvh, read_bvh, write_bvh
from aomitsuba.motion.jointmap import CMU_JOINTS
from aomitsuba.motion.transfer import bvh_to_motion

SMALL = """HIERARCHY
ROOT Pelvis
{
  OFFSET 0.0 0.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Xrotation Zrotation Yrotation
  JOINT Thigh_L
  {
    OFFSET 1.0 -0.5 0.0
    CHANNELS 3 Yrotation Xrotation Zrotation
    JOINT Shin_L
    {
      OFFSET 0.0 -4.0 0.0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0.0 -4.0 0.0
      }
    }
  }
  JOINT Chest
  {
    OFFSET 0.0 2.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0.0 2.0 0.0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 8.5 0 0 0 0 10 0 0 20 0 0 0 0 0
1 8.5 0 0 0 0 15 0 0 25 0 0 5 0 0
"""


def _write(tmp_path, text, name="m.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_write_then_read_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    b = cmu_bvh()
    frames = rng.normal(0, 50, (7, b.n_channels)) * 10.0 ** rng.integers(-6, 3, (7, b.n_channels))
    b = Bvh(b.names, b.parents, b.offsets + rng.normal(0, 1e-9, b.offsets.shape), b.channels,
            frames, 1 / 120.0 + 1e-13, b.end_sites)
    write_bvh(b, tmp_path / "a.bvh")
    c = read_bvh(tmp_path / "a.bvh")
    assert c.names == b.names and c.channels == b.channels
    assert np.array_equal(c.parents, b.parents)
    assert np.array_equal(c.offsets, b.offsets)
    assert np.array_equal(c.frames, b.frames)
    assert c.frame_time == b.frame_time
    assert set(c.end_sites) == set(b.end_sites)
    assert all(np.array_equal(c.end_sites[k], b.end_sites[k]) for k in b.end_sites)


def test_reads_any_channel_order_and_root_translation(tmp_path):
    b = read_bvh(_write(tmp_path, SMALL))
    assert b.names == ("Pelvis", "Thigh_L", "Shin_L", "Chest")
    assert b.channels[0] == ("Xposition", "Yposition", "Zposition", "Xrotation", "Zrotation", "Yrotation")
    assert b.frames.shape == (2, 15) and b.frame_time == 0.0333333
    rot, pos = b.global_transforms()
    # Thigh_L: channels Y X Z = 10, 0, 0 deg (frame 0); its rotation is about Y only.
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    assert np.allclose(rot[0, 1], [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    # Intrinsic order: Shin_L (X then Y then Z = 20, 0, 0) in frame 0; frame 1 composes both.
    assert np.allclose(pos[0, 0], [0, 8.5, 0])
    assert np.allclose(pos[1, 0], [1, 8.5, 0])
    # Shin head = pelvis + R_thigh @ offset(thigh)... thigh rotates its children, not itself.
    assert np.allclose(pos[0, 1], [1, 8.0, 0])
    assert np.allclose(pos[0, 2], pos[0, 1] + rot[0, 1] @ [0, -4, 0])


def test_euler_channels_compose_in_listed_order(tmp_path):
    text = SMALL.replace("0 8.5 0 0 0 0 10 0 0", "0 8.5 0 30 40 50 10 0 0")
    b = read_bvh(_write(tmp_path, text))
    rot, _ = b.global_transforms()
    from aomitsuba.motion.rotation import axis_rotation as R
    # Root channels listed X, Z, Y: R = Rx(30) Rz(40) Ry(50).
    want = R("X", np.radians(30)) @ R("Z", np.radians(40)) @ R("Y", np.radians(50))
    assert np.allclose(rot[0, 0], want)


@pytest.mark.parametrize("edit, problem, marker", [
    # marker: text on the line the error must name (None: the last line)
    (lambda t: t[: t.index("1 8.5 0 0 0 0 15")], "file ends after 1 of 2 frames", None),
    (lambda t: t[: t.index("JOINT Chest")], "no MOTION section", None),
    (lambda t: t[: t.index("JOINT Chest")] + "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n",
     "file ends early: expected '}' closing joint 'Pelvis'", "MOTION-1"),
    (lambda t: t.replace("0 8.5 0 0 0 0 10 0 0 20 0 0 0 0 0", "0 8.5 0 0 0 0 10 0 0 20 0 0 0 0"),
     "frame 0 has 14 values, the hierarchy declares 15 channels", "0 8.5 0 0 0 0 10"),
    (lambda t: t.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 4 Xrotation Yrotation Zrotation"),
     "CHANNELS 4 lists 3 channels, then 'End'", "End Site"),
    (lambda t: t.replace("1 8.5 0 0 0 0 15", "1 8.5 0 abc 0 0 15"), "'abc' is not a number", "abc"),
    (lambda t: t.replace("1 8.5 0 0 0 0 15", "1 8.5 0 nan 0 0 15"), "non-finite value 'nan'", "nan"),
    (lambda t: t.replace("OFFSET 0.0 -4.0 0.0\n      CHANNELS", "OFFSET 0.0 -4,0 0.0\n      CHANNELS"),
     "OFFSET of Shin_L: '-4,0' is not a number", "-4,0"),
    (lambda t: t.replace("    JOINT Shin_L", "    BONE Shin_L"), "unknown keyword 'BONE'", "BONE"),
    (lambda t: t.replace("Frames: 2", "Frames: two"), "frame count 'two' is not an integer", "Frames:"),
    (lambda t: t.replace("Frames: 2", "Frames: 1"), "more frame lines than 'Frames: 1'", "1 8.5"),
    (lambda t: t.replace("1 8.5 0 0 0 0 15", "1e300 8.5 0 0 0 0 15"), "value beyond +-1e+06 '1e300'", "1e300"),
    (lambda t: t.replace("OFFSET 0.0 -4.0 0.0\n      CHANNELS", "OFFSET 0.0 -4e9 0.0\n      CHANNELS"),
     "OFFSET of Shin_L: '-4e9' is beyond", "-4e9"),
])
def test_malformed_bvh_names_file_and_line(tmp_path, edit, problem, marker):
    text = edit(SMALL)
    p = _write(tmp_path, text)
    lines = text.splitlines()
    if marker is None:
        line = len(lines)
    else:  # the first line containing the marker ("-1" suffix: the line before it)
        text_marker, delta = (marker[:-2], -1) if marker.endswith("-1") else (marker, 0)
        line = next(n for n, l in enumerate(lines, 1) if text_marker in l) + delta
    with pytest.raises(AomitsubaError) as e:
        read_bvh(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:{line}: "), msg
    assert problem in msg, msg


def test_missing_file_is_clear_error(tmp_path):
    with pytest.raises(AomitsubaError, match="no such BVH file"):
        read_bvh(tmp_path / "nope.bvh")


def test_cmu_names_need_no_map_and_index1_is_renamed():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every CMU joint maps: no warning
        m = bvh_to_motion(cmu_bvh())
    assert m.joints == CMU_JOINTS
    assert "LeftHandFinger1" in m.joints and "LeftHandIndex1" not in m.joints
    assert np.array_equal(m.rotations, np.tile(np.eye(3, dtype=np.float32), (1, 31, 1, 1)))
    assert m.fps == 120.0 and list(m.labels) == ["mocap"] and list(m.sequence) == [0]


def _renamed_bvh():
    """The CMU BVH with a different naming scheme (and one extra joint name nobody maps)."""
    b = cmu_bvh()
    names = tuple("j_" + n.lower() for n in b.names)
    return Bvh(names, b.parents, b.offsets, b.channels, b.frames, b.frame_time, b.end_sites, "other.bvh")


@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_joint_map_files(tmp_path, fmt):
    b = _renamed_bvh()
    mapping = {n: rig_name(cmu) for n, cmu in zip(b.names, cmu_bvh().names) if "Thumb" not in cmu}
    p = tmp_path / f"map.{fmt}"
    if fmt == "json":
        p.write_text(json.dumps(mapping))
    else:
        p.write_text("".join(f'"{k}" = "{v}"\n' for k, v in mapping.items()))
    with pytest.warns(UserWarning) as rec:
        m = bvh_to_motion(b, p)
    assert len(rec) == 1  # one warning lists every unmapped joint
    assert "j_lthumb" in str(rec[0].message) and "j_rthumb" in str(rec[0].message)
    assert m.joints == CMU_JOINTS  # unmapped thumbs: identity deltas, they turn with the hand
    thumbs = [CMU_JOINTS.index(n) for n in ("LThumb", "RThumb")]
    assert np.allclose(m.rotations[:, thumbs], np.eye(3))
    assert np.isnan(m.rest_directions[thumbs]).all()
    ref = bvh_to_motion(cmu_bvh())
    assert m.leg_length == ref.leg_length


def test_unknown_joint_in_map_is_clear_error(tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps({"j_hips": "Hips", "j_nosuchjoint": "LeftArm"}))
    with pytest.raises(AomitsubaError) as e:
        bvh_to_motion(_renamed_bvh(), p)
    assert str(e.value).startswith(str(p)) and "'j_nosuchjoint' not in other.bvh" in str(e.value)
    p.write_text(json.dumps({"j_hips": "Pelvis"}))
    with pytest.raises(AomitsubaError, match="'Pelvis' .* is not a rig joint"):
        bvh_to_motion(_renamed_bvh(), p)
    p.write_text('{"j_hips": "Hips",')
    with pytest.raises(AomitsubaError, match=r"map.json:1: invalid JSON"):
        bvh_to_motion(_renamed_bvh(), p)
    q = tmp_path / "map.toml"
    q.write_text('j_hips = "Hips"\nj_spine = \n')
    with pytest.raises(AomitsubaError, match=r"map.toml: invalid TOML"):
        bvh_to_motion(_renamed_bvh(), q)


def test_extra_bvh_joints_pass_rotation_to_mapped_children():
    """An unmapped joint between two mapped ones: the child keeps its BVH global rotation."""
    b = cmu_bvh(n_frames=1)
    frames = b.frames.copy()
    cols = dict(zip(b.names, b.channel_columns()))
    frames[0, cols["Spine"]] = [30.0, 10.0, -20.0]      # unmapped below
    frames[0, cols["Spine1"]] = [5.0, 40.0, 15.0]
    b = Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time, b.end_sites)
    mapping = {n: rig_name(n) for n in b.names if n != "Spine"}
    with pytest.warns(UserWarning, match="Spine"):
        m = bvh_to_motion(b, mapping)
    from aomitsuba.motion.retarget import global_deltas
    g = global_deltas(m)[0, CMU_JOINTS.index("Spine1")]
    rot, _ = b.global_transforms()
    c = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    assert np.allclose(g, c @ rot[0, b.names.index("Spine1")] @ c.T, atol=1e-6)


def test_root_translation_units_and_axes():
    """Hips 2 units along BVH +Z (forward) and standing height: Z-up offset (0, -2, 0)."""
    b = cmu_bvh()
    stand = -b.rest_points()[:, 1].min()  # hips height when the zero pose stands on y = 0
    frames = b.frames.copy()
    frames[0, :3] = [0.0, stand, 2.0]
    m = bvh_to_motion(Bvh(b.names, b.parents, b.offsets, b.channels, frames, b.frame_time, b.end_sites))
    assert np.allclose(m.root_translation[0], [0.0, -2.0, 0.0], atol=1e-6)
    legs = np.linalg.norm(b.offsets[[3, 4]], axis=1).sum()  # LeftLeg + LeftFoot offsets
    assert m.leg_length == pytest.approx(legs)


def test_rest_directions_of_cmu_bones():
    """Each bone's zero-pose direction is its child's OFFSET (Z up); undefined for the root
    and for zero-length bones (CMU's Spine1 -> Neck, Hand -> FingerBase)."""
    b = cmu_bvh()
    m = bvh_to_motion(b)
    rest = dict(zip(m.joints, m.rest_directions))
    c = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    for name in ("Hips", "Spine1", "LeftHand", "RightHand"):
        assert np.isnan(rest[name]).all(), name
    off = b.offsets[b.names.index("LeftLeg")]
    assert np.allclose(rest["LeftUpLeg"], c @ off / np.linalg.norm(off), atol=1e-7)
    assert np.degrees(np.arccos(-rest["LeftUpLeg"][2])) == pytest.approx(20.0, abs=0.1)  # splayed
    assert np.allclose(rest["LeftArm"], [1, 0, 0], atol=1e-7)
    assert np.allclose(rest["LeftToeBase"], [0, -1, 0], atol=1e-7)  # End Site: forward
    finite = np.isfinite(m.rest_directions).all(axis=1)
    assert np.allclose(np.linalg.norm(m.rest_directions[finite], axis=1), 1.0, atol=1e-6)


def test_rest_directions_save_load(tmp_path):
    from aomitsuba.motion import Motion
    m = bvh_to_motion(cmu_bvh(n_frames=3))
    m.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    assert np.array_equal(back.rest_directions, m.rest_directions, equal_nan=True)
    assert np.array_equal(back.subset([0]).rest_directions, m.rest_directions, equal_nan=True)
    # A file written before rest_directions existed (same format version) loads with None.
    with np.load(tmp_path / "m.npz") as z:
        old = {k: z[k] for k in z.files if k != "rest_directions"}
    np.savez_compressed(tmp_path / "old.npz", **old)
    old_m = Motion.load(tmp_path / "old.npz")
    assert old_m.rest_directions is None and np.array_equal(old_m.rotations, m.rotations)
    # All-NaN is the same as none; a wrong shape is an error.
    none = Motion(m.joints, m.rotations, m.root_translation, m.fps, m.labels, m.sequence,
                  m.frame_index, m.source, m.leg_length, np.full((len(m.joints), 3), np.nan))
    assert none.rest_directions is None
    none.save(tmp_path / "none.npz")
    with np.load(tmp_path / "none.npz") as z:
        assert "rest_directions" not in z.files
    with pytest.raises(AomitsubaError, match="rest_directions has shape"):
        Motion(m.joints, m.rotations, m.root_translation, m.fps, m.labels, m.sequence,
               m.frame_index, m.source, m.leg_length, np.zeros((2, 3)))


def test_deep_nesting_zero_frames_and_bom(tmp_path):
    """Issue 15's BVH cases: 5000 nested joints, 'Frames: 0', a UTF-8 byte order mark."""
    from aomitsuba.motion.bvh import MAX_DEPTH
    deep = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    for i in range(1, 5000):
        deep += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Xrotation Yrotation Zrotation"]
    deep += ["}"] * 5000 + ["MOTION", "Frames: 0", "Frame Time: 0.1"]
    p = _write(tmp_path, "\n".join(deep) + "\n")
    with pytest.raises(AomitsubaError, match=f"nested more than {MAX_DEPTH} deep"):
        read_bvh(p)
    empty = _write(tmp_path, SMALL[: SMALL.index("Frames: 2")] + "Frames: 0\nFrame Time: 0.1\n")
    assert read_bvh(empty).n_frames == 0          # a hierarchy alone reads, but imports nothing
    with pytest.raises(AomitsubaError, match="no frames"):
        bvh_to_motion(read_bvh(empty))
    bom = tmp_path / "bom.bvh"
    bom.write_bytes(b"\xef\xbb\xbf" + SMALL.encode())
    assert read_bvh(bom).n_frames == read_bvh(_write(tmp_path, SMALL)).n_frames
