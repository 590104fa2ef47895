"""scripts/table1_cmu.py draws the proxy model's points only from a report of the same sets."""

import json

import pytest
from _scripts import load_script

from aomitsuba.errors import AomitsubaError


def _res(train="data/a.zarr", test="data/b.zarr"):
    return {"train": {"path": train, "frames": 10}, "test": {"path": test, "frames": 5}}


def test_proxy_points_come_from_a_report_of_the_same_sets(tmp_path):
    t1 = load_script("table1_cmu")
    acc = tmp_path / "acc.json"
    acc.write_text(json.dumps({**_res(), "rows": {
        "proxy": {"bytes_per_vertex": 84.0, "mean_abs_error": 0.02},
        "proxy-u8": {"bytes_per_vertex": 22.0, "mean_abs_error": 0.021},
        "static": {"bytes_per_vertex": 4.0, "mean_abs_error": 0.08}}}))
    pts = t1.proxy_points(_res(), acc)
    assert [(p["label"], p["bytes"], p["error"]) for p in pts] == [("proxy", 84.0, 0.02), ("proxy-u8", 22.0, 0.021)]
    assert t1.proxy_points(_res(), None) == []
    with pytest.raises(AomitsubaError, match="its test set is data/b.zarr"):
        t1.proxy_points(_res(test="data/other.zarr"), acc)
