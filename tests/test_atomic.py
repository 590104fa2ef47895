import json

import numpy as np
import pytest

from aomitsuba import atomic


def test_atomic_path_renames_on_success_and_keeps_suffix(tmp_path):
    path = tmp_path / "arrays.npz"
    path.write_bytes(b"old")
    with atomic.atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".npz" and tmp != path
        np.savez(tmp, x=np.arange(3))     # savez would append ".npz" to any other suffix
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arrays.npz"]
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))


def test_exception_keeps_old_file_and_removes_temp(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic.atomic_path(path) as tmp:
            tmp.write_text("half a fi")
            raise RuntimeError("boom")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_failing_serialisation_leaves_nothing_behind(tmp_path):
    path = tmp_path / "m.json"
    with pytest.raises(ValueError):
        atomic.write_json(path, {"x": float("nan")}, allow_nan=False)
    assert list(tmp_path.iterdir()) == []


def test_write_helpers(tmp_path):
    atomic.write_bytes(tmp_path / "a.bin", b"\x00\x01")
    atomic.write_text(tmp_path / "b.txt", "h\u00e9\n")
    atomic.write_json(tmp_path / "c.json", {"b": 1, "a": [2]}, sort_keys=True)
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "b.txt").read_bytes() == "h\u00e9\n".encode()
    assert (tmp_path / "c.json").read_text() == json.dumps({"a": [2], "b": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.txt", "c.json"]


def test_missing_folder_is_made_and_an_unwritable_path_is_one_error(tmp_path):
    atomic.write_bytes(tmp_path / "new" / "x.bin", b"x")
    assert (tmp_path / "new" / "x.bin").read_bytes() == b"x"
    (tmp_path / "file").write_text("not a folder")
    from aomitsuba.errors import AomitsubaError
    with pytest.raises(AomitsubaError, match=f"{tmp_path / 'file' / 'x.bin'}: cannot create its folder"):
        atomic.write_bytes(tmp_path / "file" / "x.bin", b"x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "new"]
