"""The one linear -> sRGB display step, and PNG writing, used for every image aomitsuba saves.

AO values and raster/Mitsuba renders are *linear* quantities. Every PNG of them goes through
:func:`to_srgb` (the IEC 61966-2-1 piecewise curve: ``12.92 x`` below 0.0031308, else
``1.055 x^(1/2.4) - 0.055``), then is rounded to 8 bits. Nothing else (no exposure, no tone
curve) is applied. Colour-mapped heatmaps and plots are display-referred already (matplotlib
colour maps are defined in sRGB) and are written as they are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from ..atomic import atomic_path


def to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear [...] values in [0,1] (clipped) -> sRGB-encoded [...] float32 in [0,1]."""
    x = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return y.astype(np.float32)


def from_srgb(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_srgb`: sRGB-encoded [...] in [0,1] -> linear float32."""
    y = np.clip(np.asarray(encoded, np.float64), 0.0, 1.0)
    x = np.where(y <= 0.04045, y / 12.92, np.power((y + 0.055) / 1.055, 2.4))
    return x.astype(np.float32)


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear [...] -> sRGB uint8 [...] (round to nearest)."""
    return np.round(to_srgb(linear) * 255.0).astype(np.uint8)


def write_png(path, image: np.ndarray, mask: np.ndarray | None = None, *, linear: bool = True) -> Path:
    """Write an image as PNG, atomically (temp file in the same folder, then rename).

    Args:
        image: [H,W] grey, [H,W,3] RGB or [H,W,4] RGBA floats in [0,1] (or uint8 if not linear).
        mask: optional [H,W] bool; pixels outside become transparent (alpha 0).
        linear: True for linear values (encoded with :func:`to_srgb`); False for display-referred
            images (colour maps) that are only quantized.
    """
    path = Path(path)
    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    if img.ndim != 3 or img.shape[-1] not in (3, 4):
        raise ValueError(f"write_png: image of shape {img.shape}, expected [H,W], [H,W,3] or [H,W,4]")
    if img.dtype == np.uint8:
        if linear:
            raise ValueError("write_png: uint8 input must be display-referred (linear=False)")
        out = img
    else:
        rgb = img[..., :3]
        rgb8 = to_srgb8(rgb) if linear else np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)
        alpha = (np.round(np.clip(img[..., 3], 0, 1) * 255).astype(np.uint8)
                 if img.shape[-1] == 4 else None)
        out = rgb8 if alpha is None else np.concatenate([rgb8, alpha[..., None]], -1)
    if mask is not None:
        a = np.where(np.asarray(mask, bool), 255, 0).astype(np.uint8)
        if out.shape[-1] == 4:
            a = np.minimum(a, out[..., 3])
        out = np.concatenate([out[..., :3], a[..., None]], -1)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(out)).save(tmp, format="PNG")
    return path
