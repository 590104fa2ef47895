import copy
import re

import numpy as np
import pytest
from _export_data import fitted, fitted_regional

from aomitsuba.cli import main
from aomitsuba.model.io import save_model


def _write_model_and_data(folder, fit, name):
    """``fit()``'s model as ``folder/name`` (character "synthetic") and its data as ds.npz."""
    model, x, ao = fit()
    model = copy.copy(model)
    model.meta_ = {"character": "synthetic"}
    save_model(model, folder / name)
    np.savez(folder / "ds.npz", ao=ao, features=x, labels=np.array(["walk"] * len(x)),
             frame_index=np.arange(len(x)))
    return folder


@pytest.fixture
def files(tmp_path):
    return _write_model_and_data(tmp_path, fitted, "m.npz")


@pytest.mark.parametrize("q", ["f32", "f16", "u8"])
def test_export_aoz_reports_size_and_error(files, capsys, q):
    out = files / f"m.{q}.aoz"
    assert main(["export", str(files / "m.npz"), "--out", str(out), "--format", "aoz",
                 "--quantize", q, "--dataset", str(files / "ds.npz")]) == 0
    text = capsys.readouterr().out
    assert f"{out}: {out.stat().st_size:,} bytes" in text
    assert f"{out.stat().st_size / 400:.2f} bytes/vertex" in text
    inc = float(re.search(r"increase ([+-][0-9.]+)", text).group(1))
    assert inc == 0.0 if q == "f32" else abs(inc) < 1e-3
    # the exported file is a model for `aomitsuba evaluate`
    assert main(["evaluate", str(out), str(files / "ds.npz"), "--backend", "numpy"]) == 0


def test_export_glsl_writes_shader_and_data(files, capsys):
    out = files / "s.glsl"
    assert main(["export", str(files / "m.npz"), "--out", str(out), "--format", "glsl",
                 "--quantize", "u8"]) == 0
    assert out.read_text().startswith("#version 330 core") and (files / "s.aoz").is_file()


def test_max_bytes_trims(files, capsys):
    out = files / "t.aoz"
    assert main(["export", str(files / "m.npz"), "--out", str(out), "--max-bytes", "12000"]) == 0
    text = capsys.readouterr().out
    assert "trimmed: dims 3 -> 2" in text and out.stat().st_size <= 12000


def test_bad_input_is_one_line(files, capsys):
    assert main(["export", str(files / "m.npz"), "--out", str(files / "x.glb"), "--format", "aoz"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--format aoz writes a .aoz file" in err
    (files / "bad.aoz").write_bytes(b"PK\x03\x04 truncated")
    assert main(["export", str(files / "bad.aoz"), "--out", str(files / "y.aoz")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.aoz" in err and "Traceback" not in err
    assert main(["export", str(files / "m.npz"), "--out", str(files / "x.glb"), "--format", "gltf"]) == 1
    assert "unknown character 'synthetic'" in capsys.readouterr().err


def test_export_gltf_validates(tmp_path, capsys, gltf_validator):
    from aomitsuba.character import load_character
    ch = load_character("procedural")
    model, _, _ = fitted(n_clusters=5, n_dims=5, n_vertices=ch.n_vertices)
    model = copy.copy(model)
    model.meta_ = {"character": "procedural", "character_hash": ch.content_hash}
    save_model(model, tmp_path / "p.npz")
    out = tmp_path / "p.glb"
    assert main(["export", str(tmp_path / "p.npz"), "--out", str(out), "--format", "gltf",
                 "--quantize", "u8", "--validate"]) == 0
    assert "glTF validator: 0 errors, 0 warnings" in capsys.readouterr().out


def test_export_regional_model(tmp_path, capsys):
    """A RegionalAO exports like a ClusteredAO: error increase, trimming, shader, evaluate."""
    _write_model_and_data(tmp_path, fitted_regional, "r.npz")
    out = tmp_path / "r.aoz"
    assert main(["export", str(tmp_path / "r.npz"), "--out", str(out), "--quantize", "u8",
                 "--dataset", str(tmp_path / "ds.npz")]) == 0
    text = capsys.readouterr().out
    assert f"{out}: {out.stat().st_size:,} bytes" in text and "increase +0.00" in text
    assert main(["evaluate", str(out), str(tmp_path / "ds.npz"), "--backend", "numpy"]) == 0
    capsys.readouterr()
    small = tmp_path / "t.aoz"
    budget = out.stat().st_size * 3 // 4
    assert main(["export", str(tmp_path / "r.npz"), "--out", str(small), "--quantize", "u8",
                 "--max-bytes", str(budget)]) == 0
    assert "trimmed: dims 3 -> 2" in capsys.readouterr().out and small.stat().st_size <= budget
    assert main(["export", str(tmp_path / "r.npz"), "--out", str(tmp_path / "r.glsl"), "--format", "glsl"]) == 0
    assert "#define AO_R 3" in (tmp_path / "r.glsl").read_text() and (tmp_path / "r.aoz").is_file()


def test_exporter_error_increase_of_a_regional_model(tmp_path):
    from aomitsuba.export.exporter import error_increase, export
    model, x, ao = fitted_regional()
    res = export(model, tmp_path / "r.aoz", "aoz", "f16")
    r = error_increase(model, res.model, x, ao)
    assert r["frames"] == len(x) and 0 < r["max_abs_diff_vs_f32"] < 1e-2
    assert abs(r["increase"]) < 1e-3 and res.n_vertices == 400
