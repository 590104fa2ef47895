"""Issue 15, items 4 and 6: an output never overwrites an input, and a command that fails on
its inputs writes nothing."""

import json

import numpy as np
from model_data import smooth

from aomitsuba.cli import main


def _dataset(path):
    x, ao, seq = smooth(f=200, v=40)
    np.savez(path, ao=ao, std_error=np.full_like(ao, 0.003), features=x, frame_index=np.arange(200),
             labels=np.full(200, "walk"), sequence=seq,
             attrs=json.dumps({"spp": 256, "character": "synthetic", "character_hash": "ab"}))
    return path


def test_outputs_never_overwrite_inputs_and_failures_write_nothing(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds.npz")
    before = ds.read_bytes()
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(ds)]) == 1
    assert "would overwrite the input" in capsys.readouterr().err and ds.read_bytes() == before
    model = tmp_path / "m.npz"
    assert main(["fit", str(ds), "--clusters", "2", "--dims", "2", "--out", str(model)]) == 0
    aoz = tmp_path / "m.aoz"
    assert main(["export", str(model), "--out", str(aoz)]) == 0
    kept = aoz.read_bytes()
    capsys.readouterr()
    # a glsl export writes m.aoz beside m.glsl: that is the input here
    assert main(["export", str(aoz), "--out", str(tmp_path / "m.glsl"), "--format", "glsl",
                 "--quantize", "u8"]) == 1
    assert "would overwrite the input" in capsys.readouterr().err
    assert aoz.read_bytes() == kept and not (tmp_path / "m.glsl").exists()
    for args, msg in ((["--dataset", str(tmp_path / "nosuch.zarr")], "no such dataset"),
                      (["--validate"], "--validate checks glTF files")):
        out = tmp_path / "e.aoz"
        assert main(["export", str(model), "--out", str(out), *args]) == 1
        assert msg in capsys.readouterr().err and not out.exists()


def test_outputs_leave_no_temp_files_and_errors_name_the_users_path(tmp_path, capsys):
    """Issue 15, item 5: any --out name, missing folders made, unwritable paths one line."""
    out = tmp_path / "w.txt"
    assert main(["motion", "synth", "--frames", "10", "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.txt"]   # no hidden .tmp orphan
    nested = tmp_path / "new" / "dir" / "m.npz"
    assert main(["motion", "synth", "--frames", "10", "--out", str(nested)]) == 0 and nested.exists()
    capsys.readouterr()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["motion", "synth", "--frames", "10", "--out", str(blocker / "m.npz")]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"aomitsuba: error: {blocker / 'm.npz'}: cannot") and ".tmp" not in err


def test_a_bake_the_character_cannot_play_writes_nothing(tmp_path):
    """Issue 15, item 6: a character without leg bones cannot take a motion's root translation;
    the bake says so before it creates the dataset."""
    import pytest
    from test_character_custom import _write_character  # two bones, no legs

    from aomitsuba.bake.bake import bake
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    from aomitsuba.motion.synth import synthesize
    out = tmp_path / "ds.zarr"
    with pytest.raises(AomitsubaError, match="not a recognised humanoid rig"):
        bake(load_character(str(_write_character(tmp_path))), [synthesize(frames=5, seed=0)], out, spp=8)
    assert not out.exists()


def test_motion_import_and_dataset_export_refuse_to_overwrite_their_inputs(tmp_path, capsys):
    """Found by scripts/reliability_sweep.py: `motion import t.bvh --out t.bvh` replaced the BVH."""
    from importlib import resources
    bvh = tmp_path / "t.bvh"
    bvh.write_bytes(resources.files("aomitsuba.motion").joinpath("data/cc_base_tpose.bvh").read_bytes())
    before = bvh.read_bytes()
    jm = tmp_path / "map.json"
    jm.write_text('{"CC_Base_Hip": "Hips"}')
    for argv in (["motion", "import", str(bvh), "--out", str(bvh)],
                 ["motion", "import", str(bvh), "--joint-map", str(jm), "--out", str(jm)],
                 ["motion", "import", str(bvh), "--tpose", f"{bvh}:0", "--out", str(bvh)]):
        capsys.readouterr()
        assert main(argv) == 1
        assert "would overwrite the input" in capsys.readouterr().err
    assert bvh.read_bytes() == before and jm.read_text() == '{"CC_Base_Hip": "Hips"}'
    ds = tmp_path / "d.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:20:1", "--spp", "4", "--out", str(ds)]) == 0
    capsys.readouterr()
    assert main(["dataset", "export", str(ds), "--out", str(ds / "zarr.json")]) == 1
    assert "would overwrite the input" in capsys.readouterr().err
