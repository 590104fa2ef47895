import numpy as np
import pytest
from model_data import smooth

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import ClusteredAO, GlobalLinearAO, NearestClusterAO, StaticAO
from aomitsuba.model.io import load_model, model_bytes, save_model
from aomitsuba.model.state import state_bytes


@pytest.fixture(scope="module")
def data():
    return smooth()


@pytest.mark.parametrize("model", [ClusteredAO(4, 3, n_blend=2), NearestClusterAO(3, 2),
                                   GlobalLinearAO(), StaticAO()], ids=lambda m: type(m).__name__)
def test_round_trip(tmp_path, data, model):
    x, ao, _ = data
    model.fit(x, ao)
    model.meta_ = {"character_hash": "abc", "train_spp": 256}
    path = save_model(model, tmp_path / "m.npz")
    back = load_model(path)
    assert type(back) is type(model) and back.get_params() == model.get_params()
    assert back.meta_ == model.meta_
    np.testing.assert_array_equal(back.predict(x), model.predict(x))
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]        # no temp files left


def test_model_bytes_counts_static_vertices_once(data):
    x, ao, _ = data
    m = ClusteredAO(4, 3).fit(x, ao)
    k, v, d1 = m.coef_.shape
    n_static = int(m.static_mask_.sum())
    assert n_static == 30
    assert model_bytes(m) == state_bytes(4, 3, 8, 300, 30)
    assert model_bytes(m) - state_bytes(4, 3, 8, 300, 0) == -4 * n_static * (k * d1 - 1)


def _saved(tmp_path, data):
    x, ao, _ = data
    return save_model(ClusteredAO(3, 2).fit(x, ao), tmp_path / "m.npz")


def test_truncated_file_is_rejected(tmp_path, data):
    path = _saved(tmp_path, data)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(AomitsubaError, match=r"m\.npz: not a readable model file"):
        load_model(path)


def test_flipped_byte_is_rejected(tmp_path, data):
    path = _saved(tmp_path, data)
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(AomitsubaError, match=r"m\.npz: (not a readable|checksum mismatch)"):
        load_model(path)


def test_edited_array_fails_the_checksum(tmp_path, data):
    path = _saved(tmp_path, data)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["coef_"] = arrays["coef_"] * 1.01
    np.savez(path, **arrays)
    with pytest.raises(AomitsubaError, match="checksum mismatch"):
        load_model(path)


def test_version_and_format_are_checked(tmp_path, data):
    path = _saved(tmp_path, data)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(path, **{**arrays, "version": np.array(99)})
    with pytest.raises(AomitsubaError, match="version 99 is not supported"):
        load_model(path)
    np.savez(path, **{**arrays, "format": np.array("something-else")})
    with pytest.raises(AomitsubaError, match="not an aomitsuba model"):
        load_model(path)


def test_missing_file_and_unfitted_model(tmp_path):
    with pytest.raises(AomitsubaError, match="no such model file"):
        load_model(tmp_path / "nope.npz")
    with pytest.raises(AomitsubaError, match="fitted"):
        save_model(ClusteredAO(), tmp_path / "x.npz")


def test_version_1_files_load_without_clamp(tmp_path, data):
    from aomitsuba.model.io import _checksum
    x, ao, _ = data
    model = ClusteredAO(3, 2, y_margin=None).fit(x, ao)
    path = save_model(model, tmp_path / "m.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k not in ("checksum", "y_lo_", "y_hi_")}
    arrays["version"] = np.array(1, np.int64)
    arrays["params"] = np.array('{"n_clusters": 3, "n_dims": 2, "n_blend": 3, "blend_width": 0.5, '
                                '"ridge": "gcv", "static_tol": 0.001, "random_state": 0, "n_init": 4}')
    arrays["checksum"] = np.array(_checksum(arrays))
    np.savez(tmp_path / "v1.npz", **arrays)
    back = load_model(tmp_path / "v1.npz")
    assert np.isneginf(back.y_lo_).all() and np.isposinf(back.y_hi_).all()
    far = x[:4] * 30
    np.testing.assert_array_equal(back.predict(far), model.predict(far))


def test_clamp_ranges_survive_aoz_export(tmp_path, data):
    from aomitsuba.export import load_model_file
    from aomitsuba.export.aoz import save_aoz
    x, ao, _ = data
    model = ClusteredAO(3, 2).fit(x, ao)
    save_aoz(model, tmp_path / "m.aoz")
    back = load_model_file(tmp_path / "m.aoz")
    np.testing.assert_array_equal(back.y_lo_, model.y_lo_)
    np.testing.assert_array_equal(back.y_hi_, model.y_hi_)
    far = x[:4] * 30
    np.testing.assert_array_equal(back.predict(far), model.predict(far))


def test_model_stage_does_not_open_aoz_files(tmp_path):
    """An .aoz is the export stage's format: model.io refuses it in one line, the export stage's
    load_model_file opens both kinds."""
    path = tmp_path / "m.aoz"
    path.write_bytes(b"x")
    with pytest.raises(AomitsubaError, match="opens with aomitsuba.export.load_model_file"):
        load_model(path)
