"""Issue 34, items 2 and 3: every text input (joint maps, thresholds, scene and character TOML,
rig JSON, OBJ, BVH, DeepMimic clips) is read through ``bounded.read_text``/``open_regular``:
a FIFO or device is refused with one line naming it (never opened blocking, never read), the
size is bounded, and deep nesting names the file."""

import contextlib
import os
import signal
from importlib import resources

import pytest

from aomitsuba import bounded
from aomitsuba.cli import main
from aomitsuba.errors import AomitsubaError


@contextlib.contextmanager
def no_hang(seconds=20):
    """Fail instead of blocking forever (a FIFO opened for reading waits for a writer): the
    alarm repeats every second, so code that catches the first one cannot block again."""
    def alarm(*_):
        raise TimeoutError("blocked on a FIFO")
    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds, 1)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _readers():
    from aomitsuba.bake.scene import load_scene
    from aomitsuba.character.makehuman import load_character_file, read_obj_group, read_rig
    from aomitsuba.motion.bvh import read_bvh
    from aomitsuba.motion.deepmimic import read_deepmimic
    from aomitsuba.motion.jointmap import load_joint_map
    from aomitsuba.validate.thresholds import load_thresholds
    return {"map.json": load_joint_map, "map.toml": load_joint_map, "limits.toml": load_thresholds,
            "limits.json": load_thresholds, "scene.toml": load_scene, "me.toml": load_character_file,
            "rig.json": read_rig, "body.obj": lambda p: read_obj_group(p, "body"),
            "clip.txt": read_deepmimic, "walk.bvh": read_bvh}


@pytest.mark.parametrize("name", list(_readers()))
def test_fifos_and_devices_are_refused_by_every_text_reader(tmp_path, name):
    reader = _readers()[name]
    fifo = tmp_path / name
    os.mkfifo(fifo)
    with no_hang(), pytest.raises(AomitsubaError, match="not a regular file") as e:
        reader(fifo)
    assert str(e.value).startswith(f"{fifo}: ") and "\n" not in str(e.value)
    device = tmp_path / "dev" / name   # /dev/null reads as empty: a reader that read it says something else
    device.parent.mkdir()
    device.symlink_to("/dev/null")
    with pytest.raises(AomitsubaError, match="not a regular file"):
        reader(device)


def _bvh(tmp_path):
    p = tmp_path / "t.bvh"
    p.write_bytes(resources.files("aomitsuba.motion").joinpath("data/cc_base_tpose.bvh").read_bytes())
    return p


@pytest.mark.parametrize("argv", [
    ["motion", "import", "{FIFO}.bvh", "--out", "{OUT}"],
    ["motion", "info", "{FIFO}.bvh"],
    ["motion", "import", "{BVH}", "--joint-map", "{FIFO}.json", "--out", "{OUT}"],
    ["pose", "--character", "{FIFO}.toml", "--out", "{OUT}"],
])
def test_the_cli_refuses_a_fifo_with_one_line(tmp_path, capsys, argv):
    fifo = str(tmp_path / "in") + "." + next(a for a in argv if "{FIFO}" in a).split(".")[-1]
    os.mkfifo(fifo)
    out = tmp_path / "o.npz"
    args = [a.replace("{FIFO}", str(tmp_path / "in")).replace("{BVH}", str(_bvh(tmp_path)))
            .replace("{OUT}", str(out)) for a in argv]
    with no_hang():
        assert main(args) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fifo in err and "not a regular file" in err, err
    assert not out.exists()


@pytest.mark.parametrize("name, text", [("deep.json", "[" * 100000 + "]" * 100000),
                                        ("deep.toml", "a = " + "[" * 50000 + "]" * 50000)])
def test_a_deeply_nested_joint_map_names_the_file(tmp_path, capsys, name, text):
    from aomitsuba.motion.jointmap import load_joint_map
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(AomitsubaError, match=f"{p}: invalid (JSON|TOML): nested too deeply"):
        load_joint_map(p)
    out = tmp_path / "o.npz"
    assert main(["motion", "import", str(_bvh(tmp_path)), "--joint-map", str(p), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(p) in err and "nested too deeply" in err, err
    assert not out.exists()


def test_deeply_nested_thresholds_and_rig_name_the_file(tmp_path):
    from aomitsuba.character.makehuman import read_rig
    from aomitsuba.validate.thresholds import load_thresholds
    for p, reader in ((tmp_path / "t.json", load_thresholds), (tmp_path / "rig.json", read_rig)):
        p.write_text("[" * 100000 + "]" * 100000)
        with pytest.raises(AomitsubaError, match="nested too deeply") as e:
            reader(p)
        assert str(e.value).startswith(f"{p}: ")


def test_text_inputs_are_bounded_in_size(tmp_path, monkeypatch):
    from aomitsuba.motion.jointmap import load_joint_map
    p = tmp_path / "map.json"
    p.write_text('{"CC_Base_Hip": "Hips"}' + " " * 200)
    assert load_joint_map(p) == {"CC_Base_Hip": "Hips"}
    monkeypatch.setenv("AOMITSUBA_MAX_BYTES", "100")
    with pytest.raises(AomitsubaError, match=f"{p}: holds 223 bytes, over the 100 a joint map file may have"):
        load_joint_map(p)
    monkeypatch.delenv("AOMITSUBA_MAX_BYTES")
    with pytest.raises(AomitsubaError, match="over the 100 a file may have"):
        bounded.read_text(p, limit=100)


def test_read_text_translates_newlines_and_names_bad_encodings(tmp_path):
    p = tmp_path / "x.toml"
    p.write_bytes(b"a = 1\r\nb = 2\r")
    assert bounded.read_text(p) == "a = 1\nb = 2\n"
    p.write_bytes(b"a = '\xff'")
    with pytest.raises(AomitsubaError, match=f"{p}: not UTF-8 text"):
        bounded.read_text(p)
    with pytest.raises(AomitsubaError, match=f"{tmp_path}: is a folder; expected a scene file"):
        bounded.read_text(tmp_path, "scene file")
