"""Issue 34, item 1: outputs never touch inputs (either direction), a refused run leaves nothing
(siblings included), temporary names fit the file system and killed writers' leftovers go."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from model_data import smooth

from aomitsuba import atomic
from aomitsuba.cli import main
from aomitsuba.errors import AomitsubaError


def _dataset(path, v=40):
    x, ao, seq = smooth(f=120, v=v)
    np.savez(path, ao=ao, std_error=np.full_like(ao, 0.003), features=x, frame_index=np.arange(120),
             labels=np.full(120, "walk"), sequence=seq,
             attrs=json.dumps({"spp": 256, "character": "synthetic", "character_hash": "ab"}))
    return path


def _tree(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_view_refuses_an_output_folder_holding_its_inputs(tmp_path, capsys):
    v = tmp_path / "V"
    v.mkdir()
    (v / "m.npz").write_bytes(b"model")
    (v / "motion.npz").write_bytes(b"motion")
    for out in (v, tmp_path):   # the inputs inside the folder view replaces, at any depth
        assert main(["view", str(v / "m.npz"), "--motion", str(v / "motion.npz"), "--out", str(out)]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "would delete the input" in err and str(out) in err
    assert (v / "m.npz").read_bytes() == b"model" and (v / "motion.npz").read_bytes() == b"motion"


def test_pose_refuses_to_overwrite_the_characters_own_files(tmp_path, capsys):
    for name in ("me.obj", "rig.json", "w.json"):
        (tmp_path / name).write_text("keep")
    toml = tmp_path / "me.toml"
    toml.write_text('obj = "me.obj"\nrig = "rig.json"\nweights = "w.json"\n')
    for out in ("me.obj", "rig.json", "me.toml"):
        assert main(["pose", "--character", str(toml), "--out", str(tmp_path / out)]) == 1
        err = capsys.readouterr().err
        assert "would overwrite the input" in err and err.count("\n") == 1
    assert all((tmp_path / n).read_text() == "keep" for n in ("me.obj", "rig.json", "w.json"))
    glb = tmp_path / "c.glb"
    glb.write_bytes(b"glTF")
    assert main(["pose", "--character", f"{glb}#0", "--out", str(glb)]) == 1
    assert "would overwrite the input" in capsys.readouterr().err and glb.read_bytes() == b"glTF"


def test_bake_and_render_refuse_outputs_on_their_inputs(tmp_path, capsys):
    m = tmp_path / "walk.npz"
    m.write_bytes(b"motion")
    assert main(["bake", "--character", "procedural", "--motion", str(m), "--out", str(m), "--spp", "8"]) == 1
    assert "would overwrite the input" in capsys.readouterr().err
    png = tmp_path / "walk.png"
    png.write_bytes(b"keep")
    assert main(["render", "--character", "procedural", "--motion", str(png), "--frame", "0", "--camera",
                 "front", "--spp", "4", "--out", str(tmp_path / "walk.exr")]) == 1
    assert "would overwrite the input" in capsys.readouterr().err and png.read_bytes() == b"keep"
    assert m.read_bytes() == b"motion"


def test_empty_out_is_refused(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds.npz")
    assert main(["dataset", "export", str(ds), "--out", ""]) == 1
    assert "is not an output path" in capsys.readouterr().err


def test_a_failed_check_after_writing_leaves_nothing_and_keeps_the_old_file(tmp_path, capsys, monkeypatch):
    ds = _dataset(tmp_path / "ds.npz")
    model = tmp_path / "m.npz"
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(model)]) == 0
    from aomitsuba.export import exporter

    def fails(*a, **k):
        raise AomitsubaError(f"{ds}: the check after writing fails")
    monkeypatch.setattr(exporter, "error_increase", fails)
    before = _tree(tmp_path)
    for fmt, name in (("aoz", "o.aoz"), ("glsl", "o.glsl")):   # glsl: its sibling .aoz too
        assert main(["export", str(model), "--out", str(tmp_path / name), "--format", fmt,
                     "--dataset", str(ds)]) == 1
        assert "the check after writing fails" in capsys.readouterr().err
        assert _tree(tmp_path) == before
    (tmp_path / "o.aoz").write_bytes(b"old")
    assert main(["export", str(model), "--out", str(tmp_path / "o.aoz"), "--dataset", str(ds)]) == 1
    assert (tmp_path / "o.aoz").read_bytes() == b"old" and _tree(tmp_path) == sorted(before + ["o.aoz"])


def test_all_or_nothing_commits_on_success(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old")
    with atomic.all_or_nothing([a, b]):
        atomic.write_text(a, "new")
        atomic.write_text(b, "new")
    assert a.read_text() == b.read_text() == "new" and _tree(tmp_path) == ["a.txt", "b.txt"]
    b.unlink()
    with pytest.raises(KeyboardInterrupt):
        with atomic.all_or_nothing([a, b]):
            atomic.write_text(a, "newer")
            atomic.write_text(b, "newer")
            raise KeyboardInterrupt
    assert a.read_text() == "new" and not b.exists() and _tree(tmp_path) == ["a.txt"]


def test_a_long_legal_out_name_works_and_errors_name_it(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds.npz")
    out = tmp_path / ("m" * 236 + ".npz")     # 240 characters: legal, the temp name must fit too
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(out)]) == 0
    assert out.exists() and _tree(tmp_path) == sorted(["ds.npz", out.name])
    name = tmp_path / ("é" * 120 + ".txt")    # 244 bytes of UTF-8
    atomic.write_text(name, "x")
    assert name.read_text() == "x"
    t = atomic.temp_name(tmp_path / ("x" * 255))
    assert len(t.name.encode()) <= atomic.NAME_MAX
    blocker = tmp_path / ("d" * 236 + ".npz")    # a folder where the output file should go
    blocker.mkdir()
    capsys.readouterr()
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(blocker)]) == 1
    err = capsys.readouterr().err
    assert f"{blocker}: cannot write" in err and ".aotmp" not in err and err.count("\n") == 1
    assert list(blocker.iterdir()) == [] and not any(".aotmp" in p for p in _tree(tmp_path))


def test_leftovers_of_a_killed_writer_are_removed_by_the_next_write(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    pid = int(dead.stdout)
    out = tmp_path / ("n" * 240 + ".json")
    stale = atomic.temp_name(out).name.replace(f"~{os.getpid()}-", f"~{pid}-")
    (tmp_path / stale).write_text("half")
    alive = atomic.temp_name(out)          # our own pid: a writer still running, kept
    alive.write_text("in flight")
    other = atomic.temp_name(tmp_path / "other.json").name.replace(f"~{os.getpid()}-", f"~{pid}-")
    (tmp_path / other).write_text("someone else's")
    atomic.write_json(out, {"a": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, alive.name, other])
