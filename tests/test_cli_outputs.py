"""Issue 15, items 4 and 6: an output never overwrites an input, and a command that fails on
its inputs writes nothing."""

import json

import numpy as np

from aomitsuba.cli import main
from model_data import smooth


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
