"""Pass/fail thresholds of ``aomitsuba validate`` (the command exits 1 when one fails).

Each threshold has a fixed direction (``max``: the measured value must be <= the limit;
``min``: >= the limit). A thresholds file (TOML or JSON) overrides limits by name, e.g.::

    vertex_mae = 0.02
    pop = 2.0

Why these defaults (AO is in [0,1]). PROVISIONAL: measured so far only on the small
procedural test data (200 frames, 64 spp); to be confirmed on the MakeHuman report.

- ``vertex_mae`` 0.02 / ``heldout_vertex_mae`` 0.02: mean absolute per-vertex AO error against
  the reference bake of held-out test frames, of the model as given and of its configuration
  refitted on the training sequences only. 0.02 is about 2.5 grey levels of 8-bit sRGB in
  mid-tones.
- ``static_ratio`` 0.5: the refitted model's error over the static baseline's on the same
  frames: a pose-dependent model must remove at least half of the error of ignoring the pose;
  the static baseline is 1 by definition.
- ``image_mae`` 0.02: mean image-space MAE (a), model raster vs GT raster.
- ``camera_iou`` 0.98: silhouettes of the raster and Mitsuba's reference agree (measured
  0.9995-1.0; a mirrored or flipped camera gives < 0.95).
- ``pop`` 2.0: change of the model's AO across cluster switches relative to GT's, over the same
  ratio elsewhere (1 = no pop).
- ``held_out_class`` 6.0: error on a motion class left out of training over the in-class error.
- ``noise_degradation`` 2.0: held-out error of a model fitted on the lowest-spp GT over one
  fitted on the highest.
- ``extrapolation`` 4.0: error of the 10 % test poses farthest from any cluster over the
  nearest 50 %.
- ``grid_best_ratio`` 1.5: the model's configuration against the best of the clusters x dims
  grid (refitted alike).
- ``tiny_clusters`` 1.5: error with 8x more clusters than motion classes over error with one
  cluster per class.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from ..errors import file_error

#: name -> (direction, default limit, what is measured)
THRESHOLDS: dict[str, tuple[str, float, str]] = {
    "vertex_mae": ("max", 0.02, "model mean |AO error| per vertex, held-out test sequences"),
    "heldout_vertex_mae": ("max", 0.02, "refitted on training sequences only: mean |error| on test"),
    "static_ratio": ("max", 0.5, "refitted model's held-out error / static baseline's"),
    "image_mae": ("max", 0.02, "mean image MAE, model raster vs GT raster (a)"),
    "camera_iou": ("min", 0.98, "worst silhouette IoU raster vs Mitsuba reference"),
    "pop": ("max", 2.0, "AO change at cluster switches vs GT, over the same ratio elsewhere"),
    "held_out_class": ("max", 6.0, "worst held-out-class error / in-class error"),
    "noise_degradation": ("max", 2.0, "error fitted on lowest-spp GT / on highest-spp GT"),
    "extrapolation": ("max", 4.0, "error of farthest 10 % poses / nearest 50 %"),
    "grid_best_ratio": ("max", 1.5, "model configuration's error / best grid error"),
    "tiny_clusters": ("max", 1.5, "error with 8x clusters per class / 1x"),
}


def load_thresholds(path: Path | None) -> dict[str, float]:
    """Default limits, overridden from a TOML or JSON file ``{name: limit}``."""
    limits = {k: v[1] for k, v in THRESHOLDS.items()}
    if path is None:
        return limits
    path = Path(path)
    if not path.exists():
        raise file_error(path, "no such thresholds file")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix == ".json":
            data = json.loads(text)
        else:
            try:
                import tomllib
            except ImportError:  # Python 3.10
                import tomli as tomllib
            data = tomllib.loads(text)
    except Exception as e:  # TOMLDecodeError / JSONDecodeError carry line numbers in the message
        line = getattr(e, "lineno", None)  # JSON; tomllib only says "(at line N, ...)"
        if line is None:
            m = re.search(r"line (\d+)", str(e))
            line = int(m.group(1)) if m else None
        raise file_error(path, f"not valid {'JSON' if path.suffix == '.json' else 'TOML'} ({e})", line) from None
    if not isinstance(data, dict):
        raise file_error(path, "expected a table of name = limit")
    for name, value in data.items():
        if name not in THRESHOLDS:
            raise file_error(path, f"unknown threshold {name!r} (known: {', '.join(THRESHOLDS)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise file_error(path, f"threshold {name!r} must be a finite number, got {value!r}")
        limits[name] = float(value)
    return limits


def judge(values: dict[str, float | None], limits: dict[str, float]) -> dict[str, dict]:
    """{name: {"value", "limit", "direction", "passed", "what"}} for every threshold.

    A metric that could not be measured (None/NaN; e.g. no cluster switches in the test frames)
    is reported with ``passed = None`` and does not fail the run; the report says why.
    """
    out = {}
    for name, (direction, _, what) in THRESHOLDS.items():
        v = values.get(name)
        lim = limits[name]
        if v is None or (isinstance(v, float) and math.isnan(v)):
            ok = None
        else:
            ok = bool(v <= lim) if direction == "max" else bool(v >= lim)
        out[name] = {"value": v, "limit": lim, "direction": direction, "passed": ok, "what": what}
    return out
