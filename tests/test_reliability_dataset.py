"""Issue 34, item 5: datasets you can trust. The store's attributes are under a checksum, each
chunk's marker records the chunk's identity, and `dataset verify` (and every reader) refuses
edited attributes, chunks swapped within the store or copied from another bake, misplaced or
edited markers, and finished chunks whose marker is gone; a rerun of the bake repairs them."""

import json
import shutil

import numpy as np
import pytest

from aomitsuba.bake.dataset import Dataset
from aomitsuba.cli import main

BAKE = ["bake", "--character", "procedural", "--motion", "synth:120:2", "--spp", "8", "--frames", "::4",
        "--chunk-frames", "10"]


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("trust")
    assert main(BAKE + ["--out", str(d / "base.zarr")]) == 0
    assert main(BAKE + ["--seed", "7", "--out", str(d / "other.zarr")]) == 0   # same layout, other bake
    return d / "base.zarr", d / "other.zarr"


def _copy(src, tmp_path, name="t.zarr"):
    t = tmp_path / name
    shutil.copytree(src, t)
    return t


def _one_line_error(capsys, *args) -> str:
    capsys.readouterr()
    assert main(list(args)) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def _edit_attrs(t, edit):
    meta = json.loads((t / "zarr.json").read_text())
    edit(meta["attributes"])
    (t / "zarr.json").write_text(json.dumps(meta))


def _chunk_files(t, chunk):
    """{relative path: bytes} of every array's chunk file of ``chunk`` (zarr v3 ``c/<chunk>/...``)."""
    out = {}
    for array in sorted(p for p in t.iterdir() if p.is_dir() and (p / "zarr.json").exists()):
        for f in (array / "c" / str(chunk)).rglob("*") if (array / "c" / str(chunk)).exists() else []:
            if f.is_file():
                out[f.relative_to(t / array.name / "c" / str(chunk)), array.name] = f.read_bytes()
    return out


def _put_chunk(t, chunk, files):
    for (rel, array), data in files.items():
        p = t / array / "c" / str(chunk) / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)


def test_a_fresh_store_verifies(stores, capsys):
    base, _ = stores
    capsys.readouterr()
    assert main(["dataset", "verify", str(base)]) == 0
    assert "3 finished chunks intact (30 frames)" in capsys.readouterr().out
    assert "attrs_sha256" in Dataset.open(base).attrs


@pytest.mark.parametrize("edit", [
    lambda a: a.update(classes=list(reversed(a["classes"]))),
    lambda a: a["motions"][0].update(source="somewhere else"),
    lambda a: a.update(spp=1024),
    lambda a: a.update(seed=3),
    lambda a: a.update(n_frames=20),
    lambda a: a.update(chunk_frames=5),
])
def test_edited_attributes_are_refused_by_readers_and_verify(stores, tmp_path, capsys, edit):
    t = _copy(stores[0], tmp_path)
    _edit_attrs(t, edit)
    for args in (["dataset", "verify", str(t)], ["dataset", "info", str(t)],
                 ["fit", str(t), "--out", str(tmp_path / "m.npz")]):
        assert "attributes fail their checksum" in _one_line_error(capsys, *args)
    assert not (tmp_path / "m.npz").exists()


def test_chunks_swapped_within_the_store_are_caught(stores, tmp_path, capsys):
    t = _copy(stores[0], tmp_path)
    zero, one = _chunk_files(t, 0), _chunk_files(t, 1)
    assert zero and len(zero) == len(one)
    _put_chunk(t, 0, one)
    _put_chunk(t, 1, zero)
    m0, m1 = (json.loads((t / "done" / f"{c:08d}.json").read_text()) for c in (0, 1))
    keys = ("arrays", "sha256", "identity")   # the markers follow their data, renumbered to fit
    (a0, a1) = ({k: m[k] for k in keys} for m in (m0, m1))
    m0.update(a1)
    m1.update(a0)
    for c, m in ((0, m0), (1, m1)):
        (t / "done" / f"{c:08d}.json").write_text(json.dumps(m))
    err = _one_line_error(capsys, "dataset", "verify", str(t))
    assert "chunk 0 (identity" in err and "chunk 1 (identity" in err
    assert "identity" in _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))


def test_a_chunk_copied_from_another_bake_is_caught_and_rebaked(stores, tmp_path, capsys):
    base, other = stores
    t = _copy(base, tmp_path)
    _put_chunk(t, 1, _chunk_files(other, 1))
    shutil.copy(other / "done" / "00000001.json", t / "done" / "00000001.json")
    assert "chunk 1 (identity: a chunk of another place or another bake)" in _one_line_error(
        capsys, "dataset", "verify", str(t))
    assert main(BAKE + ["--out", str(t)]) == 0
    assert main(["dataset", "verify", str(t)]) == 0
    np.testing.assert_array_equal(Dataset.open(t).ao, Dataset.open(base).ao)


def test_a_moved_or_edited_marker_is_caught(stores, tmp_path, capsys):
    t = _copy(stores[0], tmp_path)
    shutil.copy(t / "done" / "00000000.json", t / "done" / "00000002.json")
    assert "chunk 2 (its marker is chunk 0's" in _one_line_error(capsys, "dataset", "verify", str(t))
    (t / "done" / "00000002.json").write_text("[1, 2]")
    assert "chunk 2 (its marker is not a JSON object)" in _one_line_error(capsys, "dataset", "verify", str(t))


@pytest.mark.parametrize("lose", ["one marker", "done/"])
def test_a_finished_chunk_whose_marker_is_gone_is_reported_and_rebaked(stores, tmp_path, capsys, lose):
    t = _copy(stores[0], tmp_path)
    if lose == "one marker":
        (t / "done" / "00000001.json").unlink()
    else:
        shutil.rmtree(t / "done")
        (t / "done").mkdir()
    err = _one_line_error(capsys, "dataset", "verify", str(t))
    assert ("chunk(s) 1 " if lose == "one marker" else "chunk(s) 0, 1, 2 ") in err and "marker" in err
    assert "marker" in _one_line_error(capsys, "fit", str(t), "--out", str(tmp_path / "m.npz"))
    assert main(BAKE + ["--out", str(t)]) == 0
    assert main(["dataset", "verify", str(t)]) == 0
    np.testing.assert_array_equal(Dataset.open(t).ao, Dataset.open(stores[0]).ao)


def test_huge_zarr_metadata_is_refused_before_reading(stores, tmp_path, capsys):
    t = _copy(stores[0], tmp_path)
    with open(t / "zarr.json", "ab") as f:
        f.truncate(65 << 20)   # sparse: no disk used
    assert "bytes of metadata; refused" in _one_line_error(capsys, "dataset", "verify", str(t))
