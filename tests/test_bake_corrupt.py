"""Corrupt datasets: every reader refuses them in one line, `dataset verify` names the chunks,
and a rerun of the bake re-bakes exactly the damaged chunks (bit-identical to the original)."""

import json
import shutil

import numpy as np
import pytest
import zarr

from aomitsuba.bake.dataset import Dataset
from aomitsuba.cli import main

BAKE = ["bake", "--character", "procedural", "--motion", "synth:120:2", "--spp", "8", "--frames", "::4",
        "--chunk-frames", "10"]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("corrupt") / "base.zarr"
    assert main(BAKE + ["--out", str(d)]) == 0
    return d


def _copy(base, tmp_path):
    t = tmp_path / "t.zarr"
    shutil.copytree(base, t)
    return t


def _one_line_error(capsys, *args) -> str:
    capsys.readouterr()
    assert main(list(args)) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def _silently_change(t, name="ao"):
    g = zarr.open_group(str(t), mode="r+", zarr_format=3)
    a = g[name][12:13]
    g[name][12:13] = (a + 1).astype(a.dtype) if a.dtype.kind in "iu" else (a * 0.5).astype(a.dtype)


def test_a_changed_value_that_still_decodes_is_caught_and_rebaked(base, tmp_path, capsys):
    t = _copy(base, tmp_path)
    _silently_change(t)
    for args in (["fit", str(t), "--out", str(tmp_path / "m.npz")],
                 ["dataset", "export", str(t), "--out", str(tmp_path / "d.npz")],
                 ["dataset", "verify", str(t)]):
        err = _one_line_error(capsys, *args)
        assert "fail their checksums" in err and "chunk 1 (ao)" in err
    assert not (tmp_path / "m.npz").exists() and not (tmp_path / "d.npz").exists()
    assert main(BAKE + ["--out", str(t)]) == 0
    assert "failed their checksums (1); baked them again" in capsys.readouterr().out
    assert main(["dataset", "verify", str(t)]) == 0
    np.testing.assert_array_equal(Dataset.open(t).ao, Dataset.open(base).ao)


@pytest.mark.parametrize("name", ["labels", "std_error", "features", "rotations", "sequence"])
def test_every_per_frame_array_is_checked(base, tmp_path, capsys, name):
    t = _copy(base, tmp_path)
    _silently_change(t, name)
    err = _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))
    assert f"chunk 1 ({name})" in err
    assert f"chunk 1 ({name})" in _one_line_error(capsys, "dataset", "info", str(t))


def test_truncated_and_deleted_chunk_files(base, tmp_path, capsys):
    t = _copy(base, tmp_path)
    chunk = next(p for p in sorted((t / "ao").rglob("*")) if p.is_file() and p.name != "zarr.json")
    chunk.write_bytes(chunk.read_bytes()[:20])
    assert "fail their checksums" in _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))
    t2 = tmp_path / "t2.zarr"
    shutil.copytree(base, t2)
    victim = next(p for p in sorted((t2 / "labels").rglob("*")) if p.is_file() and p.name != "zarr.json")
    victim.unlink()
    assert "fail their checksums" in _one_line_error(capsys, "dataset", "verify", str(t2))
    assert main(BAKE + ["--out", str(t2)]) == 0
    assert main(["dataset", "verify", str(t2)]) == 0


@pytest.mark.parametrize("edit,needle", [
    (lambda a: a.update(n_frames="forty"), "n_frames"),
    (lambda a: a.pop("n_frames"), "n_frames"),
    (lambda a: a.update(chunk_frames=0), "chunk_frames"),
    (lambda a: a.update(classes=[]), "classes"),
    (lambda a: a.pop("motions"), "motions"),
])
def test_bad_attributes_are_one_line(base, tmp_path, capsys, edit, needle):
    t = _copy(base, tmp_path)
    meta = json.loads((t / "zarr.json").read_text())
    edit(meta["attributes"])
    (t / "zarr.json").write_text(json.dumps(meta))
    assert needle in _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))


def test_bad_array_metadata_is_one_line(base, tmp_path, capsys):
    t = _copy(base, tmp_path)
    (t / "ao" / "zarr.json").write_text("{garbage")
    _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))
    t2 = tmp_path / "t2.zarr"
    shutil.copytree(base, t2)
    meta = json.loads((t2 / "features" / "zarr.json").read_text())
    meta["shape"][1] += 1
    (t2 / "features" / "zarr.json").write_text(json.dumps(meta))
    assert "features" in _one_line_error(capsys, "fit", str(t2), "--out", str(tmp_path / "m.npz"))
