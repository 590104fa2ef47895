import copy
import json
import zipfile

import numpy as np
import pytest
from _export_data import fitted, fitted_regional

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import quantize as qz
from aomitsuba.export.aoz import load_aoz, read_aoz, save_aoz
from aomitsuba.model import ClusteredAO


@pytest.mark.parametrize("fmt,scheme", [("f32", "column"), ("f16", "column"), ("u8", "column"),
                                        ("u8", "vertex_cluster")])
def test_round_trip(tmp_path, fmt, scheme):
    model, x, _ = fitted()
    model = copy.copy(model)
    model.meta_ = {"character": "synthetic", "character_hash": "0" * 16, "train_spp": 64}
    path = tmp_path / f"m.{fmt}.aoz"
    size = save_aoz(model, path, fmt, scheme)
    assert size == path.stat().st_size
    loaded = load_aoz(path)
    assert isinstance(loaded, ClusteredAO)
    assert loaded.get_params() == model.get_params()
    assert loaded.meta_ == model.meta_
    for n in ("centers_", "pca_components_", "feature_scale_", "n_dims_", "static_mask_", "ridge_"):
        assert np.array_equal(getattr(loaded, n), getattr(model, n))
    expect = qz.quantized_model(model, qz.quantize(model.coef_, model.static_mask_, fmt, scheme))
    assert np.array_equal(loaded.coef_, expect.coef_)
    assert np.array_equal(loaded.predict(x), expect.predict(x))
    m = loaded.export_manifest_
    assert m["quantization"]["format"] == fmt and m["character"]["hash"] == "0" * 16
    assert m["sizes"] == {"R": 1, "K": 4, "V": 400, "D": 3, "P": 12}


def test_baseline_and_model_io(tmp_path):
    """Baselines share the state; load_model_file opens .aoz; a loaded .aoz saves as .npz."""
    from aomitsuba.export import load_model_file as load_model
    from aomitsuba.model import StaticAO
    from aomitsuba.model.io import save_model
    _, x, ao = fitted()
    static = StaticAO().fit(x, ao)
    save_aoz(static, tmp_path / "s.aoz", "f16")
    loaded = load_model(tmp_path / "s.aoz")
    assert type(loaded) is StaticAO
    assert np.abs(loaded.predict(x[:3]) - static.predict(x[:3])).max() < 1e-3
    save_model(loaded, tmp_path / "s.npz")
    assert np.array_equal(load_model(tmp_path / "s.npz").coef_, loaded.coef_)


def test_files_shrink(tmp_path):
    model, _, _ = fitted()
    size = {f: save_aoz(model, tmp_path / f"{f}.aoz", f) for f in ("f32", "f16", "u8")}
    # a tiny model: fixed overhead (manifest, cluster arrays) is a good part of it
    coef32 = model.coef_[:, ~model.static_mask_].nbytes
    assert size["f32"] - size["f16"] > 0.4 * coef32 and size["f16"] - size["u8"] > 0.15 * coef32


def _saved_u8(fit, path):
    save_aoz(fit()[0], path, "u8")
    return path


@pytest.fixture
def good(tmp_path):
    return _saved_u8(fitted, tmp_path / "good.aoz")


def _rewrite(src, dst, change):
    """Copy the zip src to dst, passing each member's (name, bytes) through change."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            out = change(name, zin.read(name))
            if out is not None:
                zout.writestr(name, out)
    return dst


def test_truncated_file_rejected(good, tmp_path):
    data = good.read_bytes()
    for n in (10, len(data) // 2, len(data) - 30):
        bad = tmp_path / f"trunc{n}.aoz"
        bad.write_bytes(data[:n])
        with pytest.raises(AomitsubaError, match=rf"trunc{n}\.aoz: .*(truncated|corrupted)"):
            read_aoz(bad)


def test_flipped_byte_rejected(good, tmp_path):
    data = bytearray(good.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a deflated member: zip CRC or inflate fails
    bad = tmp_path / "flip.aoz"
    bad.write_bytes(bytes(data))
    with pytest.raises(AomitsubaError, match=r"flip\.aoz: .*corrupted"):
        read_aoz(bad)


def test_checksum_mismatch_rejected(good, tmp_path):
    def change(name, b):
        if name == "coef.data.npy":
            b = bytearray(b)
            b[-1] ^= 1
        return bytes(b)
    with pytest.raises(AomitsubaError, match="'coef.data' fails its sha256"):
        read_aoz(_rewrite(good, tmp_path / "sum.aoz", change))


def _edit_manifest(good, dst, edit):
    def change(name, b):
        if name != "manifest.json":
            return b
        m = json.loads(b)
        edit(m)
        return json.dumps(m).encode()
    return _rewrite(good, dst, change)


def test_wrong_version_rejected(good, tmp_path):
    bad = _edit_manifest(good, tmp_path / "v.aoz", lambda m: m.update(schema_version=99))
    with pytest.raises(AomitsubaError, match=r"v\.aoz: unsupported .aoz schema version 99"):
        read_aoz(bad)


def test_inconsistent_manifest_rejected(good, tmp_path):
    bad = _edit_manifest(good, tmp_path / "k.aoz", lambda m: m["sizes"].update(K=5))
    with pytest.raises(AomitsubaError, match=r"k\.aoz: .*shape"):
        read_aoz(bad)
    bad = _rewrite(good, tmp_path / "miss.aoz", lambda n, b: None if n == "centers_.npy" else b)
    with pytest.raises(AomitsubaError, match="'centers_' is missing"):
        read_aoz(bad)


def test_pickled_array_rejected(good, tmp_path):
    import hashlib
    import io
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    evil = buf.getvalue()

    def edit(m):
        m["arrays"]["centers_"].update(sha256=hashlib.sha256(evil).hexdigest())
    path = _edit_manifest(good, tmp_path / "p0.aoz", edit)
    bad = _rewrite(path, tmp_path / "p.aoz", lambda n, b: evil if n == "centers_.npy" else b)
    with pytest.raises(AomitsubaError, match="not a plain .npy"):
        read_aoz(bad)


def test_not_a_zip_and_missing(tmp_path):
    p = tmp_path / "x.aoz"
    p.write_text("hello")
    with pytest.raises(AomitsubaError, match=r"x\.aoz: not a readable"):
        read_aoz(p)
    with pytest.raises(AomitsubaError, match="no such file"):
        read_aoz(tmp_path / "none.aoz")


def test_wrong_dtype_rejected(good, tmp_path):
    import hashlib
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(good) as z:
        data = np.load(io.BytesIO(z.read("coef.scale.npy")))
    np.save(buf, data.astype(np.float64))
    raw = buf.getvalue()

    def edit(m):
        m["arrays"]["coef.scale"].update(dtype="float64", sha256=hashlib.sha256(raw).hexdigest())
    path = _edit_manifest(good, tmp_path / "d0.aoz", edit)
    bad = _rewrite(path, tmp_path / "d.aoz", lambda n, b: raw if n == "coef.scale.npy" else b)
    with pytest.raises(AomitsubaError, match=r"d\.aoz: array 'coef.scale' is float64; the u8 format stores float32"):
        read_aoz(bad)


def test_any_damage_is_a_clean_error(good, tmp_path):
    """Flipping any one byte or cutting the file anywhere never loads and never raises
    anything but a one-line AomitsubaError (zip CRCs and sha256 cover every byte that matters)."""
    data = good.read_bytes()
    rng = np.random.default_rng(0)
    bad = tmp_path / "dmg.aoz"
    for pos in rng.choice(len(data), 60, replace=False):
        b = bytearray(data)
        b[pos] ^= 1 << int(rng.integers(8))
        bad.write_bytes(bytes(b))
        try:
            read_aoz(bad)
        except AomitsubaError as e:
            assert "dmg.aoz" in str(e) and "\n" not in str(e)
        else:  # the zip format has a few bytes no reader checks (e.g. timestamps, comments)
            with zipfile.ZipFile(bad) as z:
                assert all(z.read(n) == zipfile.ZipFile(good).read(n) for n in z.namelist())


# ----- regional models (R regions; a ClusteredAO is R = 1) -----

def _same_params(a, b):
    pa, pb = a.get_params(), b.get_params()
    return np.array_equal(pa.pop("regions"), pb.pop("regions")) and pa == pb


@pytest.mark.parametrize("fmt,scheme", [("f32", "column"), ("f16", "column"), ("u8", "column"),
                                        ("u8", "vertex_cluster")])
def test_regional_round_trip(tmp_path, fmt, scheme):
    from aomitsuba.model import RegionalAO
    from aomitsuba.model.regional import PER_REGION
    model, x, _ = fitted_regional()
    path = tmp_path / f"r.{fmt}.aoz"
    save_aoz(model, path, fmt, scheme)
    loaded = load_aoz(path)
    assert isinstance(loaded, RegionalAO) and _same_params(loaded, model)
    assert np.array_equal(loaded.region_, model.region_) and loaded.region_.dtype == np.int32
    for n in PER_REGION:
        assert np.array_equal(getattr(loaded, "region_" + n), getattr(model, "region_" + n)), n
    assert np.array_equal(loaded.static_mask_, model.static_mask_)
    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme, region=model.region_)
    expect = qz.quantized_model(model, q)
    assert np.array_equal(loaded.coef_, expect.coef_)
    assert np.array_equal(loaded.predict(x), expect.predict(x))
    if fmt == "f32":
        assert np.array_equal(loaded.predict(x), model.predict(x))
    m = loaded.export_manifest_
    assert m["schema_version"] == 3 and m["model"]["class"] == "RegionalAO"
    assert m["sizes"] == {"R": 3, "K": 4, "V": 400, "D": 3, "P": 12}
    assert m["arrays"]["region"]["dtype"] == "uint8" and m["arrays"]["centers_"]["shape"] == [3, 4, 12]


def test_one_region_stores_no_region_index(tmp_path):
    """A ClusteredAO (and a RegionalAO of one region) is R = 1: no region array in the file."""
    from aomitsuba.model import RegionalAO
    model, x, ao = fitted()
    one = RegionalAO(n_clusters=4, n_dims=3, n_init=2).fit(x, ao)
    for m, name in ((model, "c.aoz"), (one, "r1.aoz")):
        save_aoz(m, tmp_path / name, "u8")
        aoz = read_aoz(tmp_path / name)
        assert "region" not in aoz.manifest["arrays"] and aoz.manifest["sizes"]["R"] == 1
        loaded = aoz.model()
        assert type(loaded) is type(m)
        assert np.array_equal(loaded.predict(x), qz.quantized_model(m, aoz.coef).predict(x))
    assert np.array_equal(load_aoz(tmp_path / "r1.aoz").region_, np.zeros(400, np.int32))


def test_schema_2_file_still_loads():
    """A file written before regions (schema 2, by the previous aomitsuba) loads as a ClusteredAO
    predicting what it did then."""
    from pathlib import Path
    data = Path(__file__).parent / "fixtures"
    model = load_aoz(data / "schema2_u8.aoz")
    expect = np.load(data / "schema2_u8_expect.npz")
    assert type(model) is ClusteredAO and model.export_manifest_["schema_version"] == 2
    assert model.centers_.shape == (3, 12) and model.pca_components_.shape == (3, 2, 12)
    # to float32 rounding: the recorded AO came from another CPU (BLAS kernels differ by 1 ulp)
    np.testing.assert_allclose(model.predict(expect["features"]), expect["ao"], rtol=0, atol=1e-6)


@pytest.fixture
def regional_file(tmp_path):
    return _saved_u8(fitted_regional, tmp_path / "reg.aoz")


def _replace_array(src, dst, name, a):
    """Copy the .aoz src to dst with array ``name`` replaced by ``a`` (manifest updated)."""
    import hashlib
    import io
    buf = io.BytesIO()
    np.save(buf, a)
    raw = buf.getvalue()

    def edit(m):
        m["arrays"][name].update(dtype=str(a.dtype), shape=list(a.shape),
                                 sha256=hashlib.sha256(raw).hexdigest())
    tmp = _edit_manifest(src, dst.with_suffix(".tmp"), edit)
    return _rewrite(tmp, dst, lambda n, b: raw if n == f"{name}.npy" else b)


def test_corrupt_regional_file_rejected(regional_file, tmp_path):
    with zipfile.ZipFile(regional_file) as z:
        region = np.load(__import__("io").BytesIO(z.read("region.npy")))
    bad = region.copy()
    bad[5] = 3  # R = 3: regions 0..2
    with pytest.raises(AomitsubaError, match=r"r3\.aoz: region index out of range 0\.\.2"):
        read_aoz(_replace_array(regional_file, tmp_path / "r3.aoz", "region", bad))
    with pytest.raises(AomitsubaError, match=r"ri\.aoz: array 'region' must be uint8 \[V=400\]"):
        read_aoz(_replace_array(regional_file, tmp_path / "ri.aoz", "region", region.astype(np.int32)))
    with pytest.raises(AomitsubaError, match=r"rc\.aoz: array \w+ has shape \(\d, .*expected"):
        read_aoz(_replace_array(regional_file, tmp_path / "rc.aoz", "centers_",
                                np.zeros((2, 4, 12), np.float32)))

    def drop_region(m):
        del m["arrays"]["region"]
    with pytest.raises(AomitsubaError, match=r"nr\.aoz: missing array 'region'"):
        read_aoz(_edit_manifest(regional_file, tmp_path / "nr.aoz", drop_region))
    with pytest.raises(AomitsubaError, match=r"cl\.aoz: 3 regions, but ClusteredAO has one"):
        read_aoz(_edit_manifest(regional_file, tmp_path / "cl.aoz",
                                lambda m: m["model"].update({"class": "ClusteredAO", "params": {}})))
    data = regional_file.read_bytes()
    for n in (len(data) // 3, len(data) - 10):
        cut = tmp_path / f"cut{n}.aoz"
        cut.write_bytes(data[:n])
        with pytest.raises(AomitsubaError, match=rf"cut{n}\.aoz: .*(truncated|corrupted)"):
            read_aoz(cut)
