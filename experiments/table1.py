"""Table 1 of Kirk & Arikan 2006 reproduced: clustered AO error and size over clusters x dims.

``scripts/table1.py --train DS --test DS_TEST [--out reports/table1]`` runs :func:`run` and
writes :func:`markdown` and the result. DS and DS_TEST are baked datasets (zarr, or the .npz
of `aomitsuba dataset export`) of the same character; DS_TEST must hold sequences not in DS, baked at >= 4096 spp (--min-test-spp).
For every (clusters, dims) in {5,10,15}^2 a ClusteredAO is fitted on DS and scored (mean abs
error over all test frames and vertices) on DS_TEST; the same clusters without blending give
the nearest-cluster baseline; static and global-linear baselines are fitted once. Every
(clusters, dims) is also fitted with ``reduction="rrr"`` (reduced-rank regression instead of
the paper's PCA; same state and bytes): the "error (MLS, RRR)" column; and as a RegionalAO
(one ClusteredAO per body region of the dataset's character, ``aomitsuba.model.body_regions``,
RRR and relevance-weighted features; more bytes, counted in its own MB column): the
"error (regional)" column. Features of the ClusteredAO columns are centred
only (its default ``feature_scaling="none"``). The paper's own numbers: :data:`aomitsuba.paper.TABLE1`.
"""

from __future__ import annotations

import platform
import sys
import time

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import NearestClusterAO, make_estimator
from aomitsuba.model.data import load_training_data
from aomitsuba.model.evaluate import mean_abs_error, predict
from aomitsuba.model.io import model_bytes
from aomitsuba.model.regions import dataset_regions
from aomitsuba.motion.features import FEATURE_VERSION
from aomitsuba.paper import TABLE1 as PAPER_TABLE1
from aomitsuba.paper import TABLE1_GRID as GRID

from . import write_report as write_files


def _score(model, features, ao) -> float:
    return mean_abs_error(predict(model, features), ao)


def _fit(model, features, ao, groups):
    t0 = time.perf_counter()
    model.fit(features, ao, groups=groups)   # ridge by CV over whole sequences
    return model, time.perf_counter() - t0


def run(train_path, test_path, grid=GRID, min_test_spp: int = 4096, seed: int = 0, command: str = "") -> dict:
    """Fit and score everything (see the module docstring); returns the JSON-able result
    (``command``: how to regenerate it, stated under the table)."""
    xtr, atr, _, _, seq, mtr = load_training_data(train_path)
    xte, ate, ste, _, _, mte = load_training_data(test_path)
    if atr.shape[1] != ate.shape[1] or xtr.shape[1] != xte.shape[1]:
        raise AomitsubaError(f"{test_path}: {ate.shape[1]} vertices / {xte.shape[1]} features, "
                             f"but {train_path} has {atr.shape[1]} / {xtr.shape[1]}")
    if mtr.get("character_hash") and mte.get("character_hash") \
            and mtr["character_hash"] != mte["character_hash"]:
        raise AomitsubaError(f"{test_path}: another character than {train_path}")
    if not (isinstance(mte.get("spp"), (int, float)) and mte["spp"] >= min_test_spp):
        raise AomitsubaError(f"{test_path}: test set spp is {mte.get('spp')}, Table 1 needs >= "
                             f"{min_test_spp} (the test GT's own noise would dominate)")
    v = atr.shape[1]
    regions = dataset_regions(mtr, train_path, v)
    gt_noise = float(np.nanmean(ste)) if np.isfinite(ste).any() else None
    rows = []
    for k in grid:
        for d in grid:
            model, secs = _fit(make_estimator("clustered", k, d, seed=seed), xtr, atr, seq)
            nearest = NearestClusterAO.of(model)   # the same clusters and fits, no blending
            nbytes = model_bytes(model)
            rrr, rrr_secs = _fit(make_estimator("clustered", k, d, seed=seed, reduction="rrr"),
                                 xtr, atr, seq)
            reg, reg_secs = (None, None) if regions is None else _fit(
                make_estimator("regional", k, d, seed=seed, regions=regions), xtr, atr, seq)
            pe, pmb = PAPER_TABLE1.get((k, d), (None, None))
            rows.append({"clusters": k, "dims": d, "mean_abs_error": _score(model, xte, ate),
                         "nearest_cluster_error": _score(nearest, xte, ate),
                         "rrr_mean_abs_error": _score(rrr, xte, ate), "rrr_fit_seconds": rrr_secs,
                         "regional_mean_abs_error": None if reg is None else _score(reg, xte, ate),
                         "regional_mb": None if reg is None else model_bytes(reg) / 1e6,
                         "regional_fit_seconds": reg_secs,
                         "bytes": nbytes,
                         "mb": nbytes / 1e6, "bytes_per_vertex": nbytes / v,
                         "fit_seconds": secs, "paper_error": pe, "paper_mb": pmb})
            print(f"  ({k},{d}): {rows[-1]['mean_abs_error']:.5f} (rrr "
                  f"{rows[-1]['rrr_mean_abs_error']:.5f}, regional "
                  f"{_f(rows[-1]['regional_mean_abs_error'], '.5f')}) {nbytes / 1e6:.2f} MB {secs:.1f} s",
                  file=sys.stderr)
    baselines = []
    for name in ("static", "global-linear"):
        model, secs = _fit(make_estimator(name), xtr, atr, seq)
        nbytes = model_bytes(model)
        baselines.append({"method": name, "mean_abs_error": _score(model, xte, ate), "bytes": nbytes,
                          "mb": nbytes / 1e6, "bytes_per_vertex": nbytes / v, "fit_seconds": secs})
    return {"train": {"path": str(train_path), "frames": int(len(atr)), "spp": mtr.get("spp")},
            "test": {"path": str(test_path), "frames": int(len(ate)), "spp": mte.get("spp"),
                     "gt_noise": gt_noise},
            "vertices": int(v), "features": int(xtr.shape[1]), "feature_version": FEATURE_VERSION,
            "grid": rows, "baselines": baselines,
            "machine": platform.platform(), "command": command}


def _f(x, fmt):
    return "-" if x is None else format(x, fmt)


def markdown(res: dict) -> str:
    """The report's text (OUT.md) of :func:`run`'s result."""
    noise = res["test"]["gt_noise"]
    out = ["# Table 1 reproduction (Kirk & Arikan 2006)", "",
           f"Train: `{res['train']['path']}`, {res['train']['frames']} frames at "
           f"{res['train']['spp']} spp. Test (held-out sequences): `{res['test']['path']}`, "
           f"{res['test']['frames']} frames at {res['test']['spp']} spp; test GT noise (mean "
           f"standard error) {_f(noise, '.4f')}. {res['vertices']} vertices, "
           f"{res['features']} pose features.", "",
           "Errors are mean abs AO error over all test frames and vertices against the test GT; "
           "an error near the GT noise is limited by the GT, not the model. Sizes: float32 arrays "
           "a renderer needs (`aomitsuba.model.io.model_bytes`). Pose features are centred, not "
           "z-scored (`feature_scaling=\"none\"`). \"MLS\" is the paper's method (per-cluster PCA); "
           "\"MLS, RRR\" replaces the PCA by reduced-rank regression (the dims that best predict "
           "AO; same size; `reduction=\"rrr\"`, see `aomitsuba/model/clustered.py`). \"Regional\" is "
           "`RegionalAO`: one such RRR model per body region (14 groups of skin bones), its "
           "features weighed by how much they move that region's AO, so each region has its own "
           "clusters and dims; it stores every region's bases (its own MB column) and exports like "
           "the others, with one set of blend weights per region (`aomitsuba/model/regional.py`); "
           "\"-\" where the training set names no character. Pose features: version "
           f"{res.get('feature_version', 1)} (`aomitsuba.motion.features`).", "",
           "| clusters | dims | error (MLS) | error (nearest cluster) | error (MLS, RRR) | MB "
           "| bytes/vertex | fit s | fit s (RRR) | error (regional) | MB (regional) "
           "| fit s (regional) | paper error | paper MB |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in res["grid"]:
        out.append(f"| {r['clusters']} | {r['dims']} | {r['mean_abs_error']:.4f} | "
                   f"{r['nearest_cluster_error']:.4f} | {r['rrr_mean_abs_error']:.4f} | {r['mb']:.2f} | "
                   f"{r['bytes_per_vertex']:.0f} | {r['fit_seconds']:.1f} | {r['rrr_fit_seconds']:.1f} | "
                   f"{_f(r['regional_mean_abs_error'], '.4f')} | {_f(r['regional_mb'], '.2f')} | "
                   f"{_f(r['regional_fit_seconds'], '.1f')} | {_f(r['paper_error'], '.3f')} | {_f(r['paper_mb'], '.1f')} |")
    out += ["", "| baseline | error | MB | bytes/vertex | fit s |", "|---|---:|---:|---:|---:|"]
    for b in res["baselines"]:
        out.append(f"| {b['method']} | {b['mean_abs_error']:.4f} | {b['mb']:.2f} | "
                   f"{b['bytes_per_vertex']:.0f} | {b['fit_seconds']:.1f} |")
    out += ["", f"Regenerate: `{res['command']}` ({res['machine']})", ""]
    return "\n".join(out)


def write_report(res: dict, out) -> None:
    """Write OUT.md (:func:`markdown`) and OUT.json (the result) for ``out`` (a path without
    suffix), each atomically (a failed write keeps the old file)."""
    write_files(out, res, markdown(res), indent=2)