"""CLI of the character stage: pose (OBJ/PLY), preview (PNGs), frame parsing, errors."""

import subprocess
import sys

import numpy as np
import pytest

from aomitsuba.character import load_character
from aomitsuba.cli import main
from aomitsuba.cli.character import parse_frames
from aomitsuba.errors import AomitsubaError


def _read_obj(path):
    v, f = [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:]])
        elif line.startswith("f "):
            f.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    return np.array(v), np.array(f)


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    from aomitsuba.motion import Motion
    f = 4
    rot = np.tile(np.eye(3), (f, 2, 1, 1))
    rot[2, 1] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # frame 2: LeftArm turned 90 deg about +Y
    m = Motion(("Hips", "LeftArm"), rot, np.zeros((f, 3)), 30.0, ["reach"] * f, np.zeros(f),
               np.arange(f), "test")
    path = tmp_path_factory.mktemp("motion") / "m.npz"
    m.save(path)
    return path


def test_pose_tpose_obj_and_ply(tmp_path):
    char = load_character("procedural")
    assert main(["pose", "--character", "procedural", "--out", str(tmp_path / "t.obj")]) == 0
    v, f = _read_obj(tmp_path / "t.obj")
    assert np.abs(v - char.vertices).max() < 1e-5 and np.array_equal(f, char.faces)
    assert main(["pose", "--out", str(tmp_path / "t.ply")]) == 0
    import trimesh
    m = trimesh.load(tmp_path / "t.ply", process=False)
    assert np.abs(m.vertices - char.vertices).max() < 1e-6 and np.array_equal(m.faces, char.faces)


def test_pose_frame_of_a_motion(tmp_path, motion_file):
    char = load_character("procedural")
    out = tmp_path / "p.obj"
    assert main(["pose", "--motion", str(motion_file), "--frame", "2", "--out", str(out)]) == 0
    v, _ = _read_obj(out)
    s = char.skeleton
    arm = char.weights[:, s.descendants(s.index("LeftArm"))].sum(1) > 0
    assert np.abs(v[~arm] - char.vertices[~arm]).max() < 1e-5  # only the left arm moved
    hand = char.weights[:, s.index("LeftHand")] > 0.99
    assert v[hand, 2].max() < char.vertices[hand, 2].min() - 0.4  # and its hand went down


def test_pose_errors_are_one_line(tmp_path, motion_file, capsys):
    assert main(["pose", "--motion", str(motion_file), "--frame", "9", "--out", str(tmp_path / "x.obj")]) == 1
    assert "frame 9 out of range" in capsys.readouterr().err
    assert main(["pose", "--out", str(tmp_path / "x.stl")]) == 1
    assert main(["pose", "--character", "nobody", "--out", str(tmp_path / "x.obj")]) == 1
    assert not list(tmp_path.iterdir())


def test_pose_makehuman_missing_assets_message(tmp_path):
    env = {"AOMITSUBA_CACHE": str(tmp_path / "empty"), "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-m", "aomitsuba", "pose", "--character", "makehuman",
                        "--out", str(tmp_path / "m.obj")], capture_output=True, text=True, env=env)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "aomitsuba assets fetch" in p.stderr


def test_preview_writes_pngs(tmp_path, motion_file):
    from PIL import Image
    out = tmp_path / "pv"
    assert main(["preview", "--motion", str(motion_file), "--frames", "0:4:2", "--out", str(out),
                 "--width", "96", "--height", "128"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["frame_00000.png", "frame_00002.png"]
    a = np.asarray(Image.open(out / files[0]).convert("L"), float)
    b = np.asarray(Image.open(out / files[1]).convert("L"), float)
    assert a.shape == (128, 96) and a.std() > 5  # a figure on the background
    assert np.abs(a - b).mean() > 0.5  # the arm moved


def test_parse_frames():
    assert parse_frames("0:10:3", 20) == [0, 3, 6, 9]
    assert parse_frames("::5", 12) == [0, 5, 10]
    assert parse_frames("7", 12) == [7]
    assert parse_frames("-2:", 12) == [10, 11]
    for bad in ("a:b", "1:2:3:4", "0:5:0", "50:60"):
        with pytest.raises(AomitsubaError, match="--frames"):
            parse_frames(bad, 12)
