"""The Table 1 experiment (experiments.table1.write_report, what scripts/table1.py
writes with), experiments.bench_bake and validate_pipeline (scripts/bench_bake.py, validate_pipeline.py) write their outputs atomically
(aomitsuba.atomic): a write that fails at the rename keeps the old file and leaves no temp file.

Table 1's result is measured on a tiny synthetic set; bench_bake's measurements are replaced by
stand-ins, so only its writing runs (no test reads a committed report).
"""

import importlib
import json
import os
from pathlib import Path
from types import SimpleNamespace

import pytest


def _script(name):
    """The library module behind ``scripts/<name>.py`` (the scripts are argparse shims)."""
    package = "aomitsuba.cli" if name == "validate_pipeline" else "experiments"
    return importlib.import_module(f"{package}.{name}")


def _fail_renames(monkeypatch):
    def fail(src, dst):
        raise OSError(f"disk full renaming {src}")
    monkeypatch.setattr(os, "replace", fail)  # Path.replace goes through it too


@pytest.fixture(scope="module")
def table1_result(tmp_path_factory):
    """The Table 1 experiment's result on a tiny synthetic set (one grid point)."""
    import numpy as np
    from model_data import smooth

    from experiments import table1
    d = tmp_path_factory.mktemp("t1w")
    x, ao, seq = smooth(f=300, v=30)
    paths = []
    for name, rows, spp in (("train", seq < 4, 256), ("test", seq >= 4, 4096)):
        paths.append(d / f"{name}.npz")
        np.savez(paths[-1], ao=ao[rows], std_error=np.full_like(ao[rows], 0.002), features=x[rows],
                 frame_index=np.arange(rows.sum()), labels=np.full(rows.sum(), "walk"), sequence=seq[rows],
                 attrs=json.dumps({"spp": spp}))
    return table1.run(*paths, grid=(5,), command="python scripts/table1.py ...")


def _run_table1(mod, out, res):
    return mod.write_report(res, out)


def _run_bench(mod, out):
    return mod.main(["--character", "procedural", "--out-dir", str(out)])


def _run_readme(mod, out):
    mod._write_readme(out, SimpleNamespace(name="procedural"), Path("ds.zarr"), out / "model.npz",
                      ["procedural", "--out", str(out)])


class _Measured(dict):
    """A stand-in measurement: the keys given, and 0.5 for any number the report reads."""

    def __missing__(self, key):
        return 0.5


def _bench_stand_in() -> dict:
    """What bench_bake's four measurements return, with stand-in numbers (only the writing runs)."""
    rows = [_Measured(sampler="sobol", spp=1024, replicates=k) for k in (2, 4)]
    return {"rays": _Measured(frames=[1, 2], variant="llvm_ad_rgb"),
            "noise": _Measured(frames=[1], seeds=[0, 1], rows=rows, float16_rounding=_Measured()),
            "time_per_frame": _Measured(), "crosscheck": _Measured(frames=[1], source="synth:1")}


def _patched(name, monkeypatch, table1_result):
    """The writer and (for the scripts) the script with its measurement replaced by a result."""
    if name == "table1":
        from experiments import table1
        return (table1, lambda mod, out: _run_table1(mod, out, table1_result), ("table1.md", "table1.json"),
                table1_result)
    mod = _script(name)
    if name == "bench_bake":
        rep = _bench_stand_in()
        for key, fn in (("rays", "bench_rays"), ("noise", "bench_noise"), ("time_per_frame", "bench_frames"),
                        ("crosscheck", "bench_crosscheck")):
            monkeypatch.setattr(mod, fn, lambda *a, _v=rep[key], **k: _v)
        return mod, _run_bench, ("bench_bake.json", "bench_bake.md"), rep
    return mod, _run_readme, ("README.md",), None


@pytest.mark.parametrize("name", ["table1", "bench_bake", "validate_pipeline"])
def test_outputs_are_written_whole(name, tmp_path, monkeypatch, table1_result):
    mod, run, files, res = _patched(name, monkeypatch, table1_result)
    out = tmp_path / "table1" if name == "table1" else tmp_path
    assert run(mod, out) in (0, None)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)  # no temp files left
    if name == "table1":
        assert json.loads((tmp_path / "table1.json").read_text()) == res
        assert (tmp_path / "table1.md").read_text() == mod.markdown(res)
    elif name == "bench_bake":
        got = json.loads((tmp_path / "bench_bake.json").read_text())
        assert got["noise"] == res["noise"] and got["character"]["name"] == "procedural"
    else:
        assert "validate_pipeline.py procedural --out" in (tmp_path / "README.md").read_text()


@pytest.mark.parametrize("name", ["table1", "bench_bake", "validate_pipeline"])
def test_failed_write_keeps_the_old_file_and_no_temp(name, tmp_path, monkeypatch, table1_result):
    mod, run, files, _ = _patched(name, monkeypatch, table1_result)
    out = tmp_path / "table1" if name == "table1" else tmp_path
    for f in files:
        (tmp_path / f).write_text("old")
    _fail_renames(monkeypatch)
    from aomitsuba.errors import AomitsubaError
    with pytest.raises(AomitsubaError, match="cannot write \\(disk full"):  # names the user's file
        run(mod, out)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)
    assert all((tmp_path / f).read_text() == "old" for f in files)
