#!/usr/bin/env python
"""The README's picture of the demo: reference, GT, model and error images of two of its views, side by side.

    python scripts/demo_views.py [--report reports/demo] [--views FRAME:CAMERA ...] \
        [--out reports/demo_cmu_views.png]

Reads the images `make demo` writes (REPORT/img/f{FRAME}_{CAMERA}_{reference,gt,model,model_vs_gt}.png)
and its REPORT/metrics.json; default views: the armpit camera of the report's first image frame and
the knee camera of its last. One row per view: Mitsuba's per-pixel reference, the ground-truth
per-vertex AO, the model's AO, |model - GT| (its colour bar). Prints each view's mean abs image
error (model vs GT) from the metrics, the figure the README quotes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from aomitsuba.atomic import atomic_path
from aomitsuba.errors import AomitsubaError, file_error

PANELS = ("reference", "gt", "model", "model_vs_gt")
GAP = 4


def _read(path: Path) -> np.ndarray:
    """RGB float image [H,W,3] in [0,1]."""
    buf = oiio.ImageBuf(str(path))
    if buf.has_error or buf.spec().width == 0:
        raise file_error(path, f"cannot read image ({buf.geterror() or 'empty'})")
    px = buf.get_pixels(oiio.FLOAT)
    return np.repeat(px, 3, axis=2) if px.shape[2] == 1 else px[..., :3]


def _stack(images: list[np.ndarray], axis: int) -> np.ndarray:
    """[H,W,3] images on white, GAP pixels apart along ``axis`` (1: side by side, 0: one above the other), top-left aligned."""
    size = [max(im.shape[k] for im in images) for k in (0, 1)]
    size[axis] = sum(im.shape[axis] for im in images) + GAP * (len(images) - 1)
    out, at = np.ones((*size, 3), np.float32), 0
    for im in images:
        where = [slice(0, im.shape[0]), slice(0, im.shape[1])]
        where[axis] = slice(at, at + im.shape[axis])
        out[tuple(where)] = im
        at += im.shape[axis] + GAP
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=Path("reports/demo"))
    ap.add_argument("--views", nargs="+", metavar="FRAME:CAMERA")
    ap.add_argument("--out", type=Path, default=Path("reports/demo_cmu_views.png"))
    args = ap.parse_args(argv)
    metrics_path = args.report / "metrics.json"
    try:
        per_view = json.loads(metrics_path.read_text())["views"]["per_view"]
    except (OSError, ValueError, KeyError) as e:
        print(f"{metrics_path}: no demo metrics with views ({e}); run `make demo` first", file=sys.stderr)
        return 1
    mae = {(v["frame"], v["camera"]): v["metrics"]["model_vs_gt"]["mae"] for v in per_view}
    frames = sorted({f for f, _ in mae})
    views = args.views or [f"{frames[0]}:armpit", f"{frames[-1]}:knee"]
    try:
        rows = []
        for view in views:
            frame, _, camera = view.partition(":")
            if not frame.isdigit() or (int(frame), camera) not in mae:
                raise AomitsubaError(f"{view}: not a view of {metrics_path} ({', '.join(f'{f}:{c}' for f, c in mae)})")
            rows.append(_stack([_read(args.report / "img" / f"f{frame}_{camera}_{p}.png") for p in PANELS], axis=1))
            print(f"{view}: mean abs image error, model vs GT, {mae[int(frame), camera]:.4f}")
        sheet = _stack(rows, axis=0)
        out = oiio.ImageBuf(oiio.ImageSpec(sheet.shape[1], sheet.shape[0], 3, oiio.UINT8))
        out.set_pixels(oiio.ROI(), sheet)
        with atomic_path(args.out) as tmp:
            if not out.write(str(tmp)):
                raise file_error(args.out, f"cannot write ({out.geterror()})")
    except AomitsubaError as e:
        print(e, file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
