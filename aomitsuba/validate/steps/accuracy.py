"""Step 2: accuracy in vertex space: the model as given on the test frames, its configuration
refitted on the training sequences and the static baseline alike (both skipped without a
training split), against the reference bake and the dataset's own GT; the per-frame,
histogram and painted-body pictures."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.base import clone

from ...camera import Camera
from ...model import StaticAO
from ...model.evaluate import mean_abs_error
from ...model.io import model_bytes
from ...plain import json_safe
from .. import plots, stability
from ..metrics import heatmap_png, vertex_metrics
from ..raster import Rasterizer
from .context import Run, Step, label, shape
from .reference import Reference


@dataclass(kw_only=True)
class Accuracy(Step):
    """The model's test-frame predictions and errors, for the later steps and the page.

    ``pred`` [T,V] on the test frames (T = their number), ``err`` [T,V] f64 |pred - GT|;
    ``nearest`` [T] the nearest cluster per test frame (zeros for the proxy model), ``switches``
    [T] bool: it changed within a sequence; ``refit``: the configuration refitted on the training
    sequences (None without a split), ``held``/``static_err``: its and the static baseline's
    error against the dataset GT; ``vs_ref``: the errors against the reference bake (the
    thresholds'); ``vm``: :func:`~aomitsuba.validate.metrics.vertex_metrics` of the model as
    given; ``per_class`` {label: error}; ``noise``: mean GT std error on the test frames (None if
    not stored); ``in_sample``: the model's metadata says it saw the test frames; ``figures``:
    page links ``frames``, ``histogram`` and ``body`` [(link, caption)].
    ``metrics``: {"data", "model", "accuracy"}."""

    pred: np.ndarray
    err: np.ndarray
    nearest: np.ndarray
    switches: np.ndarray
    refit: object
    held: float | None
    static_err: float | None
    vs_ref: dict
    vm: dict
    per_class: dict
    noise: float | None
    in_sample: bool
    figures: dict


def accuracy(run: Run, ref: Reference) -> Accuracy:
    """Measure the model's accuracy on the test frames (see the module docstring)."""
    inp, test, train = run.inputs, run.test, run.train
    model = inp.model
    step = Step()  # metrics, values and skips while measuring
    x = inp.inputs_for(model)      # the model's inputs (pose features, or skin matrices)
    xt, at = x[test], inp.ao[test]
    pred = model.predict(xt)
    err = np.abs(pred.astype(np.float64) - at)
    vm = vertex_metrics(pred, at)
    per_class = {c: float(err[inp.labels[test] == c].mean()) for c in np.unique(inp.labels[test])}
    noise = float(np.nanmean(inp.std_error[test])) if np.isfinite(inp.std_error[test]).any() else None

    # the configuration refitted on the training sequences, and the static baseline alike
    xr, ao_ref = x[ref.rows], ref.ao
    if run.split:
        t0 = time.perf_counter()
        refit = clone(model).fit(x[train], inp.ao[train], groups=inp.sequence[train])
        fit_s = time.perf_counter() - t0
        static = StaticAO().fit(inp.features[train], inp.ao[train], groups=inp.sequence[train])
        static_pred = static.predict(inp.features[test])
        held, static_err = mean_abs_error(refit.predict(xt), at), mean_abs_error(static_pred, at)
        static_per_class = {c: mean_abs_error(static_pred[inp.labels[test] == c],
                                              at[inp.labels[test] == c]) for c in per_class}
        refit_ref = mean_abs_error(refit.predict(xr), ao_ref)
        static_ref = mean_abs_error(static.predict(inp.features[ref.rows]), ao_ref)
    else:
        refit = static = held = static_err = refit_ref = static_ref = None
        step.skip("accuracy.refit_on_train", "the model's configuration", ("heldout_vertex_mae",))
        step.skip("accuracy.static_on_test", "the static baseline", ("static_ratio",))
    # against the reference bake (its noise is far below the dataset GT's): the thresholds
    vs_ref = {"model": mean_abs_error(model.predict(xr), ao_ref), "refit": refit_ref,
              "static": static_ref, "dataset_gt": mean_abs_error(inp.ao[ref.rows], ao_ref)}

    meta = dict(getattr(model, "meta_", {}) or {})
    in_sample = _saw_test_frames(meta, inp, test)
    k, d = shape(model)
    step.metrics["data"] = {
        "dataset": str(inp.dataset), "character": inp.character.name, "character_hash": inp.character.content_hash,
        "vertices": int(inp.character.n_vertices), "frames": int(len(inp.ao)), "gt_spp": inp.spp,
        "classes": {c: int((inp.labels == c).sum()) for c in np.unique(inp.labels)},
        "sequences": int(len(np.unique(inp.sequence))), "train_frames": int(train.sum()),
        "test_frames": int(test.sum()), "test_sequences": int(len(np.unique(inp.sequence[test]))),
        "train_sequences": int(len(np.unique(inp.sequence[train]))), "gt_noise_test": noise}
    step.metrics["model"] = {"file": str(inp.model_path), "estimator": type(model).__name__,
                             "params": json_safe({**model.get_params(), **({"rig": label(model)} if k is None else {})}),
                             "clusters": k, "dims": d,
                             "bytes": int(model_bytes(model)), "meta": json_safe(meta),
                             "fitted_on_test_frames": in_sample}
    frame_err = err.mean(axis=1)
    nearest = np.zeros(len(xt), int) if k is None else stability.nearest_cluster(model, xt)[0]
    seq_t = inp.sequence[test]
    switches = np.r_[False, (nearest[1:] != nearest[:-1]) & (seq_t[1:] == seq_t[:-1])]
    step.metrics["accuracy"] = {"model_on_test": vm, "per_class": per_class,
                                "refit_on_train": None if refit is None else
                                {"mae": held, "fit_seconds": fit_s,
                                 "ridge": [float(r) for r in getattr(refit, "ridge_", [])]},
                                "static_on_test": None if static is None else
                                {"mae": static_err, "per_class": static_per_class},
                                "vs_reference": vs_ref,
                                "worst_frames": [int(i) for i in np.flatnonzero(test)[np.argsort(frame_err)[-5:][::-1]]]}
    step.values["vertex_mae"] = vs_ref["model"]
    if refit is not None:
        step.values["heldout_vertex_mae"] = vs_ref["refit"]
        step.values["static_ratio"] = vs_ref["refit"] / max(vs_ref["static"], 1e-12)

    p_frames, r_frames = run.rel("frame_errors.png")
    plots.frame_errors_plot(p_frames, frame_err, seq_t, switches if (k or 0) > 1 else None,
                            np.nanmean(inp.std_error[test], axis=1) if noise is not None else None,
                            inp.labels[test], title="Model error per test frame (vs dataset GT)")
    p_hist, r_hist = run.rel("histogram.png")
    plots.histogram_plot(p_hist, err, noise, title="Per-vertex, per-frame |error| on the test frames")
    body = _paint_vertex_error(run, err.mean(axis=0))
    return step.finish(Accuracy, pred=pred, err=err, nearest=nearest, switches=switches, refit=refit,
                       held=held, static_err=static_err, vs_ref=vs_ref, vm=vm, per_class=per_class,
                       noise=noise, in_sample=in_sample,
                       figures={"frames": r_frames, "histogram": r_hist, "body": body})


def _saw_test_frames(meta: dict, inp, test) -> bool:
    """True when the model's metadata says it was fitted on this dataset, unless it records that
    it used only the training sequences of this hold-out split (``train_split``)."""
    src = meta.get("train_dataset")
    if not src or "train_split" in meta:
        return False
    try:
        return Path(src).resolve() == Path(str(inp.dataset)).resolve()
    except OSError:
        return Path(src).name == Path(str(inp.dataset)).name


def _paint_vertex_error(run: Run, vertex_err: np.ndarray) -> list[tuple[str, str]]:
    """Per-vertex mean |error| painted on the rest pose, front and back: [(link, caption)]."""
    inp = run.inputs
    verts = np.asarray(inp.character.vertices, np.float32)
    views = [framing(verts, "front", (0.0, -1.0, 0.0), run.settings.image_scale),
             framing(verts, "back", (0.0, 1.0, 0.0), run.settings.image_scale)]
    vmax = float(np.quantile(vertex_err, 0.99))
    out = []
    with Rasterizer() as r:
        for cam in views:
            im = r.render(verts, inp.faces, cam, values=vertex_err)
            p, rel = run.rel(f"vertex_error_{cam.name}.png")
            heatmap_png(p, im.value, im.mask, vmax=vmax, title=f"mean |error| per vertex ({cam.name}, rest pose)",
                        label="mean |AO error|")
            out.append((rel, f"Per-vertex mean |error| over the test frames, painted on the rest pose ({cam.name})."))
    return out


def framing(verts: np.ndarray, name: str, direction, scale: float, fov: float = 30.0):
    """A camera looking at the bounding box of ``verts`` [V,3] from ``direction``, framing it."""
    lo, hi = verts.min(0).astype(float), verts.max(0).astype(float)
    centre = 0.5 * (lo + hi)
    w, h = max(8, int(round(320 * scale))), max(8, int(round(400 * scale)))
    half = 0.5 * max((hi - lo)[2], max((hi - lo)[:2]) * h / w) * 1.08
    dist = half / math.tan(math.radians(fov) / 2) + 0.5 * max((hi - lo)[:2])
    eye = centre + dist * np.asarray(direction, float)
    return Camera(name, tuple(eye), tuple(centre), (0.0, 0.0, 1.0), fov, w, h)
