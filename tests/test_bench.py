"""`aomitsuba bench`: the quick run writes every figure, finite, with the command and load."""

import json
import math

import pytest

from aomitsuba.cli import main

pytest.importorskip("embreex")

KEYS = ("bake_rays_per_s", "embreex_rays_per_s", "bake_vs_embreex", "gt_mae_by_spp", "fit_seconds",
        "eval_frames_per_s", "eval_frames_per_s_numpy", "eval_drjit_vs_numpy", "eval_vs_gt_frame",
        "model_bytes_per_vertex", "peak_rss_mib", "machine", "dask", "cuda")


def _not_finite(obj, where=""):
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _not_finite(v, f"{where}.{k}")]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in _not_finite(v, f"{where}[{i}]")]
    return [where] if isinstance(obj, float) and not math.isfinite(obj) else []


def test_quick_bench_writes_all_figures(tmp_path):
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--character", "procedural", "--out", str(out)]) == 0
    r = json.loads((out / "bench.json").read_text())
    assert [k for k in KEYS if k not in r] == []
    assert _not_finite(r) == []
    for k in ("bake_rays_per_s", "embreex_rays_per_s", "fit_seconds", "eval_frames_per_s",
              "eval_frames_per_s_numpy", "eval_vs_gt_frame", "model_bytes_per_vertex", "peak_rss_mib"):
        assert r[k] > 0, k
    assert r["bake_vs_embreex"] == pytest.approx(r["bake_rays_per_s"] / r["embreex_rays_per_s"])
    assert r["eval_drjit_vs_numpy"] == pytest.approx(r["eval_frames_per_s"] / r["eval_frames_per_s_numpy"])
    assert r["eval"]["max_abs_diff_drjit_vs_numpy"] < 1e-5
    d = r["default_model"]   # aomitsuba fit's default, measured beside the paper's model
    assert d["model"].startswith("ProxyAO") and d["fit_seconds"] > 0 and d["eval_frames_per_s"] > 0
    assert d["eval"]["max_abs_diff_drjit_vs_numpy"] < 1e-4
    assert d["eval_vs_clustered"] == pytest.approx(d["eval_frames_per_s"] / r["eval_frames_per_s"])
    assert r["rays"]["occlusion_agreement_mitsuba_vs_embreex"] > 0.999
    # noise falls with spp for both samplers; Owen-scrambled Sobol' beats independent samples
    for sampler, by_spp in r["gt_mae_by_spp"].items():
        errs = [by_spp[s] for s in sorted(by_spp, key=int)]
        assert errs == sorted(errs, reverse=True), sampler
    assert r["gt_mae_by_spp"]["sobol"]["256"] < r["gt_mae_by_spp"]["independent"]["256"]
    # the fit's frame count is what was baked (no replication)
    assert r["fit"]["frames"] == len(range(0, 4130, 4130 // r["plan"]["fit_frames"]))
    assert r["dask"]["identical"] is True and r["dask"]["workers"] == 2
    from aomitsuba.bench.measurements import has_cuda
    if has_cuda():   # a CUDA machine measures the variant, any other says why it skipped
        assert r["cuda"]["bake_rays_per_s"] > 0
    else:
        assert "skipped" in r["cuda"] and r["cuda"]["skipped"]
    # adaptive against fixed on the same frames: rays counted per vertex (pilot included)
    ad = r["adaptive"]
    kinds = [row["kind"] for row in ad["rows"]]
    assert kinds.count("fixed") == len(r["plan"]["adaptive_spps"]) and "adaptive" in kinds
    for row in ad["rows"]:
        assert row["rays_per_frame"] == pytest.approx(r["character"]["vertices"] * (
            row["mean_spp"] + (r["plan"]["adaptive_spp_range"][0] if row["kind"] == "adaptive" else 0)))
    assert ad["optimal_allocation_bound"]["rays_for_equal_error"] <= 1.0 + 1e-9
    m = r["machine"]
    assert m["cores"] >= 1 and len(m["load_before"]) == 3 and len(m["load_after"]) == 3 and m["mitsuba"]
    md = (out / "bench.md").read_text()
    assert f"`aomitsuba bench --out {out} --character procedural --quick`" in md
    assert "the default, same data" in md and "Load average" in md and "shared" in md and "Adaptive sampling against fixed spp" in md


def test_missing_dataset_is_one_line_error(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--character", "procedural", "--out", str(out),
                 "--dataset", str(tmp_path / "nope.zarr")]) == 1
    err = capsys.readouterr().err.strip()
    assert "nope.zarr" in err and "no such dataset" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_fit_data_from_a_dataset_checks_the_character(tmp_path):
    import dataclasses

    from aomitsuba.bake.bake import bake
    from aomitsuba.bench.measurements import fit_data
    from aomitsuba.bench.plan import QUICK
    from aomitsuba.character import load_character
    from aomitsuba.errors import AomitsubaError
    from aomitsuba.motion.synth import synthesize
    char = load_character("procedural")
    bake(char, [synthesize(60, seed=0)], tmp_path / "ds", 8, frames="0:60:3")
    x, a, seq, info = fit_data(char, None, tmp_path / "ds", QUICK, tmp_path)
    assert a.shape == (20, char.n_vertices) and len(x) == len(seq) == 20
    assert info["frames"] == 20 and info["spp"] == 8 and info["source"] == str(tmp_path / "ds")
    with pytest.raises(AomitsubaError, match="a dataset of 'procedural'"):
        fit_data(dataclasses.replace(char, name="makehuman"), None, tmp_path / "ds", QUICK, tmp_path)
    moved = dataclasses.replace(char, vertices=char.vertices + 0.01)
    with pytest.raises(AomitsubaError, match="another version"):
        fit_data(moved, None, tmp_path / "ds", QUICK, tmp_path)
