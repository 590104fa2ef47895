"""Pass/fail thresholds of ``aomitsuba validate`` (the command exits 1 when one fails).

Each threshold has a fixed direction (``max``: the measured value must be <= the limit;
``min``: >= the limit). A thresholds file (TOML or JSON) overrides limits by name, e.g.::

    vertex_mae = 0.02
    pop = 2.0

Why these defaults (AO is in [0,1]). Measured on the MakeHuman report (reports/validate-makehuman:
13,380 vertices, 1,033 synthetic frames at 256 spp, 15 held-out sequences; ClusteredAO K=10 D=10
fitted on the training sequences; reference: 24 test frames at 4096 spp, mean std error 0.0011),
the static baseline validated the same way on the same dataset, and the small procedural test
data (200 frames at 64 spp):

- ``vertex_mae`` 0.02 / ``heldout_vertex_mae`` 0.02: mean |AO error| per vertex against the
  reference bake of held-out test frames, of the model as given and of its configuration refitted
  on the training sequences only. MakeHuman: K10 D10 0.0082, static 0.034 (the pose-dependent AO
  it ignores); 0.02 sits between them (their geometric mean is 0.017) and is about 2.5 grey levels
  of 8-bit sRGB in mid-tones. The 256-spp GT itself is 0.0069 from the reference.
- ``static_ratio`` 0.5: the refitted model's error over the static baseline's on the same
  frames (MakeHuman 0.24; the static baseline is 1 by definition): a pose-dependent model must
  remove at least half of the error of ignoring the pose.
- ``image_mae`` 0.02: mean image MAE (a), model raster vs GT raster over the validation views
  (MakeHuman: K10 D10 0.012, static 0.061; (b), GT per-vertex raster vs Mitsuba's per-pixel AO --
  the floor of any per-vertex model -- 0.0092).
- ``camera_iou`` 0.98: silhouettes of the raster and Mitsuba's reference (MakeHuman 0.9998, the
  procedural scene 0.9995-1.0; a mirrored or flipped camera gives < 0.95).
- ``pop`` 1.5: change of the model's AO across cluster switches relative to GT's, over the same
  ratio elsewhere (1 = no pop). MLS blending: MakeHuman 1.12, procedural 0.89-1.29; the same
  clusters without blending: 1.23 and 2.75.
- ``held_out_class`` 5.0: error on a motion class left out of training over its in-class error.
  MakeHuman: 1.8 (walk) to 3.5 (crouch). Unseen motion is extrapolation; at these ratios the
  model is already about as bad there as the static baseline (the report says which).
- ``noise_degradation`` 2.0: held-out error of a model fitted on 64-spp GT over one fitted on
  1024-spp GT (MakeHuman 1.54: 0.0117 vs 0.0076, while the 64-spp data itself is 0.018 off).
- ``extrapolation`` 3.0: error of the 10 % test poses farthest from any cluster over the nearest
  50 % (MakeHuman 1.9, Spearman 0.38; static 1.9).
- ``grid_best_ratio`` 1.5: the model's configuration against the best of the clusters x dims
  grid, refitted alike (MakeHuman: K10 D10 1.19, best K15 D15 0.0069; static 4.9).
- ``tiny_clusters`` 1.25: error with 8x more clusters than motion classes over error with one
  cluster per class (MakeHuman 0.66, procedural 0.64: more, smaller clusters still help here).

The static baseline on MakeHuman fails vertex_mae, heldout_vertex_mae, static_ratio, image_mae
and grid_best_ratio; the K10 D10 model passes all eleven.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

from ..bounded import read_text
from ..errors import file_error

#: The real-motion profile (a thresholds file): absolute limits by the same rule as the
#: defaults, applied to the held-out-subject figures of reports/table1_cmu (see the file).
REAL_MOTION_THRESHOLDS = Path(__file__).with_name("real_motion.toml")

#: name -> (direction, default limit, what is measured)
THRESHOLDS: dict[str, tuple[str, float, str]] = {
    "vertex_mae": ("max", 0.02, "model mean |AO error| per vertex, held-out test sequences"),
    "heldout_vertex_mae": ("max", 0.02, "refitted on training sequences only: mean |error| on test"),
    "static_ratio": ("max", 0.5, "refitted model's held-out error / static baseline's"),
    "image_mae": ("max", 0.02, "mean image MAE, model raster vs GT raster (a)"),
    "camera_iou": ("min", 0.98, "worst silhouette IoU raster vs Mitsuba reference"),
    "pop": ("max", 1.5, "AO change at cluster switches vs GT, over the same ratio elsewhere"),
    "held_out_class": ("max", 5.0, "worst held-out-class error / in-class error"),
    "noise_degradation": ("max", 2.0, "error fitted on lowest-spp GT / on highest-spp GT"),
    "extrapolation": ("max", 3.0, "error of farthest 10 % poses / nearest 50 %"),
    "grid_best_ratio": ("max", 1.5, "model configuration's error / best grid error"),
    "tiny_clusters": ("max", 1.25, "error with 8x clusters per class / 1x"),
}


def load_thresholds(path: Path | None) -> dict[str, float]:
    """Default limits, overridden from a TOML or JSON file ``{name: limit}``."""
    limits = {k: v[1] for k, v in THRESHOLDS.items()}
    if path is None:
        return limits
    path = Path(path)
    text = read_text(path, "thresholds file")   # a FIFO or device is refused, never read
    try:
        if path.suffix == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except RecursionError:
        raise file_error(path, f"not valid {'JSON' if path.suffix == '.json' else 'TOML'} (nested too deeply)") from None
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
