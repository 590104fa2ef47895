"""Size and held-out error of exported models over the Table 1 grid (clusters x dims).

``scripts/bench_export.py --model-dataset TRAIN --test TEST [--out reports/export]`` runs
:func:`run` and writes :func:`report` and the result. For every (K, D) it fits a ClusteredAO (``--method regional``: a RegionalAO, one per body
region of the dataset's character) on TRAIN, writes it as .aoz in f32, f16 and u8
(both 8-bit parameter schemes), loads each file back and scores it on TEST: file bytes,
bytes/vertex, ratio to the f32 file, mean abs error, its increase over float32, the
largest |exported - f32| and the stated quantization bound. At the smallest grid point
it also runs the GLSL shader headless (moderngl, EGL) against the Python model.

``--synthetic V`` (:func:`synthetic_datasets`) writes and uses stand-in datasets (smooth synthetic AO of V vertices,
no rendering) so the script runs before real bakes exist; the report says so.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.export import glsl
from aomitsuba.export import quantize as qz
from aomitsuba.export.aoz import load_aoz, read_aoz, save_aoz
from aomitsuba.model import make_estimator
from aomitsuba.model import state as st
from aomitsuba.model.data import load_training_data
from aomitsuba.model.evaluate import mean_abs_error
from aomitsuba.model.io import model_bytes
from aomitsuba.model.regions import dataset_regions

CASES = [("f32", ""), ("f16", ""), ("u8", "column"), ("u8", "vertex_cluster")]
TARGETS = {"f16": (0.5, 0.0005), "u8": (0.25, 0.002)}  # (bytes ratio to f32, mean error increase)
BPV_TARGET = 30.0  # bytes/vertex at the smallest grid point, u8


def synthetic_datasets(folder: Path, n_vertices: int, seed: int = 0) -> tuple[Path, Path]:
    """Stand-in train/test .npz (dataset layout of aomitsuba.model.data): pose-like
    features from a few clumps, AO a smooth nonlinear function of them, 15% static vertices."""
    rng = np.random.default_rng(seed)
    P, F = 186, 900
    centres = rng.normal(size=(6, P))
    labels = rng.integers(0, 6, F)
    x = centres[labels] + 0.5 * rng.normal(size=(F, P))
    h = np.tanh(x @ rng.normal(size=(P, 6)) / np.sqrt(P))
    base = rng.uniform(0.2, 0.95, n_vertices)
    ao = base + h @ (0.1 * rng.normal(size=(6, n_vertices))) \
        + 0.04 * np.sin(3 * h[:, :2]) @ rng.normal(size=(2, n_vertices))
    ao[:, : int(0.15 * n_vertices)] = base[: int(0.15 * n_vertices)]
    ao = np.clip(ao, 0, 1).astype(np.float32)
    paths = []
    for name, rows in (("train", slice(0, 600)), ("test", slice(600, F))):
        p = folder / f"synthetic_{name}.npz"
        n = len(range(F)[rows])
        np.savez(p, ao=ao[rows], features=x[rows].astype(np.float32),
                 labels=np.array([f"c{c}" for c in labels[rows]]), frame_index=np.arange(n),
                 attrs=json.dumps({"character": "synthetic", "spp": 0}))
        paths.append(p)
    return paths[0], paths[1]


def run(train: Path, test: Path, clusters, dims, work: Path, shader_frames: int,
        method: str = "clustered") -> dict:
    """Fit, export, reload and score every (K, D) of ``clusters`` x ``dims`` (files in ``work``;
    the shader check on ``shader_frames`` test frames at the first); returns the JSON-able result.
    ``method``: "clustered" or "regional" (needs a dataset that names its character)."""
    xtr, atr, _, _, seq, mtr = load_training_data(train)
    xte, ate, ste, _, _, mte = load_training_data(test)
    V = atr.shape[1]
    regions = None
    if method == "regional":
        regions = dataset_regions(mtr, train, V)
        if regions is None:
            raise AomitsubaError(f"{train}: --method regional needs a dataset that names its character")
    noise = float(np.nanmean(ste)) if np.isfinite(ste).any() else None
    rows, shader = [], None
    for K in clusters:
        for D in dims:
            t0 = time.perf_counter()
            est = make_estimator("clustered" if regions is None else "regional", K, D, regions=regions)
            model = est.fit(xtr, atr, groups=seq)  # ridge by sequence CV
            fit_s = time.perf_counter() - t0
            ref = model.predict(xte)
            e32 = mean_abs_error(ref, ate)
            bw = st.blend_weights(model, xte)  # [F,R,m] per region (R = 1: ClusteredAO)
            region = st.model_state(model)["region_"]
            f32_bytes = model_bytes(model)  # the model stage's float32 count (uncompressed)
            base_bytes = base_coef = None
            for fmt, scheme in CASES:
                path = work / f"k{K}_d{D}_{fmt}{'_' + scheme if scheme else ''}.aoz"
                size = save_aoz(model, path, fmt, scheme or qz.DEFAULT_U8_SCHEME)
                loaded = load_aoz(path)
                pred = loaded.predict(xte)
                err = mean_abs_error(pred, ate)
                q = read_aoz(path).coef
                if fmt == "f32":
                    base_bytes, base_coef = size, q.nbytes
                bound = qz.ao_error_bound(qz.coef_error_bound(q), *bw, region=region)
                diff = np.abs(pred.astype(np.float64) - ref)
                rows.append({"clusters": K, "dims": D, "format": fmt, "scheme": scheme,
                             "bytes": size, "bytes_per_vertex": size / V, "ratio_to_f32": size / base_bytes,
                             "ratio_to_model_bytes": size / f32_bytes, "model_bytes_f32": f32_bytes,
                             "coef_bytes": q.nbytes, "coef_ratio_to_f32": q.nbytes / base_coef, "n_static": int(q.static_mask.sum()),
                             "mean_abs_error": err, "mean_abs_error_f32": e32, "increase": err - e32,
                             "mean_abs_diff_vs_f32": float(diff.mean()), "max_abs_diff_vs_f32": float(diff.max()),
                             "bound_max": float(bound.max()), "within_bound": bool((diff <= bound + 1e-6).all()),
                             "fit_seconds": round(fit_s, 2)})
                print(f"K={K:2d} D={D:2d} {fmt:3s} {scheme:14s} {size:>11,} B {size / V:7.2f} B/v "
                      f"x{size / base_bytes:.3f}  err {err:.5f} ({err - e32:+.6f})", flush=True)
            if shader is None and shader_frames > 0:
                shader = {}
                for fmt, scheme in CASES:
                    q = qz.quantize(model.coef_, model.static_mask_, fmt, scheme or qz.DEFAULT_U8_SCHEME,
                                    region=region)
                    r = glsl.shader_agreement(model, q, xte[:shader_frames])
                    shader[f"{fmt}{'/' + scheme if scheme else ''}"] = dict(r, clusters=K, dims=D)
                    print(f"shader {fmt} {scheme}: {r}", flush=True)
    return {"train": {"path": str(train), "frames": int(len(atr)), **{k: mtr.get(k) for k in ("character", "spp")}},
            "test": {"path": str(test), "frames": int(len(ate)), "gt_noise": noise,
                     **{k: mte.get(k) for k in ("character", "spp")}},
            "n_vertices": int(V), "method": method, "rows": rows, "shader": shader}


def _targets(rows, smallest) -> list[str]:
    out = []
    for r in rows:
        fmt = r["format"]
        if fmt not in TARGETS or r["scheme"] not in ("", qz.DEFAULT_U8_SCHEME):
            continue
        ratio, inc = TARGETS[fmt]
        ok = r["ratio_to_f32"] <= ratio and r["increase"] <= inc
        out.append(f"| {r['clusters']} | {r['dims']} | {fmt} | {r['ratio_to_f32']:.3f} (<= {ratio}) | "
                   f"{r['coef_ratio_to_f32']:.3f} | {r['ratio_to_model_bytes']:.3f} | "
                   f"{r['increase']:+.6f} (<= {inc}) | {'pass' if ok else '**fail**'} |")
    return out


def report(res: dict, command: str, synthetic: bool, note: str = "") -> str:
    """The report's text (OUT.md) of :func:`run`'s result."""
    rows = res["rows"]
    K0, D0 = rows[0]["clusters"], rows[0]["dims"]
    L = ["# Export: size and held-out error", "",
         "Command:", "", "```", command, "```", "",
         f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Model: "
         f"{'RegionalAO (one clustered model per body region)' if res.get('method') == 'regional' else 'ClusteredAO'}. "
         f"Train: `{res['train']['path']}` ({res['train']['frames']} frames), test: `{res['test']['path']}` "
         f"({res['test']['frames']} frames), {res['n_vertices']:,} vertices; character "
         f"{res['train'].get('character')}, {res['train'].get('spp')} spp train / "
         f"{res['test'].get('spp')} spp test."]
    if note:
        L += ["", note]
    if synthetic:
        L += ["", "**Stand-in data**: synthetic smooth AO (no rendering, no GT noise). Sizes are "
              "representative of a model with these K, D, V and static fraction; the errors only "
              "show the quantization's effect, not the method's accuracy on real bakes."]
    elif res["test"]["gt_noise"] is not None:
        L += ["", f"Test GT noise (mean per-vertex std error): {res['test']['gt_noise']:.4f}; "
              "model errors below it are not resolved by this test set. The *increase* and "
              "|diff| columns compare two models on the same frames and are not limited by it."]
    L += ["", "Bytes are the `.aoz` file (deflated zip: coefficients, per-cluster float32 arrays, "
          "manifest). Static vertices are stored as one number each. `bound` is the largest stated "
          "quantization bound (`aomitsuba.export.quantize`) over the test frames; `ok` says every "
          "|exported - f32| is within it.", "",
          "| K | D | format | bytes | B/vertex | x f32 | test MAE | increase | mean abs diff | max abs diff | bound | ok |",
          "|--:|--:|---|--:|--:|--:|--:|--:|--:|--:|--:|---|"]
    for r in rows:
        name = r["format"] + (f" ({r['scheme']})" if r["scheme"] else "")
        L.append(f"| {r['clusters']} | {r['dims']} | {name} | {r['bytes']:,} | {r['bytes_per_vertex']:.2f} | "
                 f"{r['ratio_to_f32']:.3f} | {r['mean_abs_error']:.5f} | {r['increase']:+.6f} | "
                 f"{r['mean_abs_diff_vs_f32']:.6f} | {r['max_abs_diff_vs_f32']:.5f} | {r['bound_max']:.5f} | "
                 f"{'yes' if r['within_bound'] else '**no**'} |")
    col = [r for r in rows if r["scheme"] == "column"]
    vc = [r for r in rows if r["scheme"] == "vertex_cluster"]
    L += ["", "## 8-bit parameters: per coefficient column vs per vertex-cluster", "",
          "| K | D | column bytes | vertex-cluster bytes | column increase | vertex-cluster increase |",
          "|--:|--:|--:|--:|--:|--:|"]
    for a, b in zip(col, vc):
        L.append(f"| {a['clusters']} | {a['dims']} | {a['bytes']:,} | {b['bytes']:,} | "
                 f"{a['increase']:+.6f} | {b['increase']:+.6f} |")
    L += ["", "## Targets (u8 with per-column parameters, the default)", "",
          "Judged on the file ratio. The coefficient payload (raw stored coefficient arrays) "
          "shrinks by exactly 2x / 4x; the file also holds the per-cluster arrays, float32 in "
          "every format, and deflate gains slightly more on float32 than on float16.", "",
          "The last ratio divides by `model_bytes` (aomitsuba.model.io: the float32 model "
          "uncompressed, as `aomitsuba fit` reports it).", "",
          "| K | D | format | file ratio to f32 file | coefficient payload ratio | ratio to f32 model_bytes | MAE increase | |",
          "|--:|--:|---|---|--:|--:|---|---|"] + _targets(rows, (K0, D0))
    small = [r for r in col if (r["clusters"], r["dims"]) == (K0, D0)]
    if small:
        b = small[0]["bytes_per_vertex"]
        L += ["", f"At ({K0}, {D0}), u8: {b:.2f} bytes/vertex (target <= {BPV_TARGET:.0f}; paper: 120): "
              f"{'pass' if b <= BPV_TARGET else '**fail**'}."]
    if res["shader"]:
        L += ["", "## GLSL shader vs Python model (moderngl EGL, Mesa llvmpipe; transform feedback)", "",
              "| format | K | D | frames | vertices | max abs vs same model in Python | max abs vs f32 | bound | excess over bound |",
              "|---|--:|--:|--:|--:|--:|--:|--:|--:|"]
        for name, r in res["shader"].items():
            L.append(f"| {name} | {r['clusters']} | {r['dims']} | {r['frames']} | {r['vertices']:,} | "
                     f"{r['max_abs_vs_python']:.2e} | {r['max_abs_vs_f32']:.2e} | {r['bound_max']:.2e} | "
                     f"{r['excess']:.2e} |")
    return "\n".join(L) + "\n"
