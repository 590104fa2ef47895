"""Step 3: image comparisons: for each picked test frame and scene camera, (a) the model vs the
GT raster, (b) the GT raster vs Mitsuba's per-pixel AO, (c) the model vs Mitsuba
(:func:`~aomitsuba.validate.compare.compare_view`), their pictures and metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import AomitsubaError
from ..compare import PAIRS, compare_view
from ..metrics import heatmap_png
from ..raster import Rasterizer
from ..srgb import write_png
from .context import Run, Step, spread
from .reference import Reference

BACKGROUND = np.array([0.02, 0.025, 0.045], np.float32)  # linear; dark blue-grey, unlike any AO grey


@dataclass(kw_only=True)
class Views(Step):
    """``results``: per view ({"frame", "camera", "iou", "metrics" {pair: {...}}, "pixels"},
    [(link, caption, width)] of its pictures); ``mean``: {pair: {mae, rmse, psnr, ssim, flip}}
    over the views that have the pair; ``worst_row``: the model's worst test frame (always
    shown when two or more frames are). ``metrics``: {"views"}."""

    results: list
    mean: dict
    worst_row: int


def views(run: Run, ref: Reference) -> Views:
    """Render and compare the views (see the module docstring)."""
    inp, s = run.inputs, run.settings
    ref_rows, worst = ref.rows, ref.worst_row
    if s.image_frames >= 2:  # evenly spread test frames, then the model's worst
        pick = spread(len(ref_rows), s.image_frames - 1)
        pick = pick[ref_rows[pick] != worst]
        rows = np.r_[ref_rows[pick], worst]
        gt_v = np.concatenate([ref.ao[pick], ref.worst_ao[None]])
    else:
        pick = spread(len(ref_rows), 1)
        rows, gt_v = ref_rows[pick], ref.ao[pick]
    verts, normals = inp.pose(rows)
    model_v = inp.model.predict(inp.inputs_for(inp.model)[rows])
    results, ious = [], []
    with Rasterizer() as r:
        for i, row in enumerate(rows):
            cams = inp.cameras(int(row), verts[i])
            unknown = set(s.cameras) - {c.name for c in cams}
            if unknown:
                raise AomitsubaError(f"{inp.scene_name or 'scene'}: no camera {', '.join(sorted(unknown))} "
                                     f"(have {', '.join(c.name for c in cams)})")
            for cam in cams:
                if s.cameras and cam.name not in s.cameras:
                    continue
                w, h = _scaled(cam, s.image_scale)
                cam = type(cam)(cam.name, cam.eye, cam.target, cam.up, cam.fov_deg, w, h)
                ref_img = inp.reference(int(row), cam, verts[i], normals[i], s.image_spp)
                vc = compare_view(r, verts[i], inp.faces, cam, model_v[i], gt_v[i], ref_img, frame=int(row))
                if vc.iou is not None:
                    ious.append(vc.iou)
                results.append(_view_images(run, vc))
    if not results:
        raise AomitsubaError(f"{inp.scene_name or 'scene'}: no cameras to render")
    agg = {}
    for pair in PAIRS:
        ms = [m for m, _ in results if pair in m["metrics"]]
        if ms:
            agg[pair] = {k: float(np.mean([m["metrics"][pair][k] for m in ms])) for k in ("mae", "rmse", "psnr", "ssim", "flip")}
    metrics = {"views": {"per_view": [m for m, _ in results], "mean": agg,
                         "reference_spp": s.image_spp if inp.reference_images else None,
                         "gt_per_vertex": f"reference bake, {s.ref_spp} spp"}}
    values = {"image_mae": agg.get("model_vs_gt", {}).get("mae"),
              "camera_iou": min(ious) if ious else None}
    return Views(results=results, mean=agg, worst_row=worst, metrics=metrics, values=values)


def _scaled(camera, scale: float) -> tuple[int, int]:
    return max(8, int(round(camera.width * scale))), max(8, int(round(camera.height * scale)))


def _view_images(run: Run, vc) -> tuple[dict, list]:
    """Write one view's pictures; returns its metrics and [(link, caption, width)]."""
    tag = f"f{vc.frame}_{vc.camera}"
    figs = []
    for name in ("gt", "model", "reference"):
        if name in vc.images:
            im = vc.images[name]
            p, rel = run.rel(f"{tag}_{name}.png")
            on = np.isfinite(im)[..., None]
            write_png(p, np.where(on, np.nan_to_num(im, nan=0.0)[..., None], BACKGROUND))
            figs.append((rel, {"gt": "GT per-vertex raster", "model": "model raster",
                               "reference": "Mitsuba per-pixel reference"}[name], 150))
    vmax = None
    diffs = {}
    for pair, (a, b) in PAIRS.items():
        if a in vc.images and b in vc.images:
            diffs[pair] = np.where(vc.mask, np.abs(vc.images[a] - vc.images[b]), np.nan)
    if diffs:
        allv = np.concatenate([d[vc.mask] for d in diffs.values()])
        vmax = float(np.quantile(allv, 0.99)) if allv.size else None
    for pair, d in diffs.items():
        p, rel = run.rel(f"{tag}_{pair}.png")
        heatmap_png(p, d, vc.mask, vmax=vmax, title=pair.replace("_", " "), label="|AO difference|")
        figs.append((rel, f"|{pair.replace('_vs_', ' - ')}| (shared colour scale)", 215))
    m = {"frame": vc.frame, "camera": vc.camera, "iou": vc.iou, "metrics": vc.metrics,
         "pixels": int(vc.mask.sum())}
    return m, figs
