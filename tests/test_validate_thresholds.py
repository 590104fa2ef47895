"""Threshold files and verdicts."""

import math

import pytest

from aomitsuba.errors import AomitsubaError
from aomitsuba.validate.thresholds import THRESHOLDS, judge, load_thresholds


def test_defaults_and_overrides(tmp_path):
    d = load_thresholds(None)
    assert set(d) == set(THRESHOLDS)
    p = tmp_path / "t.toml"
    p.write_text("vertex_mae = 0.05\npop = 3\n")
    t = load_thresholds(p)
    assert t["vertex_mae"] == 0.05 and t["pop"] == 3.0 and t["camera_iou"] == d["camera_iou"]
    j = tmp_path / "t.json"
    j.write_text('{"image_mae": 0.1}')
    assert load_thresholds(j)["image_mae"] == 0.1


@pytest.mark.parametrize("text, match", [
    ("vertex_mea = 0.1\n", "unknown threshold 'vertex_mea'"),
    ("vertex_mae = 'low'\n", "must be a finite number"),
    ("vertex_mae = true\n", "must be a finite number"),
    ("vertex_mae = nan\n", "must be a finite number"),
    ("pop = \n", r"t.toml:1: not valid TOML"),
])
def test_bad_files_name_the_file(tmp_path, text, match):
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(AomitsubaError, match=match):
        load_thresholds(p)


def test_missing_file(tmp_path):
    with pytest.raises(AomitsubaError, match="no such thresholds file"):
        load_thresholds(tmp_path / "none.toml")


def test_judge_directions_and_unmeasured():
    limits = load_thresholds(None)
    v = judge({"vertex_mae": limits["vertex_mae"] * 2, "camera_iou": 0.999, "pop": math.nan}, limits)
    assert v["vertex_mae"]["passed"] is False and v["camera_iou"]["passed"] is True
    assert v["pop"]["passed"] is None and v["static_ratio"]["passed"] is None
    assert v["camera_iou"]["direction"] == "min" and v["vertex_mae"]["direction"] == "max"
    assert judge({"vertex_mae": limits["vertex_mae"]}, limits)["vertex_mae"]["passed"] is True  # limit inclusive


def test_real_motion_profile_overrides_only_absolute_limits():
    """The real-motion thresholds file changes the three absolute error limits and keeps every
    relative one at its default (docs/real_motion_protocol.md)."""
    from aomitsuba.validate.thresholds import REAL_MOTION_THRESHOLDS, THRESHOLDS, load_thresholds
    limits, defaults = load_thresholds(REAL_MOTION_THRESHOLDS), load_thresholds(None)
    changed = {k for k in THRESHOLDS if limits[k] != defaults[k]}
    assert changed == {"vertex_mae", "heldout_vertex_mae", "image_mae"}
    assert all(limits[k] > defaults[k] for k in changed)
