"""`aomitsuba validate` end to end on the procedural scene: bake, fit, validate, open in Chromium.

Small on purpose (200 frames at 64 spp, half-size images, a 512-spp reference of 6 frames,
small grids): about half a minute. At this size the GT's own noise is ~0.015 (mean abs
error of 64 spp against the reference), so the absolute accuracy limits, set for real bakes,
(and the gain over the static baseline) are relaxed in the 'good model' run; the static model
fails the default thresholds.
"""

import json
import re

import pytest

from aomitsuba.cli import main
from aomitsuba.validate.browser import find_chromium

SMALL = ["--scene", "procedural", "--image-frames", "1", "--image-spp", "64", "--image-scale", "0.5",
         "--cameras", "front,armpit", "--ref-spp", "512", "--ref-frames", "6", "--bake-spps", "16,64",
         "--noise-spps", "16,64", "--noise-frames", "40", "--grid-clusters", "1,5,10", "--grid-dims", "0,5",
         "--tiny-multiples", "1,3", "--timing-repeats", "2"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("validate")
    ds = d / "ds.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:1800:0", "--out", str(ds),
                 "--spp", "64", "--frames", "::9"]) == 0
    assert main(["fit", str(ds), "--out", str(d / "good.npz"), "--clusters", "5", "--dims", "5"]) == 0
    assert main(["fit", str(ds), "--out", str(d / "static.npz"), "--method", "static"]) == 0
    return d


def _check_folder(out):
    html = (out / "report.html").read_text()
    srcs = re.findall(r'<img src="([^"]+)"', html)
    assert len(srcs) >= 15
    for s in srcs:
        assert not s.startswith(("/", "http")) and (out / s).is_file(), s  # self-contained folder
    m = json.loads((out / "metrics.json").read_text())
    for section in ("data", "model", "accuracy", "views", "speed_accuracy", "table1", "stability", "thresholds"):
        assert section in m
    if find_chromium() is not None:
        assert m["browser"]["checked"] and m["browser"]["loaded"] == m["browser"]["images"] == len(srcs)
        assert (out / "screenshot.png").stat().st_size > 10_000
    return m


def test_static_model_fails_default_thresholds(data, capsys):
    out = data / "rep_static"
    rc = main(["validate", str(data / "static.npz"), str(data / "ds.zarr"), "--out", str(out), *SMALL])
    assert rc == 1
    assert "FAIL" in capsys.readouterr().out
    m = _check_folder(out)
    t = m["thresholds"]
    assert m["passed"] is False
    assert t["static_ratio"]["passed"] is False and t["vertex_mae"]["passed"] is False
    assert t["pop"]["passed"] is None  # one cluster: no switches to measure
    assert m["command"].startswith("aomitsuba validate") and str(data / "static.npz") in m["command"]


def _validate_relaxed(data, tmp_path, model: str, out: str) -> dict:
    """Validate ``data/model`` on the tiny dataset with relaxed accuracy limits: the 64-spp
    GT's noise alone is ~0.015, a floor under every error, which also compresses the model's
    gain over the static baseline (static stays at ratio 1 regardless). Asserts it passes."""
    limits = tmp_path / "limits.toml"
    limits.write_text("vertex_mae = 0.05\nheldout_vertex_mae = 0.05\nimage_mae = 0.05\nstatic_ratio = 0.75\n")
    rc = main(["validate", str(data / model), str(data / "ds.zarr"), "--out", str(data / out),
               "--thresholds", str(limits), *SMALL])
    m = _check_folder(data / out)
    assert rc == 0, {k: v for k, v in m["thresholds"].items() if v["passed"] is False}
    return m


def test_good_model_report(data, tmp_path):
    m = _validate_relaxed(data, tmp_path, "good.npz", "rep_good")
    assert m["passed"] is True
    assert m["model"]["fitted_on_test_frames"] is True  # `aomitsuba fit` used every frame
    assert m["views"]["mean"]["model_vs_gt"]["mae"] > 0
    assert m["thresholds"]["camera_iou"]["value"] > 0.99
    # the clustered model beats the static baseline refitted on the same training frames
    assert m["accuracy"]["refit_on_train"]["mae"] < m["accuracy"]["static_on_test"]["mae"]
    _check_refit_got_groups(data / "good.npz", data / "ds.zarr", m)
    methods = {p["method"] for p in m["speed_accuracy"]["points"]}
    assert methods == {"static", "global-linear", "nearest-cluster", "clustered+MLS", "model", "GT bake"}
    assert any(p["pareto_time"] for p in m["speed_accuracy"]["points"])
    assert m["command"].startswith("aomitsuba validate") and "--thresholds" in m["command"]


def test_regional_model_report(data, tmp_path):
    """A RegionalAO validates like any model: its switches are those of any region's nearest
    cluster, and its held-out refit is regional too."""
    assert main(["fit", str(data / "ds.zarr"), "--out", str(data / "regional.npz"), "--method", "regional",
                 "--clusters", "5", "--dims", "5"]) == 0
    m = _validate_relaxed(data, tmp_path, "regional.npz", "rep_regional")
    assert m["model"]["estimator"] == "RegionalAO"
    assert m["thresholds"]["pop"]["passed"] is True and m["thresholds"]["pop"]["value"] > 0


def test_proxy_model_report(data, tmp_path):
    """The proxy-sphere model validates like any model, from the dataset's skinning matrices;
    the cluster-only studies (switches, distance to the nearest cluster) say why they are not
    measured, and its held-out refit is a proxy model."""
    assert main(["fit", str(data / "ds.zarr"), "--out", str(data / "proxy.npz"), "--method", "proxy"]) == 0
    m = _validate_relaxed(data, tmp_path, "proxy.npz", "rep_proxy")
    assert m["model"]["estimator"] == "ProxyAO" and m["model"]["clusters"] is None
    assert m["thresholds"]["pop"]["passed"] is None and "no pose clusters" in m["stability"]["transitions"]["reason"]
    assert m["stability"]["extrapolation"]["far_near_ratio"] is None
    assert m["accuracy"]["refit_on_train"]["mae"] < m["accuracy"]["static_on_test"]["mae"]
    labels = [p["label"] for p in m["speed_accuracy"]["points"] if p["method"] == "model"]
    assert labels and labels[0].startswith("model proxy (")


def _check_refit_got_groups(model_path, ds_path, m):
    """The refit's ridge lambdas are those of a fit given the training sequences as groups
    (group CV), not GCV's."""
    import numpy as np

    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.export import load_model_file as load_model
    from aomitsuba.model import ClusteredAO
    from aomitsuba.validate.stability import holdout_split

    ds = Dataset.open(ds_path)
    train = ~holdout_split(ds.labels, ds.sequence, m["settings"]["test_fraction"])
    params = load_model(model_path).get_params()
    x, a, g = ds.features[train], ds.ao[train], ds.sequence[train]
    with_groups = ClusteredAO(**params).fit(x, a, groups=g).ridge_
    gcv = ClusteredAO(**params).fit(x, a).ridge_
    got = np.array(m["accuracy"]["refit_on_train"]["ridge"])
    np.testing.assert_allclose(got, with_groups, rtol=1e-9)
    assert not np.allclose(got, gcv, rtol=1e-3)


def test_hold_out_by_label_pattern(data, tmp_path):
    """Settings.hold_out: exactly the frames whose label matches are the test set (not the
    default split); the refit and the reference bake use it; the report states the protocol."""
    import numpy as np

    from aomitsuba.model import ClusteredAO
    from aomitsuba.validate.inputs import load_inputs
    from aomitsuba.validate.report import Settings, run_validation
    from aomitsuba.validate.stability import holdout_split

    inp = load_inputs(data / "good.npz", data / "ds.zarr", "procedural")
    subject = (inp.sequence % 4).astype(str)  # mocap-like labels <class>:s<subject>
    inp.labels = np.char.add(np.char.add(inp.labels.astype(str), ":s"), subject)
    expect = subject == "0"
    assert not np.array_equal(expect, holdout_split(inp.labels, inp.sequence, 0.25))
    s = Settings(hold_out=("*:s0",), image_frames=1, image_spp=64, image_scale=0.5, cameras=("front",),
                 ref_spp=512, ref_frames=6, bake_spps=(16, 64), noise_spps=(16, 64), noise_frames=40,
                 grid_clusters=(5,), grid_dims=(5,), tiny_multiples=(1,), timing_repeats=1, browser=False)
    m = run_validation(inp, tmp_path / "rep", s)
    p = m["protocol"]
    assert p["kind"] == "hold_out" and p["hold_out"] == ["*:s0"] and m["skipped"] == {}
    assert p["test_frames"] == m["data"]["test_frames"] == expect.sum()
    assert p["train_frames"] == m["data"]["train_frames"] == (~expect).sum()
    assert (p["test_sequences"], p["train_sequences"], p["sequences_in_both"]) == (5, 15, 0)
    assert p["test_labels"] == sorted(np.unique(inp.labels[expect]))
    assert set(m["reference"]["frames"]) <= set(np.flatnonzero(expect).tolist())
    assert set(m["accuracy"]["per_class"]) == set(p["test_labels"])
    # the held-out-class study holds out motion classes, not the subject-tagged labels (whose
    # test frames never train anyway: that ratio would be 1 by construction)
    ho = m["stability"]["held_out_class"]["classes"]
    assert set(ho) == {c.split(":s")[0] for c in p["test_labels"]}
    assert all(r["ratio"] != 1.0 for r in ho.values())
    # the refit is that of the other frames, their sequences as groups
    x, a, g = inp.features[~expect], inp.ao[~expect], inp.sequence[~expect]
    ridge = ClusteredAO(**inp.model.get_params()).fit(x, a, groups=g).ridge_
    np.testing.assert_allclose(m["accuracy"]["refit_on_train"]["ridge"], ridge, rtol=1e-9)
    assert all(v["passed"] is not None or "skipped" not in v for v in m["thresholds"].values())
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "hold_out: test frames: those labelled *:s0" in html
    assert f"Test {expect.sum()} frames in 5 sequences, train {(~expect).sum()} frames in 15 sequences" in html


def test_hold_out_pattern_errors_are_one_line(data, tmp_path, capsys):
    for patterns, msg in (("walk,*:s9", "hold-out pattern '*:s9' matches no frame label"),
                          ("*", "nothing is left to train on"), (" , ", "--hold-out: no label pattern")):
        rc = main(["validate", str(data / "good.npz"), str(data / "ds.zarr"), "--out", str(tmp_path / "r"),
                   "--hold-out", patterns, *SMALL])
        err = capsys.readouterr().err
        assert rc == 1 and msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()  # refused before doing any work


def test_one_sequence_dataset_validates_the_model_as_given(data, tmp_path, capsys):
    """No class has two sequences: the model as given is validated on every frame, the sections
    that refit on training frames are skipped (said in metrics.json and on the page), and the
    exit code is that of the measured thresholds."""
    one = tmp_path / "one.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:1800:0", "--out", str(one),
                 "--spp", "64", "--frames", "0:100:4"]) == 0
    refits = {"accuracy.refit_on_train", "accuracy.static_on_test", "speed_accuracy.refitted_methods",
              "stability.held_out_class", "stability.noisy_gt", "stability.grid", "stability.tiny_clusters"}
    unmeasured = {"heldout_vertex_mae", "static_ratio", "held_out_class", "noise_degradation",
                  "grid_best_ratio", "tiny_clusters"}
    runs = {}
    for name, limits in (("strict", "vertex_mae = 1e-6\nimage_mae = 0.05\n"),
                         ("relaxed", "vertex_mae = 0.05\nimage_mae = 0.05\n")):
        (tmp_path / f"{name}.toml").write_text(limits)
        capsys.readouterr()
        rc = main(["validate", str(data / "good.npz"), str(one), "--out", str(tmp_path / name),
                   "--thresholds", str(tmp_path / f"{name}.toml"), "--work", str(tmp_path / "work"),
                   *SMALL, "--no-browser"])
        out, err = capsys.readouterr()
        assert "Traceback" not in err and "error" not in err, err
        m = json.loads((tmp_path / name / "metrics.json").read_text())
        assert m["protocol"]["kind"] == "none" and m["protocol"]["train_frames"] == 0
        assert m["protocol"]["test_frames"] == m["data"]["frames"] == 25
        assert set(m["skipped"]) == refits
        t = m["thresholds"]
        assert {n for n, v in t.items() if "skipped" in v} == unmeasured
        assert all(t[n]["passed"] is None and t[n]["value"] is None for n in unmeasured)
        assert all(t[n]["passed"] is not None for n in ("vertex_mae", "image_mae", "camera_iou", "extrapolation"))
        assert m["accuracy"]["refit_on_train"] is None and m["accuracy"]["vs_reference"]["model"] > 0
        assert {p["method"] for p in m["speed_accuracy"]["points"]} == {"model", "GT bake"}
        assert set(m["stability"]) == {"transitions", "extrapolation"}
        html = (tmp_path / name / "report.html").read_text()
        assert all(s in html for s in refits) and "measured thresholds failed, 6 skipped" in html
        runs[name] = rc, out, m
    rc, out, m = runs["strict"]
    assert rc == 1 and m["passed"] is False and "FAIL (vertex_mae);" in out  # only the measured failure
    rc, out, m = runs["relaxed"]
    assert rc == 0 and m["passed"] is True and "PASS; skipped, no training split: heldout_vertex_mae" in out


def test_bad_thresholds_file_is_a_one_line_error(data, tmp_path, capsys):
    bad = tmp_path / "t.toml"
    bad.write_text("vertex_mea = 0.1\n")
    rc = main(["validate", str(data / "good.npz"), str(data / "ds.zarr"), "--out", str(tmp_path / "r"),
               "--thresholds", str(bad)])
    err = capsys.readouterr().err
    assert rc == 1 and "unknown threshold 'vertex_mea'" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # refused before doing any work


def test_wrong_character_model_is_refused(data, tmp_path, capsys):
    import numpy as np

    from aomitsuba.model import StaticAO
    from aomitsuba.model.io import save_model
    m = StaticAO().fit(np.zeros((3, 186), np.float32), np.zeros((3, 10), np.float32))
    save_model(m, tmp_path / "small.npz")
    rc = main(["validate", str(tmp_path / "small.npz"), str(data / "ds.zarr"), "--out", str(tmp_path / "r")])
    assert rc == 1 and "vertices" in capsys.readouterr().err


def test_error_regions_names_the_dominant_bones():
    import numpy as np

    from aomitsuba.validate.report import error_regions
    err = np.zeros(100)
    err[:4] = [0.5, 0.4, 0.3, 0.2]  # the top 4 % of vertices
    weights = np.zeros((100, 3))
    weights[:, 0] = 1.0
    weights[:3, :] = [0, 1, 0]
    weights[3, :] = [0, 0.2, 0.8]
    r = error_regions(err, weights, ["Hips", "LeftArm", "RightArm"], top=0.04)
    assert r[0][0] == "LeftArm" and r[0][1] == 0.75 and r[0][2] == pytest.approx(0.4)
    assert r[1][0] == "RightArm" and r[1][1] == 0.25 and r[1][2] == pytest.approx(0.2)


def test_pipeline_script_reuses_the_dataset(data):
    """scripts/validate_pipeline.py (aomitsuba.cli.validate_pipeline): bake (resumed: nothing left to do), fit on the training
    sequences, validate; writes the README with the regenerating command."""
    from aomitsuba.cli import validate_pipeline as mod
    out = data / "rep_pipe"
    argv = ["procedural", "--out", str(out), "--dataset", str(data / "ds.zarr"), "--motion", "synth:1800:0",
            "--frames", "::9", "--spp", "64", "--clusters", "5", "--dims", "5",
            *[a for a in SMALL if a not in ("--scene", "procedural")], "--no-browser"]
    rc = mod.main(argv)
    m = json.loads((out / "metrics.json").read_text())
    assert rc in (0, 1) and m["model"]["fitted_on_test_frames"] is False  # fitted on the split
    assert m["model"]["meta"]["train_frames"] == m["data"]["train_frames"]
    assert "validate_pipeline.py procedural" in (out / "README.md").read_text()
    assert mod.main(["no-such-scene"]) == 1  # a one-line error, no traceback
