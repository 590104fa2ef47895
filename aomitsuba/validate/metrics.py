"""Image- and vertex-space error metrics, restricted to the character, and heatmap PNGs.

All image metrics compare a *test* image with a *reference* image of linear AO in [0,1] on
the pixels of a mask (normally the intersection of both renders' coverage, silhouette pixels
removed with :func:`interior`). Conventions:

- MAE, RMSE: over the masked pixels.
- PSNR: ``10 log10(1 / MSE)`` (peak 1, AO's range); ``inf`` when identical.
- SSIM: scikit-image's structural similarity with Wang et al.'s settings (Gaussian window
  sigma 1.5, population covariance, data range 1), computed on images whose unmasked pixels
  are set equal in both (0), then averaged over the mask.
- FLIP: NVIDIA's LDR-FLIP (flip-evaluator) on the linear images (converted to sRGB by FLIP
  itself, ``inputsRGB=False``), default 67 pixels per degree; mean of the error map over the mask.
"""

from __future__ import annotations

import math
from pathlib import Path

import flip_evaluator
import numpy as np
from skimage.metrics import structural_similarity

from ..atomic import atomic_path
from ..errors import AomitsubaError

METRICS = ("mae", "rmse", "psnr", "ssim", "flip")


def interior(mask: np.ndarray, iterations: int = 1) -> np.ndarray:
    """[H,W] bool: mask pixels whose 4-neighbours are all in the mask (``iterations`` times).

    Silhouette pixels mix character and background differently in each renderer (MSAA,
    pixel filters), so comparisons leave them out.
    """
    m = np.asarray(mask, bool).copy()
    for _ in range(iterations):
        n = m.copy()
        n[1:] &= m[:-1]; n[:-1] &= m[1:]; n[:, 1:] &= m[:, :-1]; n[:, :-1] &= m[:, 1:]
        n[0, :] = n[-1, :] = n[:, 0] = n[:, -1] = False
        m = n
    return m


def _check(test, ref, mask):
    t, r, m = np.asarray(test, np.float64), np.asarray(ref, np.float64), np.asarray(mask, bool)
    if t.shape != r.shape or t.shape != m.shape or t.ndim != 2:
        raise AomitsubaError(f"image metrics: shapes {t.shape}, {r.shape}, mask {m.shape} must be equal [H,W]")
    if not m.any():
        raise AomitsubaError("image metrics: empty mask (the character is not in view)")
    if not (np.isfinite(t[m]).all() and np.isfinite(r[m]).all()):
        raise AomitsubaError("image metrics: non-finite values inside the mask")
    return t, r, m


def psnr(mse: float) -> float:
    """PSNR in dB for peak value 1 (``inf`` for mse 0)."""
    return math.inf if mse <= 0 else 10.0 * math.log10(1.0 / mse)


def ssim_map(test: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[H,W] local SSIM (see module docstring); unmasked pixels of both set to 0 first."""
    t, r, m = _check(test, ref, mask)
    t, r = np.where(m, t, 0.0), np.where(m, r, 0.0)
    _, smap = structural_similarity(r, t, data_range=1.0, gaussian_weights=True, sigma=1.5,
                                    use_sample_covariance=False, full=True)
    return smap


def flip_map(test: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """[H,W] LDR-FLIP error map of linear grey images (unmasked pixels of both set to 0)."""
    t, r, m = _check(test, ref, mask)
    t = np.repeat(np.where(m, np.clip(t, 0, 1), 0.0)[..., None], 3, -1).astype(np.float32)
    r = np.repeat(np.where(m, np.clip(r, 0, 1), 0.0)[..., None], 3, -1).astype(np.float32)
    err, _, _ = flip_evaluator.evaluate(r, t, "LDR", inputsRGB=False, applyMagma=False,
                                        computeMeanError=False)
    return np.asarray(err, np.float32).reshape(m.shape)


def image_metrics(test: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Metrics of a test image [H,W] against a reference [H,W] on mask [H,W].

    Returns:
        dict with ``mae``, ``rmse``, ``psnr`` (dB), ``ssim``, ``flip`` and ``pixels`` (count).
    """
    t, r, m = _check(test, ref, mask)
    d = (t - r)[m]
    mse = float(np.mean(d * d))
    return {"mae": float(np.mean(np.abs(d))), "rmse": math.sqrt(mse), "psnr": psnr(mse),
            "ssim": float(ssim_map(t, r, m)[m].mean()), "flip": float(flip_map(t, r, m)[m].mean()),
            "pixels": int(m.sum())}


def vertex_metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Per-vertex AO errors, pred/gt [F,V] (or [V]): ``mae``, ``rmse``, ``psnr``, ``max``, ``p99``."""
    p, g = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    if p.shape != g.shape:
        raise AomitsubaError(f"vertex metrics: prediction {p.shape} and ground truth {g.shape} differ")
    d = np.abs(p - g).ravel()
    mse = float(np.mean(d * d))
    return {"mae": float(d.mean()), "rmse": math.sqrt(mse), "psnr": psnr(mse),
            "max": float(d.max()), "p99": float(np.quantile(d, 0.99))}


def heatmap_png(path, error: np.ndarray, mask: np.ndarray | None = None, *, vmax: float | None = None,
                title: str = "", label: str = "|error|", cmap: str = "magma", signed: bool = False) -> Path:
    """Write a colour-mapped [H,W] error image with a colour bar (matplotlib, atomic write).

    Args:
        vmax: top of the colour scale (default: the 99th percentile inside the mask, so one
            outlier does not wash the picture out; values above are shown saturated).
        signed: use a diverging map symmetric around 0 (``RdBu_r``) for signed differences.
        Pixels outside the mask are transparent-grey.
    """
    import matplotlib  # deferred: slow, and its backend is chosen here
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = np.asarray(error, np.float64)
    m = np.isfinite(e) if mask is None else (np.asarray(mask, bool) & np.isfinite(e))
    vals = np.abs(e[m]) if signed else e[m]
    if vmax is None:
        vmax = float(np.quantile(vals, 0.99)) if vals.size else 1.0
    vmax = vmax if vmax > 0 else 1e-6
    shown = np.ma.masked_where(~m, e)
    h, w = e.shape
    fig, ax = plt.subplots(figsize=(max(2.5, 3.2 * w / h + 0.9), 3.2), dpi=100)
    im = ax.imshow(shown, cmap="RdBu_r" if signed else cmap, vmin=-vmax if signed else 0.0, vmax=vmax,
                   interpolation="nearest")
    ax.set_facecolor((0.85, 0.85, 0.85))
    ax.set_xticks([]), ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
    cb.set_label(label, fontsize=8)
    cb.ax.tick_params(labelsize=7)
    return save_figure(fig, path)


def save_figure(fig, path) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt  # deferred: slow; the figure's maker chose the backend

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
