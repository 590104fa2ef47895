import json

import numpy as np
import pytest
from model_data import smooth

from aomitsuba.cli import main
from aomitsuba.export import load_model_file as load_model
from aomitsuba.model.data import load_training_data


def _dataset(path, v=300, character_hash="00ff", with_sequence=True):
    x, ao, seq = smooth(f=600, v=v)
    arrays = dict(ao=ao, std_error=np.full_like(ao, 0.003), features=x, frame_index=np.arange(600) % 100,
                  labels=np.where(seq % 2 == 0, "walk", "run"),
                  attrs=json.dumps({"spp": 4096, "character": "synthetic", "character_hash": character_hash}))
    if with_sequence:
        arrays["sequence"] = seq
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("method", ["clustered", "global-linear", "static", "nearest-cluster"])
def test_fit_then_evaluate_json(tmp_path, capsys, method):
    ds = _dataset(tmp_path / "ds.npz")
    out = tmp_path / "m.npz"
    shape = ["--clusters", "3", "--dims", "2"] if method in ("clustered", "nearest-cluster") else []
    assert main(["fit", str(ds), "--method", method, *shape, "--out", str(out)]) == 0
    model = load_model(out)
    assert model.meta_["character_hash"] == "00ff" and model.meta_["train_spp"] == 4096
    capsys.readouterr()
    assert main(["evaluate", str(out), str(ds), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert set(rep) == {"mean_abs_error", "rmse", "p99_abs_error", "max_abs_error", "per_class", "frames",
                        "vertices", "model_bytes", "eval_ms_per_frame", "gt_spp", "gt_noise"}
    assert set(rep["per_class"]) == {"walk", "run"} and rep["frames"] == 600 and rep["vertices"] == 300
    assert rep["gt_spp"] == 4096 and rep["gt_noise"] == pytest.approx(0.003)
    assert 0 < rep["mean_abs_error"] <= rep["p99_abs_error"] <= rep["max_abs_error"]


def test_fit_auto_prints_the_table(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds.npz")
    out = tmp_path / "m.npz"
    assert main(["fit", str(ds), "--auto", "--max-error", "0.05", "--grid-clusters", "2,3",
                 "--grid-dims", "1,2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "model search" in text and "meets" in text
    # the chosen model is the smallest candidate that meets the budget: every smaller one missed it
    from aomitsuba.model.data import load_training_data
    from aomitsuba.model.select import select_model
    x, a, _, labels, seq, _ = load_training_data(tmp_path / "ds.npz")
    sel = select_model(x, a, seq, 0.05, clusters=(2, 3), dims=(1, 2), labels=labels)
    rows = sel.table
    assert rows[-1]["status"] == "meets" and all(r["status"] == "over max_error" for r in rows[:-1])
    assert [r["bytes"] for r in rows] == sorted(r["bytes"] for r in rows)
    m = load_model(out)
    assert (m.n_clusters, m.n_dims) == (rows[-1]["clusters"], rows[-1]["dims"])
    assert main(["fit", str(ds), "--auto", "--max-error", "1e-6", "--grid-clusters", "2",
                 "--grid-dims", "1", "--out", str(tmp_path / "n.npz")]) == 1
    assert "no model in the grid meets" in capsys.readouterr().err
    assert not (tmp_path / "n.npz").exists()


def test_evaluate_refuses_another_character(tmp_path, capsys):
    out = tmp_path / "m.npz"
    assert main(["fit", str(_dataset(tmp_path / "a.npz")), "--method", "static", "--out", str(out)]) == 0
    other = _dataset(tmp_path / "b.npz", character_hash="beef")
    assert main(["evaluate", str(out), str(other)]) == 1
    assert "character hash beef differs" in capsys.readouterr().err
    fewer = _dataset(tmp_path / "c.npz", v=200, character_hash="00ff")
    assert main(["evaluate", str(out), str(fewer)]) == 1
    assert "200 vertices, the model 300" in capsys.readouterr().err


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds.npz")
    assert main(["fit", str(ds), "--clusters", "601", "--out", str(tmp_path / "m.npz")]) == 1
    assert main(["fit", str(ds), "--dims", "-1", "--out", str(tmp_path / "m.npz")]) == 1
    assert main(["fit", str(ds), "--method", "magic", "--out", str(tmp_path / "m.npz")]) == 1
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    assert main(["fit", str(tmp_path / "junk.npz"), "--out", str(tmp_path / "m.npz")]) == 1
    assert main(["evaluate", str(tmp_path / "junk.npz"), str(ds)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("aomitsuba: error: ") for line in err)
    assert "exceeds the 600" in err[0] and "n_dims" in err[1] and "magic" in err[2]
    assert "junk.npz" in err[3] and "junk.npz" in err[4]


def test_sequences_are_inferred_without_the_key(tmp_path):
    ds = _dataset(tmp_path / "ds.npz", with_sequence=False)
    *_, labels, sequence, meta = load_training_data(ds)
    # frame_index restarts every 100 frames and the label changes every 100: 6 sequences
    assert len(np.unique(sequence)) == 6 and meta["spp"] == 4096


def test_fit_regional_on_the_datasets_character_and_export_it(tmp_path, capsys):
    from aomitsuba.character import load_character
    ch = load_character("procedural")
    v = len(ch.vertices)
    x, ao, seq = smooth(f=240, v=v)
    ds = tmp_path / "ds.npz"
    np.savez(ds, ao=ao, std_error=np.full_like(ao, 0.003), features=x, frame_index=np.arange(240),
             labels=np.full(240, "walk"), sequence=seq,
             attrs=json.dumps({"spp": 256, "character": "procedural", "character_hash": ch.content_hash}))
    out = tmp_path / "r.npz"
    assert main(["fit", str(ds), "--method", "regional", "--clusters", "2", "--dims", "2", "--out", str(out)]) == 0
    model = load_model(out)
    assert type(model).__name__ == "RegionalAO" and len(np.unique(model.region_)) > 5
    capsys.readouterr()
    assert main(["export", str(out), "--out", str(tmp_path / "r.aoz")]) == 0
    exported = load_model(tmp_path / "r.aoz")
    assert type(exported).__name__ == "RegionalAO"
    np.testing.assert_array_equal(exported.predict(x[:10]), model.predict(x[:10]))  # f32: exact
    bad = tmp_path / "nochar.npz"
    np.savez(bad, ao=ao, features=x, frame_index=np.arange(240), labels=np.full(240, "walk"))
    assert main(["fit", str(bad), "--method", "regional", "--out", str(tmp_path / "x.npz")]) == 1
    assert "names its character" in capsys.readouterr().err
    # --auto searches the regional family when asked
    auto = tmp_path / "auto.npz"
    assert main(["fit", str(ds), "--method", "regional", "--auto", "--max-error", "1.0",
                 "--grid-clusters", "2", "--grid-dims", "2", "--out", str(auto)]) == 0
    assert type(load_model(auto)).__name__ == "RegionalAO"
    assert main(["fit", str(ds), "--method", "static", "--auto", "--max-error", "1.0",
                 "--out", str(tmp_path / "s.npz")]) == 1
    assert "clustered or regional family" in capsys.readouterr().err


def test_impossible_fit_parameters_are_one_line_errors(tmp_path, capsys):
    """Issue 15, item 9: more dims than pose features, no CV folds, an unbounded library."""
    ds = _dataset(tmp_path / "ds.npz")          # 8 pose features
    assert main(["fit", str(ds), "--dims", "1000", "--out", str(tmp_path / "m.npz")]) == 1
    assert "--dims 1000 exceeds its 8 pose features" in capsys.readouterr().err
    assert main(["fit", str(ds), "--auto", "--max-error", "0.05", "--folds", "0",
                 "--grid-clusters", "2", "--grid-dims", "2", "--out", str(tmp_path / "m.npz")]) == 1
    assert "at least 2 folds" in capsys.readouterr().err
    assert main(["motion", "synth", "--frames", "999999999999", "--out", str(tmp_path / "s.npz")]) == 1
    assert "more than a motion library needs" in capsys.readouterr().err
    assert not any(tmp_path.glob("*.npz")) or [p.name for p in tmp_path.glob("*.npz")] == ["ds.npz"]


def test_fit_proxy_from_a_bake_then_evaluate_export_and_auto(tmp_path, capsys):
    """The proxy model fits from the bake's motions (its skinning matrices), scores, exports
    and joins --auto; an .npz export (no motions) is a one-line error for it."""
    ds = tmp_path / "ds.zarr"
    assert main(["bake", "--character", "procedural", "--motion", "synth:240:1", "--out", str(ds),
                 "--spp", "16", "--frames", "::4"]) == 0
    out = tmp_path / "p.npz"
    assert main(["fit", str(ds), "--method", "proxy", "--out", str(out)]) == 0
    assert "ProxyAO" in capsys.readouterr().out and type(load_model(out)).__name__ == "ProxyAO"
    cut = tmp_path / "cut.npz"
    assert main(["fit", str(ds), "--method", "proxy", "--sphere-share", "0.7", "--out", str(cut)]) == 0
    said = capsys.readouterr().out
    full_model, cut_model = load_model(out), load_model(cut)
    assert cut_model.sphere_share == 0.7 and "per vertex" in said
    assert cut_model.rig_.listed().mean() < full_model.rig_.listed().mean()
    assert main(["export", str(cut), "--out", str(tmp_path / "cut.glsl"), "--format", "glsl",
                 "--quantize", "u8", "--dataset", str(ds)]) == 0
    capsys.readouterr()
    for bad in (["--sphere-share", "1.5"], ["--sphere-share", "0.5", "--method", "static"]):
        assert main(["fit", str(ds), "--method", "proxy", *bad, "--out", str(tmp_path / "bad.npz")]) == 1
        err = capsys.readouterr().err
        assert "--sphere-share" in err and len(err.strip().splitlines()) == 1
    for bad in (["--loss", "huber"], ["--loss", "absolute", "--method", "static"]):
        assert main(["fit", str(ds), "--method", "proxy", *bad, "--out", str(tmp_path / "bad.npz")]) == 1
        err = capsys.readouterr().err
        assert "--loss" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.npz").exists()
    l1 = tmp_path / "l1.npz"
    assert main(["fit", str(ds), "--method", "proxy", "--loss", "absolute", "--out", str(l1)]) == 0
    capsys.readouterr()
    assert load_model(l1).loss == "absolute"
    assert main(["evaluate", str(out), str(ds), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert 0 < rep["mean_abs_error"] < 0.2 and rep["frames"] == 60
    for fmt, suffix in (("gltf", ".glb"), ("glsl", ".glsl"), ("aoz", ".aoz")):
        assert main(["export", str(out), "--out", str(tmp_path / f"p{suffix}"), "--format", fmt,
                     "--quantize", "u8", "--dataset", str(ds)]) == 0
        assert "increase" in capsys.readouterr().out
    assert main(["fit", str(ds), "--auto", "--max-error", "1.0", "--grid-clusters", "2", "--grid-dims", "2",
                 "--out", str(tmp_path / "a.npz")]) == 0
    assert "proxy" in capsys.readouterr().out
    npz = tmp_path / "ds.npz"
    assert main(["dataset", "export", str(ds), "--out", str(npz)]) == 0
    capsys.readouterr()
    assert main(["fit", str(npz), "--method", "proxy", "--out", str(tmp_path / "q.npz")]) == 1
    err = capsys.readouterr().err
    assert "zarr dataset" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "q.npz").exists()
