"""Per-view comparisons: model raster, ground-truth raster and Mitsuba per-pixel reference.

For one posed frame and one camera, with the same triangles drawn twice by the float raster
(so both share one mask):

- (a) ``model_vs_gt``: model per-vertex AO raster vs ground-truth per-vertex AO raster --
  the model's error in image space;
- (b) ``gt_vs_reference``: ground-truth per-vertex raster vs Mitsuba's per-pixel AO
  reference -- what storing AO per vertex costs at all (the floor for any per-vertex model);
- (c) ``model_vs_reference``: model raster vs the reference -- end to end.

Metrics (:func:`aomitsuba.validate.metrics.image_metrics`) use the pixels covered in both
renders, minus one pixel of silhouette (:func:`~aomitsuba.validate.metrics.interior`), where the
raster's point sample and Mitsuba's filtered pixel legitimately differ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from .metrics import image_metrics, interior

PAIRS = {"model_vs_gt": ("model", "gt"), "gt_vs_reference": ("gt", "reference"),
         "model_vs_reference": ("model", "reference")}


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two [H,W] bool masks (1 for two empty masks)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def depth_agreement(depth_a: np.ndarray, depth_b: np.ndarray, mask: np.ndarray) -> float:
    """Median relative depth difference |a - b| / b on the [H,W] mask."""
    m = np.asarray(mask, bool)
    a, b = np.asarray(depth_a, np.float64)[m], np.asarray(depth_b, np.float64)[m]
    return float(np.median(np.abs(a - b) / np.maximum(b, 1e-9))) if m.any() else float("nan")


@dataclass
class ViewComparison:
    """Images and metrics of one (frame, camera).

    Attributes:
        images: {"model", "gt", "reference" (optional)} [H,W] float32 linear AO, NaN off the mesh.
        mask: [H,W] bool pixels the metrics use.
        metrics: {pair name: metrics dict} for the pairs in :data:`PAIRS` that have both images.
        iou: silhouette IoU of raster and reference (None without a reference).
    """

    frame: int
    camera: str
    images: dict
    mask: np.ndarray
    metrics: dict = field(default_factory=dict)
    iou: float | None = None


def compare_view(rasterizer, vertices: np.ndarray, faces: np.ndarray, camera: Camera,
                 model_ao: np.ndarray, gt_ao: np.ndarray, reference: np.ndarray | None = None,
                 frame: int = 0) -> ViewComparison:
    """Raster model and GT AO for one posed mesh and compare them (and with a reference).

    Args:
        rasterizer: an open float-backend :class:`~aomitsuba.validate.raster.Rasterizer`.
        vertices: [V,3] posed positions; faces: [T,3].
        model_ao, gt_ao: [V] per-vertex AO.
        reference: optional [H,W] Mitsuba per-pixel AO (NaN = background) at ``camera``.
    """
    if rasterizer.backend != "float":
        raise ValueError("compare_view needs the float raster backend (8 bits would dominate the errors)")
    m_img = rasterizer.render(vertices, faces, camera, values=model_ao)
    g_img = rasterizer.render(vertices, faces, camera, values=gt_ao)
    images = {"model": m_img.value, "gt": g_img.value}
    cover = m_img.mask
    iou = None
    if reference is not None:
        ref = np.asarray(reference, np.float32)
        if ref.shape != cover.shape:
            raise ValueError(f"reference image {ref.shape} differs from the raster {cover.shape}")
        images["reference"] = ref
        ref_mask = np.isfinite(ref)
        iou = silhouette_iou(cover, ref_mask)
        cover = cover & ref_mask
    mask = interior(cover)
    metrics = {}
    if mask.any():
        for name, (t, r) in PAIRS.items():
            if t in images and r in images:
                metrics[name] = image_metrics(images[t], images[r], mask)
    return ViewComparison(frame, camera.name, images, mask, metrics, iou)
