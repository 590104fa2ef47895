"""The with/without arm-clearance report (experiments.clearance): its estimators and page."""

import numpy as np

from aomitsuba.model import ClusteredAO, GlobalLinearAO, ProxyAO, RegionalAO, StaticAO
from aomitsuba.model.spheres import ProxyRig
from experiments.clearance import METHODS, _model, markdown


def test_every_method_name_makes_its_estimator():
    from aomitsuba.character import load_character
    ch = load_character("procedural")
    regions = np.zeros(ch.n_vertices, int)
    made = {n: _model(n, regions, ProxyRig.of(ch)) for n in METHODS}
    assert isinstance(made["static"], StaticAO) and isinstance(made["global-linear"], GlobalLinearAO)
    assert isinstance(made["proxy"], ProxyAO) and isinstance(made["regional(5,5)"], RegionalAO)
    c = made["clustered(5,5)"]
    assert isinstance(c, ClusteredAO) and (c.n_clusters, c.n_dims) == (5, 5)


def test_markdown_has_a_row_per_method_and_both_versions():
    rows = {m: {"mean_abs_error": 0.01 * (i + 1), "hands": 0.02, "walk": 0.03, "per_subject": {"3": 0.01}}
            for i, m in enumerate(METHODS)}
    version = {"test": "t.zarr", "gt_noise": 0.001, "rows": rows, "forearm_hand_in_body_per_frame": 12.5,
               "frames_with_forearm_hand_in_body": 0.4, "inside_per_frame": 200.0, "arms_in_body_per_frame": 100.0}
    res = {"versions": {"as retargeted": version, "arms cleared": {**version, "forearm_hand_in_body_per_frame": 0.5}},
           "turned": {"frames_turned": 0.3, "mean_deg": 2.0, "mean_deg_where_turned": 6.0, "max_deg": 30.0,
                      "p90_deg": 8.0}}
    page = markdown(res, "python scripts/clearance_cmu.py ...")
    assert "held-out-subject protocol" in page
    for m in METHODS:
        assert f"| {m} | {rows[m]['mean_abs_error']:.4f} |" in page
    assert "| arms cleared | `t.zarr` | 0.5 |" in page and "turned on 30% of the test frames" in page
