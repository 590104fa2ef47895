"""Every model family exports through its registered family (aomitsuba.export.family): the
formats never switch on a model's type, so a new family is one module and its registration."""

import json
import zipfile

import numpy as np
import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import aoz, family
from aomitsuba.model import ClusteredAO
from aomitsuba.model.protocol import FAMILIES


def test_every_model_family_has_an_exporter():
    assert set(family.families()) == set(FAMILIES)
    assert family.of(ClusteredAO()).name == "clustered"
    with pytest.raises(AomitsubaError, match="no exporter for object"):
        family.of(object())


def test_a_new_family_is_one_registration(tmp_path, monkeypatch):
    """A made-up family: ``.aoz`` writing and reading go through its functions alone."""
    class Constant:                    # a model of a new family: one AO value per vertex
        family = "constant"

        def __init__(self, ao):
            self.ao = np.asarray(ao, np.float32)

    def content(model, fmt, scheme):
        return {"ao": model.ao}, {"kind": "constant", "model": {"class": "Constant"}, "sizes": {"V": len(model.ao)},
                                  "quantization": {"format": fmt}}

    def read(path, m, arrays):
        return aoz.Aoz(str(path), {}, None, m, Constant(arrays["ao"]))

    unused = [None] * 8
    monkeypatch.setitem(family._FAMILIES, "constant", family.Family("constant", content, read, *unused))
    path = tmp_path / "c.aoz"
    aoz.write_atomic(path, aoz.aoz_bytes(Constant([0.25, 0.5, 1.0])))
    back = aoz.load_aoz(path)
    assert type(back).__name__ == "Constant" and back.ao.tolist() == [0.25, 0.5, 1.0]
    monkeypatch.delitem(family._FAMILIES, "constant")
    with pytest.raises(AomitsubaError, match=r"c\.aoz: unknown model kind 'constant'"):
        aoz.load_aoz(path)             # a file of a family this build does not read: one line


def test_a_file_of_an_unknown_kind_is_refused_in_one_line(tmp_path):
    rng = np.random.default_rng(0)
    m = ClusteredAO(2, 1).fit(rng.normal(size=(30, 3)), rng.uniform(size=(30, 4)))
    good = tmp_path / "m.aoz"
    aoz.save_aoz(m, good)
    bad = tmp_path / "bad.aoz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == aoz.MANIFEST:
                data = json.dumps({**json.loads(data), "kind": "spline"}).encode()
            dst.writestr(item, data)
    with pytest.raises(AomitsubaError, match=r"bad\.aoz: unknown model kind 'spline' \(this aomitsuba reads clustered, proxy\)"):
        aoz.load_aoz(bad)
    np.testing.assert_array_equal(aoz.load_aoz(good).predict(np.zeros((1, 3))), m.predict(np.zeros((1, 3))))
