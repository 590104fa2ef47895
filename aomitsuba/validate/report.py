"""``aomitsuba validate``: pictures and numbers that decide whether a fitted AO model is good.

:func:`run_validation` works on :class:`~aomitsuba.validate.inputs.Inputs` and writes into OUT:

- ``report.html`` (+ ``img/``): self-contained, relative links only;
- ``metrics.json``: every number of the report and each threshold's verdict;
- ``screenshot.png``: the page as headless Chromium shows it (when Chromium is installed).

Protocol. The dataset's sequences are split (:func:`~aomitsuba.validate.stability.holdout_split`,
by default the last quarter of each class's sequences is the test set), or, with
``Settings.hold_out`` (CLI ``--hold-out``), the test set is exactly the frames whose label matches
one of its glob patterns (:func:`~aomitsuba.validate.stability.label_holdout`, e.g. ``*:s3``: one
subject of motion capture labelled ``<class>:s<subject>``) and every other frame trains; a pattern
that matches no label, or patterns that match every frame, are an error. The model *as given* is
scored on the test frames; since it may have been fitted on all of the dataset, its
configuration is also *refitted* on the training sequences alone and scored on the same test
frames (both must pass). Every method of the speed-accuracy chart and the stability suite is
refitted the same way, each fit given the training frames' sequence ids as ``groups`` (ridge
lambdas cross-validated over whole sequences, as ``aomitsuba fit`` does). The chart's errors are measured against a reference bake of a subset
of the test frames at ``ref_spp`` (>= 4096 by default), with its own seed, so the models'
errors are not flattered by the training data's own noise pattern.

A dataset that cannot be split (no class has two or more sequences, e.g. a test set of a single
clip; only without ``hold_out``) validates the model as given on all of its frames: its accuracy,
the reference bake, the image views, the transitions, the extrapolation study and the timings
(the model and the GT bake on the chart) still run; every section that refits on training frames
(the refitted configuration, the static baseline, the chart's other methods, the held-out class,
noisy GT, clusters x dims and tiny-cluster studies) is skipped. ``metrics["skipped"]`` and the page
say which and why; their thresholds are reported as skipped (``passed`` None, with ``skipped``:
the reason), and ``metrics["passed"]`` is decided by the measured ones. ``metrics["protocol"]``
states the protocol used (kind, patterns, test/train frames and sequences).
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from sklearn.base import clone

from .. import atomic
from ..errors import AomitsubaError
from ..motion.cmu import label_class
from ..plain import json_safe, versions
from . import plots, stability
from .compare import PAIRS, compare_view
from .html import Html, fmt
from .metrics import heatmap_png, vertex_metrics
from .raster import Rasterizer
from .srgb import write_png
from .thresholds import judge, load_thresholds

BACKGROUND = np.array([0.02, 0.025, 0.045], np.float32)  # linear; dark blue-grey, unlike any AO grey



@dataclass
class Settings:
    """Knobs of a validation run (the CLI exposes each)."""

    test_fraction: float = 0.25
    image_frames: int = 3        # validation frames for image comparisons (from the reference frames)
    image_spp: int = 256         # Mitsuba per-pixel reference samples
    image_scale: float = 1.0     # scale of the scene cameras' resolution
    ref_spp: int = 4096          # reference per-vertex bake of test frames
    ref_frames: int = 24
    bake_spps: tuple = (16, 64, 256, 1024)   # GT bake points on the speed-accuracy chart
    noise_spps: tuple = (64, 256, 1024)      # noisy-GT robustness: training data spp
    noise_frames: int = 240                  # training frames re-baked per noise level
    grid_clusters: tuple = (2, 5, 10, 15)
    grid_dims: tuple = (2, 5, 10, 15)
    tiny_multiples: tuple = (1, 2, 4, 8)
    seed: int = 0
    timing_repeats: int = 3
    browser: bool = True
    cameras: tuple = ()                      # scene camera names for the image comparisons (all if empty)
    hold_out: tuple = ()                     # label globs of the test frames (default: holdout_split)

    def check(self) -> None:
        if not 0 < self.test_fraction < 1:
            raise AomitsubaError(f"--test-fraction must be in (0, 1), got {self.test_fraction}")
        for name in ("image_frames", "ref_frames", "noise_frames", "image_spp", "ref_spp", "timing_repeats"):
            if getattr(self, name) < 1:
                raise AomitsubaError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.image_frames > self.ref_frames:
            raise AomitsubaError(f"--image-frames {self.image_frames} exceeds --ref-frames {self.ref_frames}")
        if not self.image_scale > 0:
            raise AomitsubaError(f"--image-scale must be > 0, got {self.image_scale}")
        for name in ("bake_spps", "noise_spps", "grid_clusters", "grid_dims", "tiny_multiples"):
            vals = getattr(self, name)
            if not vals or any(int(v) != v or v < (0 if name == "grid_dims" else 1) for v in vals):
                raise AomitsubaError(f"--{name.replace('_', '-')}: positive integers expected, got {vals}")
        if max(self.bake_spps) >= self.ref_spp or max(self.noise_spps) >= self.ref_spp:
            raise AomitsubaError(f"--ref-spp {self.ref_spp} must exceed every --bake-spps/--noise-spps")
        if isinstance(self.hold_out, str) or any(not isinstance(p, str) or not p.strip() for p in self.hold_out):
            raise AomitsubaError(f"--hold-out: non-empty label patterns expected, got {self.hold_out!r}")


# -- helpers ---------------------------------------------------------------------------------

def _write_json(path: Path, data) -> None:
    atomic.write_text(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def _spread(n_total: int, n: int) -> np.ndarray:
    """n indices spread evenly over range(n_total) (all of them if n >= n_total)."""
    if n >= n_total:
        return np.arange(n_total)
    return np.unique(np.round(np.linspace(0, n_total - 1, n)).astype(np.int64))


def _shape(model) -> tuple[int | None, int | None]:
    """(K, D) of a fitted model's state; (None, None) for the proxy model (no pose clusters)."""
    if hasattr(model, "rig"):
        return None, None
    return int(model.coef_.shape[0]), int(model.coef_.shape[2] - 1)


def _label(model) -> str:
    k, d = _shape(model)
    return f"proxy ({len(model.rig.sphere_bone)} spheres)" if k is None else f"K{k} D{d}"


def _eval_time(model, features, repeats: int) -> float:
    """Seconds per frame of Dr.Jit evaluation (blending weights included)."""
    from ..model.evaluate import seconds_per_frame
    return seconds_per_frame(model, features, repeats)


def _mae(pred, ref) -> float:
    return float(np.abs(np.asarray(pred, np.float64) - ref).mean())


def _clustered_template(model):
    """A ClusteredAO with the model's settings where it is one (the grid, tiny clusters)."""
    from ..model import ClusteredAO
    if type(model) is ClusteredAO:
        return ClusteredAO(**model.get_params())
    return ClusteredAO()


# -- the run ---------------------------------------------------------------------------------

@dataclass
class _Ctx:
    inp: object
    s: Settings
    out: Path
    img: Path
    test: np.ndarray
    train: np.ndarray
    metrics: dict = field(default_factory=dict)
    page: Html = None
    timings: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)            # section -> reason
    skipped_thresholds: dict = field(default_factory=dict)  # threshold -> reason

    def rel(self, name: str) -> tuple[Path, str]:
        return self.img / name, f"img/{name}"

    @property
    def split(self) -> bool:
        """True when there are training frames (False: the model is validated as given)."""
        return bool(self.train.any())

    def skip(self, section: str, what: str, thresholds=()) -> str:
        """Record that ``section`` (which refits ``what`` on the training frames) is skipped for
        want of a training split, and the thresholds it would have measured; returns the reason."""
        reason = f"refits {what} on training frames: there are none ({NO_SPLIT_WHY})"
        self.skipped[section] = reason
        for name in thresholds:
            self.skipped_thresholds[name] = reason
        return reason


NO_SPLIT_WHY = "no class has two or more sequences, so none can be held out"
NO_SPLIT = f"no training split ({NO_SPLIT_WHY})"


def _split(inp, s: Settings) -> tuple[np.ndarray, dict]:
    """[F] bool test mask and the protocol that chose it (see the module docstring)."""
    labels, seq = inp.labels, inp.sequence
    if s.hold_out:
        test = stability.label_holdout(labels, s.hold_out)
        kind = "hold_out"
        how = (f"test frames: those labelled {', '.join(s.hold_out)} (label globs); "
               "training frames: all others")
    else:
        test = stability.holdout_split(labels, seq, s.test_fraction)
        kind = "sequence_split"
        how = (f"test frames: per class, the last {100 * s.test_fraction:g} % of its sequences (rounded up, "
               "at least one, never all); training frames: the other sequences")
        if not test.any():
            test = np.ones(len(labels), bool)
            kind = "none"
            how = (f"{NO_SPLIT}: the model is validated as given on all frames, and the sections "
                   "that refit on training frames are skipped")
    train = ~test
    protocol = {"kind": kind, "description": how, "hold_out": list(s.hold_out),
                "test_fraction": s.test_fraction if kind == "sequence_split" else None,
                "test_frames": int(test.sum()), "train_frames": int(train.sum()),
                "test_sequences": int(len(np.unique(seq[test]))),
                "train_sequences": int(len(np.unique(seq[train]))),
                "sequences_in_both": int(len(np.intersect1d(seq[test], seq[train]))),
                "test_labels": [str(c) for c in np.unique(labels[test])]}
    return test, protocol


def run_validation(inputs, out, settings: Settings | None = None, thresholds: dict | None = None,
                   command: str = "") -> dict:
    """Run everything, write the report folder, return metrics (``metrics["passed"]``)."""
    s = settings or Settings()
    s.check()
    limits = thresholds or load_thresholds(None)
    test, protocol = _split(inputs, s)  # before any work: a bad pattern is a one-line error
    out = Path(out)
    img = out / "img"
    img.mkdir(parents=True, exist_ok=True)
    for old in img.glob("*.png"):  # the previous run's pictures (names depend on the frames)
        old.unlink()
    if inputs.work is None:
        inputs.work = out / "_work"
    ctx = _Ctx(inputs, s, out, img, test, ~test)
    ctx.metrics["protocol"] = protocol
    ctx.page = Html(f"AO model validation: {Path(str(inputs.model_path)).name} on {Path(str(inputs.dataset)).name}")
    t_all = time.perf_counter()

    values = {}
    sections = []  # page writers, in order; the page is written once everything is measured
    for step in (_reference, _accuracy, _views, _speed_accuracy, _stability):
        t0 = time.perf_counter()
        step(ctx, values, sections)
        ctx.timings[step.__name__.strip("_")] = time.perf_counter() - t0

    verdict = judge(values, limits)
    for name, reason in ctx.skipped_thresholds.items():  # not measured: no pass claimed
        assert verdict[name]["passed"] is None, name
        verdict[name]["skipped"] = reason
    passed = all(v["passed"] is not False for v in verdict.values())  # over the measured ones
    ctx.metrics["skipped"] = ctx.skipped
    ctx.metrics["thresholds"] = verdict
    ctx.metrics["passed"] = passed
    ctx.metrics["settings"] = asdict(s)
    ctx.metrics["command"] = command
    ctx.metrics["versions"] = versions()
    ctx.timings["total"] = time.perf_counter() - t_all
    ctx.metrics["timings_s"] = ctx.timings

    _write_page(ctx, verdict, passed, sections, command)
    _write_json(out / "metrics.json", ctx.metrics)
    if s.browser:
        _browser_check(ctx)
        _write_json(out / "metrics.json", ctx.metrics)
    return ctx.metrics


def _browser_check(ctx) -> None:
    from .browser import check_report, find_chromium
    if find_chromium() is None:
        ctx.metrics["browser"] = {"checked": False, "reason": "chromium not installed"}
        return
    r = check_report(ctx.out / "report.html", ctx.out / "screenshot.png")
    r["screenshot"] = "screenshot.png"
    ctx.metrics["browser"] = {"checked": True, **r}
    if r["broken"]:
        raise AomitsubaError(f"{ctx.out / 'report.html'}: images that do not load: {', '.join(r['broken'])}")


# -- 1. accuracy in vertex space --------------------------------------------------------------

def _accuracy(ctx, values, sections):
    from ..model import StaticAO
    from ..model.io import model_bytes

    inp, test, train = ctx.inp, ctx.test, ctx.train
    model = inp.model
    x = inp.inputs_for(model)      # the model's inputs (pose features, or skin matrices)
    xt, at = x[test], inp.ao[test]
    pred = model.predict(xt)
    err = np.abs(pred.astype(np.float64) - at)
    vm = vertex_metrics(pred, at)
    per_class = {c: float(err[inp.labels[test] == c].mean()) for c in np.unique(inp.labels[test])}
    noise = float(np.nanmean(inp.std_error[test])) if np.isfinite(inp.std_error[test]).any() else None

    # the configuration refitted on the training sequences, and the static baseline alike
    xr, ref = x[ctx.ref["rows"]], ctx.ref["ao"]
    if ctx.split:
        t0 = time.perf_counter()
        refit = clone(model).fit(x[train], inp.ao[train], groups=inp.sequence[train])
        fit_s = time.perf_counter() - t0
        static = StaticAO().fit(inp.features[train], inp.ao[train], groups=inp.sequence[train])
        static_pred = static.predict(inp.features[test])
        held, static_err = _mae(refit.predict(xt), at), _mae(static_pred, at)
        static_per_class = {c: _mae(static_pred[inp.labels[test] == c], at[inp.labels[test] == c])
                            for c in per_class}
        refit_ref = _mae(refit.predict(xr), ref)
        static_ref = _mae(static.predict(inp.features[ctx.ref["rows"]]), ref)
    else:
        refit = static = held = static_err = refit_ref = static_ref = None
        ctx.skip("accuracy.refit_on_train", "the model's configuration", ("heldout_vertex_mae",))
        ctx.skip("accuracy.static_on_test", "the static baseline", ("static_ratio",))
    # against the reference bake (its noise is far below the dataset GT's): the thresholds
    vs_ref = {"model": _mae(model.predict(xr), ref), "refit": refit_ref,
              "static": static_ref, "dataset_gt": _mae(inp.ao[ctx.ref["rows"]], ref)}

    meta = dict(getattr(model, "meta_", {}) or {})
    in_sample = _saw_test_frames(meta, inp, test)
    k, d = _shape(model)
    ctx.metrics["data"] = {
        "dataset": str(inp.dataset), "character": inp.character.name, "character_hash": inp.character.content_hash,
        "vertices": int(inp.character.n_vertices), "frames": int(len(inp.ao)), "gt_spp": inp.spp,
        "classes": {c: int((inp.labels == c).sum()) for c in np.unique(inp.labels)},
        "sequences": int(len(np.unique(inp.sequence))), "train_frames": int(train.sum()),
        "test_frames": int(test.sum()), "test_sequences": int(len(np.unique(inp.sequence[test]))),
        "train_sequences": int(len(np.unique(inp.sequence[train]))), "gt_noise_test": noise}
    ctx.metrics["model"] = {"file": str(inp.model_path), "estimator": type(model).__name__,
                            "params": json_safe({**model.get_params(), **({"rig": _label(model)} if k is None else {})}),
                            "clusters": k, "dims": d,
                            "bytes": int(model_bytes(model)), "meta": json_safe(meta),
                            "fitted_on_test_frames": in_sample}
    frame_err = err.mean(axis=1)
    nearest = np.zeros(len(xt), int) if k is None else stability.nearest_cluster(model, xt)[0]
    seq_t = inp.sequence[test]
    switches = np.r_[False, (nearest[1:] != nearest[:-1]) & (seq_t[1:] == seq_t[:-1])]
    ctx.metrics["accuracy"] = {"model_on_test": vm, "per_class": per_class,
                               "refit_on_train": None if refit is None else
                               {"mae": held, "fit_seconds": fit_s,
                                "ridge": [float(r) for r in getattr(refit, "ridge_", [])]},
                               "static_on_test": None if static is None else
                               {"mae": static_err, "per_class": static_per_class},
                               "vs_reference": vs_ref,
                               "worst_frames": [int(i) for i in np.flatnonzero(test)[np.argsort(frame_err)[-5:][::-1]]]}
    values["vertex_mae"] = vs_ref["model"]
    if refit is not None:
        values["heldout_vertex_mae"] = vs_ref["refit"]
        values["static_ratio"] = vs_ref["refit"] / max(vs_ref["static"], 1e-12)

    p_frames, r_frames = ctx.rel("frame_errors.png")
    plots.frame_errors_plot(p_frames, frame_err, seq_t, switches if (k or 0) > 1 else None,
                            np.nanmean(inp.std_error[test], axis=1) if noise is not None else None,
                            inp.labels[test], title="Model error per test frame (vs dataset GT)")
    p_hist, r_hist = ctx.rel("histogram.png")
    plots.histogram_plot(p_hist, err, noise, title="Per-vertex, per-frame |error| on the test frames")
    body = _paint_vertex_error(ctx, err.mean(axis=0))
    ctx.accuracy = {"pred": pred, "err": err, "nearest": nearest, "switches": switches, "refit": refit,
                    "static_err": static_err}

    def write(page):
        page.h2("Accuracy per vertex", "accuracy")
        if in_sample:
            page.p("<b>Note:</b> the model's metadata says it was fitted on this dataset, so the test frames "
                   "were in its training set and the 'as given' numbers are in-sample. "
                   + ("The refitted row (same configuration, training sequences only) is the honest held-out "
                      "error." if refit is not None else "Without a training split there is no held-out "
                      "refit to compare with."))
        nref = len(ctx.ref["rows"])
        where = "the held-out test sequences" if ctx.split else "all frames (nothing is held out)"
        page.p(f"Mean |error| per vertex on {where}: against the reference bake of {nref} "
               f"test frames ({ctx.s.ref_spp} spp; the thresholds use these) and against the dataset's own GT on "
               f"all {int(test.sum())} test frames ({inp.spp} spp, which includes that GT's noise).")
        rows = [["model as given", vs_ref["model"], vm["mae"], vm["rmse"], vm["psnr"], vm["p99"], vm["max"]]]
        if refit is not None:
            rows += [["same configuration refitted on training sequences", vs_ref["refit"], held, None, None, None, None],
                     ["static baseline (refitted alike)", vs_ref["static"], static_err, None, None, None, None]]
        rows += [["the dataset GT itself", vs_ref["dataset_gt"], None, None, None, None, None],
                 ["GT noise (mean std error, test frames)", None, noise, None, None, None, None]]
        page.table(["", f"vs reference ({nref} frames)", "vs dataset GT", "RMSE vs GT", "PSNR vs GT (dB)",
                    "p99 vs GT", "max vs GT"], rows)
        if refit is None:
            page.p(f"<b>Skipped</b>: the same configuration refitted on training sequences, and the static "
                   f"baseline refitted alike ({NO_SPLIT}).")
        page.table(["class", "mean |error|"], [[c, e] for c, e in per_class.items()])
        page.figure(r_frames, "Mean |AO error| per test frame against the dataset's GT; grey lines separate "
                    "sequences, red ticks mark frames where the nearest cluster changes; the dashed line is "
                    "the GT's own standard error.")
        page.figure(r_hist, "Distribution of |error| over all test vertices and frames (log count).")
        for r, cap in body:
            page.figure(r, cap, width=360)
    sections.append(write)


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


def _paint_vertex_error(ctx, vertex_err: np.ndarray) -> list[tuple[str, str]]:
    """Per-vertex mean |error| painted on the rest pose, front and back."""
    inp = ctx.inp
    verts = np.asarray(inp.character.vertices, np.float32)
    views = [_framing(verts, "front", (0.0, -1.0, 0.0), ctx.s.image_scale),
             _framing(verts, "back", (0.0, 1.0, 0.0), ctx.s.image_scale)]
    vmax = float(np.quantile(vertex_err, 0.99))
    out = []
    with Rasterizer() as r:
        for cam in views:
            im = r.render(verts, inp.faces, cam, values=vertex_err)
            p, rel = ctx.rel(f"vertex_error_{cam.name}.png")
            heatmap_png(p, im.value, im.mask, vmax=vmax, title=f"mean |error| per vertex ({cam.name}, rest pose)",
                        label="mean |AO error|")
            out.append((rel, f"Per-vertex mean |error| over the test frames, painted on the rest pose ({cam.name})."))
    return out


def _framing(verts: np.ndarray, name: str, direction, scale: float, fov: float = 30.0):
    """A camera looking at the bounding box of ``verts`` [V,3] from ``direction``, framing it."""
    from ..camera import Camera
    lo, hi = verts.min(0).astype(float), verts.max(0).astype(float)
    centre = 0.5 * (lo + hi)
    w, h = max(8, int(round(320 * scale))), max(8, int(round(400 * scale)))
    half = 0.5 * max((hi - lo)[2], max((hi - lo)[:2]) * h / w) * 1.08
    dist = half / math.tan(math.radians(fov) / 2) + 0.5 * max((hi - lo)[:2])
    eye = centre + dist * np.asarray(direction, float)
    return Camera(name, tuple(eye), tuple(centre), (0.0, 0.0, 1.0), fov, w, h)


def _scaled(camera, scale: float) -> tuple[int, int]:
    return max(8, int(round(camera.width * scale))), max(8, int(round(camera.height * scale)))


# -- 2. reference bake of test frames --------------------------------------------------------

def _reference(ctx, values, sections):
    """Bake a subset of the test frames at ref_spp (the truth for the chart and noise study)."""
    inp, s = ctx.inp, ctx.s
    test_rows = np.flatnonzero(ctx.test)
    rows = test_rows[_spread(len(test_rows), s.ref_frames)]  # model-independent: comparable runs
    ref, ref_se, ref_t = inp.bake(rows, s.ref_spp, "reference")
    ctx.ref = {"rows": rows, "ao": ref, "std_error": ref_se, "seconds_per_frame": ref_t}
    # the model's worst test frame (against the dataset GT), for the pictures only
    frame_err = np.abs(inp.model.predict(inp.inputs_for(inp.model)[test_rows]) - inp.ao[test_rows]).mean(axis=1)
    worst = int(test_rows[np.argmax(frame_err)])
    ctx.worst = {"row": worst, "ao": inp.bake([worst], s.ref_spp, "reference", timed=False)[0][0]}
    ds_gt = inp.ao[rows]
    ctx.metrics["reference"] = {"frames": [int(r) for r in rows], "spp": s.ref_spp,
                                "seconds_per_frame": ref_t, "mean_std_error": float(ref_se.mean()),
                                "dataset_gt_vs_reference": _mae(ds_gt, ref), "worst_frame": worst}


# -- 3. image comparisons -----------------------------------------------------------------

def _views(ctx, values, sections):
    inp, s = ctx.inp, ctx.s
    ref_rows, worst = ctx.ref["rows"], ctx.worst["row"]
    if s.image_frames >= 2:  # evenly spread test frames, then the model's worst
        pick = _spread(len(ref_rows), s.image_frames - 1)
        pick = pick[ref_rows[pick] != worst]
        rows = np.r_[ref_rows[pick], worst]
        gt_v = np.concatenate([ctx.ref["ao"][pick], ctx.worst["ao"][None]])
    else:
        pick = _spread(len(ref_rows), 1)
        rows, gt_v = ref_rows[pick], ctx.ref["ao"][pick]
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
                results.append(_view_images(ctx, vc))
    if not results:
        raise AomitsubaError(f"{inp.scene_name or 'scene'}: no cameras to render")
    agg = {}
    for pair in PAIRS:
        ms = [m for m, _ in results if pair in m["metrics"]]
        if ms:
            agg[pair] = {k: float(np.mean([m["metrics"][pair][k] for m in ms])) for k in ("mae", "rmse", "psnr", "ssim", "flip")}
    ctx.metrics["views"] = {"per_view": [m for m, _ in results], "mean": agg,
                            "reference_spp": s.image_spp if inp.reference_images else None,
                            "gt_per_vertex": f"reference bake, {s.ref_spp} spp"}
    values["image_mae"] = agg.get("model_vs_gt", {}).get("mae")
    values["camera_iou"] = min(ious) if ious else None

    def write(page):
        page.h2("Image comparisons", "images")
        page.p("Each row: one test frame from one scene camera. GT is the per-vertex AO of the reference "
               f"bake ({s.ref_spp} spp) drawn by the same raster as the model; the Mitsuba reference traces "
               f"AO per pixel ({s.image_spp} spp). Heatmaps: |difference| inside the character, silhouette "
               "pixels excluded. (a) model vs GT = model error; (b) GT vs Mitsuba = the limit of storing AO "
               "per vertex at all; (c) model vs Mitsuba = end to end. Images are linear AO shown through the "
               "sRGB curve.")
        if not inp.reference_images:
            page.p("<b>No Mitsuba per-pixel reference renderer was available</b>: (b), (c) and camera "
                   "agreement are not measured.")
        rows_t = []
        for m, _ in results:
            for p in PAIRS:
                mm = m["metrics"].get(p)
                if mm:
                    rows_t.append([str(m["frame"]), m["camera"], p, mm["mae"], mm["rmse"], mm["psnr"], mm["ssim"],
                                   mm["flip"], m["pixels"], "-" if m["iou"] is None else fmt(m["iou"], 5)])
        page.raw(f"<details><summary>Per-view metrics ({len(results)} views)</summary>")
        page.table(["frame", "camera", "comparison", "MAE", "RMSE", "PSNR (dB)", "SSIM", "FLIP", "pixels",
                    "silhouette IoU"], rows_t, left_cols=3)
        page.raw("</details>")
        page.table(["mean over views", "MAE", "RMSE", "PSNR", "SSIM", "FLIP"],
                   [[p] + [agg[p][k] for k in ("mae", "rmse", "psnr", "ssim", "flip")] for p in agg])
        for m, figs in results:
            tag = ", the model's worst test frame" if m["frame"] == worst else ""
            page.h3(f"frame {m['frame']} ({inp.labels[m['frame']]}{tag}), camera {m['camera']}")
            for rel, cap, width in figs:
                page.figure(rel, cap, width=width)
    sections.append(write)


def _view_images(ctx, vc) -> tuple[dict, list]:
    tag = f"f{vc.frame}_{vc.camera}"
    figs = []
    for name in ("gt", "model", "reference"):
        if name in vc.images:
            im = vc.images[name]
            p, rel = ctx.rel(f"{tag}_{name}.png")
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
        p, rel = ctx.rel(f"{tag}_{pair}.png")
        heatmap_png(p, d, vc.mask, vmax=vmax, title=pair.replace("_", " "), label="|AO difference|")
        figs.append((rel, f"|{pair.replace('_vs_', ' - ')}| (shared colour scale)", 215))
    m = {"frame": vc.frame, "camera": vc.camera, "iou": vc.iou, "metrics": vc.metrics,
         "pixels": int(vc.mask.sum())}
    return m, figs


# -- 4. speed vs accuracy ---------------------------------------------------------------------

def _speed_accuracy(ctx, values, sections):
    from ..model import GlobalLinearAO, NearestClusterAO, StaticAO
    from ..model.io import model_bytes

    inp, s = ctx.inp, ctx.s
    xtr, atr, gtr = inp.features[ctx.train], inp.ao[ctx.train], inp.sequence[ctx.train]
    rows, ref = ctx.ref["rows"], ctx.ref["ao"]
    xr = inp.features[rows]
    points = []

    def add(method, label, model, fit_s, extra=None):
        x = inp.inputs_for(model)
        pred = model.predict(x[rows])
        e_ref = _mae(pred, ref)
        e_gt = _mae(model.predict(x[ctx.test]), inp.ao[ctx.test])
        t = _eval_time(model, x[ctx.test], s.timing_repeats)
        k, d = _shape(model)
        pt = {"method": method, "label": label, "clusters": k, "dims": d, "bytes": int(model_bytes(model)),
              "time_s": t, "error": e_ref, "error_vs_dataset_gt": e_gt, "fit_seconds": fit_s}
        pt.update(extra or {})
        points.append(pt)
        return pt

    grid, skipped = None, None
    if ctx.split:
        for name, est in (("static", StaticAO()), ("global-linear", GlobalLinearAO())):
            t0 = time.perf_counter()
            m = est.fit(xtr, atr, groups=gtr)
            add(name, name, m, time.perf_counter() - t0)
        grid = stability.grid_sensitivity(_clustered_template(inp.model), xtr, atr, xr, ref,
                                          s.grid_clusters, s.grid_dims, groups=gtr)
        for (k, d), m in grid["models"].items():
            add("clustered+MLS", f"K{k} D{d}", m, grid["fit_seconds"][(k, d)])
            add("nearest-cluster", f"K{k} D{d}", NearestClusterAO.of(m), float("nan"))
        refit = ctx.accuracy["refit"]
        add("model", f"model {_label(refit)}", refit,
            ctx.metrics["accuracy"]["refit_on_train"]["fit_seconds"])
    else:  # the model as given is timed and scored; nothing is refitted
        skipped = ctx.skip("speed_accuracy.refitted_methods",
                           "static, global-linear and the clusters x dims grid")
        add("model", f"model {_label(inp.model)} (as given)", inp.model, None)
    # the GT bake itself: ray tracing at spp, bytes = a float32 table of the test frames
    n_test = int(ctx.test.sum())
    bake_rows = []
    for spp in s.bake_spps:
        ao_s, se_s, t_s = inp.bake(rows, int(spp), "test")
        pt = {"method": "GT bake", "label": f"{spp} spp", "clusters": None, "dims": None,
              "bytes": int(n_test * inp.character.n_vertices * 4), "time_s": t_s, "error": _mae(ao_s, ref),
              "error_vs_dataset_gt": None, "fit_seconds": None, "spp": int(spp),
              "mean_std_error": float(se_s.mean())}
        points.append(pt)
        bake_rows.append((int(spp), ao_s))
    ctx.bakes = dict(bake_rows)
    front_t = plots.pareto_front([p["time_s"] for p in points], [p["error"] for p in points])
    front_b = plots.pareto_front([p["bytes"] for p in points], [p["error"] for p in points])
    for p, a, b in zip(points, front_t, front_b):
        p["pareto_time"], p["pareto_bytes"] = bool(a), bool(b)
    ctx.metrics["speed_accuracy"] = {"points": points, "reference_spp": s.ref_spp,
                                     "reference_frames": int(len(rows)),
                                     "grid_failures": grid["failures"] if grid else None}
    ctx.grid = grid
    p_chart, r_chart = ctx.rel("speed_accuracy.png")
    plots.speed_accuracy_plot(p_chart, points, title=f"Speed vs accuracy ({inp.character.name}; error vs "
                              f"{s.ref_spp}-spp reference on {len(rows)} test frames)")
    table1 = _table1(ctx, points)

    def write(page):
        page.h2("Speed vs accuracy", "speed")
        page.p(("Every method refitted on the training sequences" if skipped is None else
                "Only the model as given and the GT bake (<b>skipped</b>: static, global-linear and the clusters x "
                f"dims grid, refitted on training frames; {NO_SPLIT})")
               + ", scored against the reference bake of test "
               f"frames ({s.ref_spp} spp). Evaluation time: Dr.Jit (LLVM, this machine's CPU) per frame, "
               "blending included, best of repeats; the GT bake's time is Mitsuba ray tracing per frame and "
               "its bytes a float32 table of the test animation's per-vertex AO. Circled: the Pareto front "
               "(nothing else is both faster/smaller and more accurate). Timings share 2 CPU cores with "
               "other work and are indicative.")
        page.figure(r_chart, "Speed (left) and size (right) against mean |AO error|.", width=1100)
        _write_table1(page, table1)
    sections.append(write)


def _table1(ctx, points) -> list[dict]:
    """The Table 1 analog: every fitted configuration with size, time and error."""
    v = ctx.inp.character.n_vertices
    n_test = int(ctx.test.sum())
    paper = {(5, 5): (0.011, 4.5), (5, 10): (0.008, 8.1), (5, 15): (0.007, 11.6),
             (10, 5): (0.008, 8.8), (10, 10): (0.006, 16.0), (10, 15): (0.005, 23.2),
             (15, 5): (0.008, 13.1), (15, 10): (0.006, 23.9), (15, 15): (0.005, 34.7)}
    rows = []
    for p in points:
        k, d = p.get("clusters"), p.get("dims")
        pe = paper.get((k, d)) if p["method"] == "clustered+MLS" else None
        rows.append({**p, "bytes_per_vertex": p["bytes"] / v,
                     "compression": (n_test * v * 4) / p["bytes"] if p["bytes"] else None,
                     "paper_error": pe[0] if pe else None, "paper_mb": pe[1] if pe else None})
    ctx.metrics["table1"] = rows
    return rows


def _write_table1(page, rows):
    page.h3("Table 1 analog (Kirk & Arikan 2006)")
    page.p("Kirk & Arikan's Table 1 reports, per clusters x dims, the mean AO error and the model size on "
           "their character; their numbers are shown beside ours for the same (K, D) for orientation only "
           "(another character, motion set and GT). Compression: a float32 table of the test animation's "
           "per-vertex AO over the method's bytes.")
    page.table(["method", "config", "bytes", "bytes/vertex", "compression", "eval ms/frame", "fit s",
                "error vs ref", "error vs dataset GT", "paper error", "paper MB"],
               [[r["method"], r["label"], r["bytes"], r["bytes_per_vertex"], r["compression"],
                 1e3 * r["time_s"], r["fit_seconds"], r["error"], r["error_vs_dataset_gt"],
                 r["paper_error"], r["paper_mb"]] for r in rows], left_cols=2)


# -- 5. stability ------------------------------------------------------------------------------

def _stability(ctx, values, sections):
    inp, s = ctx.inp, ctx.s
    model = inp.model
    template = clone(model)
    test, train = ctx.test, ctx.train
    out = {}
    figs = {}
    skipped = {}  # study -> reason (no training split)

    # held-out class: by motion class ("walk" of "walk:s3"), so that a hold-out by subject
    # (whose test labels never train anyway) still measures a motion never trained on
    if ctx.split:
        classes = np.array([label_class(c) for c in inp.labels])
        ho = stability.held_out_class(template, inp.inputs_for(model), inp.ao, classes, test, groups=inp.sequence)
        out["held_out_class"] = ho
        values["held_out_class"] = ho["max_ratio"]
        names = list(ho["classes"])
        p, figs["held_out"] = ctx.rel("held_out_class.png")
        plots.bars_plot(p, names, {"in-class": [ho["classes"][c]["in_class"] for c in names],
                                   "class held out": [ho["classes"][c]["held_out"] for c in names]},
                        "mean |error|", "Held-out motion class")
    else:
        skipped["held_out_class"] = ctx.skip("stability.held_out_class", "the configuration without each class",
                                             ("held_out_class",))

    # cluster transitions (the model as given on the test frames)
    acc = ctx.accuracy
    k, _ = _shape(model)
    if k is not None and k > 1:
        tp = stability.transition_pops(acc["pred"], inp.ao[test], acc["nearest"], inp.sequence[test],
                                       inp.frame_index[test])
        nearest = copy.copy(model)
        nearest.n_blend = 1
        tpn = stability.transition_pops(nearest.predict(inp.features[test]), inp.ao[test], acc["nearest"],
                                        inp.sequence[test], inp.frame_index[test])
        out["transitions"] = {"pop": tp["pop"], "switches": tp["switches"], "transitions": tp["transitions"],
                              "pop_without_blending": tpn["pop"]}
        values["pop"] = tp["pop"]
        p, figs["transitions"] = ctx.rel("transitions.png")
        plots.transitions_plot(p, tp["dm"], tp["dg"], tp["switch"],
                               f"Frame-to-frame AO change; pop = {fmt(tp['pop'], 3)} "
                               f"(same clusters without blending: {fmt(tpn['pop'], 3)})")
    else:
        out["transitions"] = {"pop": None, "reason": "the model has one cluster: no switches" if k else
                              "the proxy model has no pose clusters: no switches"}

    # noisy GT: training frames re-baked at low spp, tested against the reference frames
    if ctx.split:
        tr_rows = np.flatnonzero(train)
        tr_rows = tr_rows[_spread(len(tr_rows), s.noise_frames)]
        by_spp, t_by_spp = {}, {}
        for spp in s.noise_spps:
            by_spp[int(spp)] = inp.bake(tr_rows, int(spp), "noisy-train")[0]
            t_by_spp[int(spp)] = ctx.bakes.get(int(spp))
            if t_by_spp[int(spp)] is None:
                t_by_spp[int(spp)] = inp.bake(ctx.ref["rows"], int(spp), "test")[0]
        x = inp.inputs_for(model)
        nr = stability.noise_robustness(template, x[tr_rows], by_spp, x[ctx.ref["rows"]],
                                        ctx.ref["ao"], t_by_spp, groups=inp.sequence[tr_rows])
        nr["train_frames"] = int(len(tr_rows))
        out["noisy_gt"] = nr
        values["noise_degradation"] = nr["degradation"]
        p, figs["noise"] = ctx.rel("noisy_gt.png")
        plots.noise_plot(p, nr["spp"], nr["model_error"], nr["gt_noise"],
                         f"Fitted on noisy GT ({len(tr_rows)} frames), tested vs {s.ref_spp} spp")
    else:
        skipped["noisy_gt"] = ctx.skip("stability.noisy_gt", "the configuration on low-spp GT",
                                       ("noise_degradation",))

    # extrapolation: error against distance to the nearest cluster
    fe = acc["err"].mean(axis=1)
    if k is None:
        out["extrapolation"] = {"far_near_ratio": None,
                                "reason": "the proxy model has no pose clusters to be far from"}
    else:
        ex = stability.extrapolation(model, inp.features[test], fe)
        out["extrapolation"] = {k2: ex[k2] for k2 in ("bin_edges", "bin_error", "bin_count", "far_near_ratio",
                                                      "spearman")}
        values["extrapolation"] = ex["far_near_ratio"]
        p, figs["extrapolation"] = ctx.rel("extrapolation.png")
        plots.extrapolation_plot(p, ex["distance"], ex["error"], ex["bin_edges"], ex["bin_error"],
                                 f"Error vs distance to nearest cluster (Spearman {fmt(ex['spearman'], 2)})")

    if ctx.split:
        # clusters x dims (from the speed-accuracy grid, errors vs reference)
        grid = ctx.grid
        best = float(np.nanmin(grid["error"])) if np.isfinite(grid["error"]).any() else math.nan
        refit_err_ref = _mae(ctx.accuracy["refit"].predict(inp.inputs_for(model)[ctx.ref["rows"]]), ctx.ref["ao"])
        out["grid"] = {"clusters": grid["clusters"], "dims": grid["dims"], "error": grid["error"],
                       "best": best, "model_error": refit_err_ref, "failures": grid["failures"]}
        values["grid_best_ratio"] = refit_err_ref / best if math.isfinite(best) else None
        p, figs["grid"] = ctx.rel("grid.png")
        plots.grid_plot(p, grid["clusters"], grid["dims"], grid["error"],
                        f"Clusters x dims: error vs {s.ref_spp}-spp reference",
                        mark=None if k is None else _shape(ctx.accuracy["refit"]))

        # tiny clusters: more clusters than distinct motions
        tc = stability.tiny_clusters(_clustered_template(model), inp.features[train], inp.ao[train],
                                     inp.labels[train], inp.features[ctx.ref["rows"]], ctx.ref["ao"],
                                     s.tiny_multiples, groups=inp.sequence[train])
        out["tiny_clusters"] = tc
        values["tiny_clusters"] = tc["ratio"]
        ok = [r for r in tc["rows"] if r["failure"] is None]
        p, figs["tiny"] = ctx.rel("tiny_clusters.png")
        plots.curve_plot(p, [r["k"] for r in ok], {"error vs reference": [r["error"] for r in ok]},
                         "clusters K", "mean |error|", f"More clusters than the {tc['n_classes']} motion classes",
                         logx=True)
    else:
        skipped["grid"] = ctx.skip("stability.grid", "the clusters x dims grid", ("grid_best_ratio",))
        skipped["tiny_clusters"] = ctx.skip("stability.tiny_clusters", "the configuration with more clusters",
                                            ("tiny_clusters",))
    ctx.metrics["stability"] = out

    def write(page):
        page.h2("Stability", "stability")
        page.h3("Held-out motion class")
        if "held_out_class" in skipped:
            page.p(f"<b>Skipped</b>: {skipped['held_out_class']}.")
        else:
            page.p("Each class in turn is left out of training; its test sequences are scored by that model and by "
                   "the model trained on every class. The ratio shows how far the model extrapolates to unseen motion.")
            page.table(["class", "in-class", "held out", "ratio", "frames"],
                       [[c, v["in_class"], v["held_out"], v["ratio"], v["frames"]] for c, v in ho["classes"].items()])
            page.figure(figs["held_out"], "Error with and without the class in training.")
        page.h3("Cluster transitions")
        if "transitions" in figs:
            t = out["transitions"]
            page.p(f"{t['switches']} nearest-cluster switches over {t['transitions']} consecutive test transitions. "
                   "Pop = (model change / GT change at switches) / (the same ratio elsewhere); 1 means no pop. "
                   f"Measured {fmt(t['pop'], 3)}; the same clusters without blending: {fmt(t['pop_without_blending'], 3)}.")
            page.figure(figs["transitions"], "Mean |AO(t+1) - AO(t)| per transition: model, GT, switches in red.")
        else:
            page.p(out["transitions"]["reason"])
        page.h3("Noisy ground truth")
        if "noisy_gt" in skipped:
            page.p(f"<b>Skipped</b>: {skipped['noisy_gt']}.")
        else:
            page.p(f"The configuration refitted on {nr['train_frames']} training frames re-baked at each spp, scored "
                   f"against the {s.ref_spp}-spp reference; dashed: the error of the spp data itself.")
            page.table(["spp", "model error", "GT noise at spp"],
                       [[sp, e, (nr["gt_noise"] or [None] * len(nr["spp"]))[i]] for i, (sp, e) in enumerate(zip(nr["spp"], nr["model_error"]))])
            page.figure(figs["noise"], "Model error vs training spp.")
        page.h3("Extrapolation")
        if "extrapolation" not in figs:
            page.p(f"Not measured: {out['extrapolation']['reason']}.")
        else:
            page.p(f"Error of the 10 % farthest test poses over the nearest 50 %: "
                   f"{fmt(out['extrapolation']['far_near_ratio'], 3)}.")
            page.figure(figs["extrapolation"], "Per test frame: distance to the nearest cluster (the model's "
                                               "metric) vs error.")
        page.h3("Clusters x dims sensitivity")
        if "grid" in skipped:
            page.p(f"<b>Skipped</b>: {skipped['grid']}.")
        else:
            page.p(f"Best grid error {fmt(best)}; the model's configuration {fmt(refit_err_ref)} (red box).")
            page.figure(figs["grid"], "Mean |error| vs reference for each (clusters, dims).")
        page.h3("Tiny clusters")
        if "tiny_clusters" in skipped:
            page.p(f"<b>Skipped</b>: {skipped['tiny_clusters']}.")
        else:
            page.table(["clusters", "error", "smallest cluster (train frames)", "failure"],
                       [[r["k"], r["error"], r["min_size"], r["failure"] or ""] for r in tc["rows"]])
            page.figure(figs["tiny"], "Error as clusters outnumber the motion classes.")
    sections.append(write)


# -- the page ----------------------------------------------------------------------------------

def _esc(text: str) -> str:
    import html
    return html.escape(text)


def error_regions(vertex_err: np.ndarray, weights: np.ndarray, names, top: float = 0.02, n: int = 3):
    """Where the largest errors sit: the bones that dominate the skin weights of the ``top``
    fraction of vertices by error. Returns [(bone, share of those vertices, their mean error)]."""
    k = max(1, int(round(top * len(vertex_err))))
    idx = np.argsort(vertex_err)[-k:]
    bone = np.asarray(weights)[idx].argmax(axis=1)
    out = []
    for b, c in zip(*np.unique(bone, return_counts=True)):
        out.append((str(names[b]), c / k, float(vertex_err[idx][bone == b].mean())))
    return sorted(out, key=lambda t: -t[1])[:n]


def _findings(ctx) -> list[str]:
    """A few sentences that say where and why the model errs, from the measurements."""
    acc, st, inp = ctx.metrics["accuracy"], ctx.metrics.get("stability", {}), ctx.inp
    vr = acc["vs_reference"]
    floor = (f"the dataset's own {inp.spp}-spp GT is {fmt(vr['dataset_gt'])} from the reference, a floor no "
             "model fitted to it can be expected to beat by much.")
    if vr["refit"] is not None:
        out = [f"Held-out error {fmt(vr['refit'])} per vertex against the {ctx.s.ref_spp}-spp reference (model as "
               f"given {fmt(vr['model'])}); the static baseline {fmt(vr['static'])}; " + floor]
    else:
        out = [f"Error of the model as given {fmt(vr['model'])} per vertex against the {ctx.s.ref_spp}-spp "
               f"reference, on all frames: {NO_SPLIT}, so there is no held-out refit, no static baseline and "
               f"no study that refits ({len(ctx.skipped)} sections skipped); " + floor]
    pc = acc["per_class"]
    worst_c = max(pc, key=pc.get)
    w = ctx.worst["row"]
    if len(pc) > 1:
        out.append(f"Against the dataset GT, the worst motion class is {worst_c} ({fmt(pc[worst_c])}; best "
                   f"{min(pc, key=pc.get)} {fmt(min(pc.values()))}); the worst test frame {w} ({inp.labels[w]}) is "
                   "shown under Image comparisons.")
    else:
        out.append(f"Against the dataset GT, the error on {worst_c} (the only class tested) is {fmt(pc[worst_c])}; "
                   f"the worst test frame {w} is shown under Image comparisons.")
    regions = error_regions(ctx.accuracy["err"].mean(axis=0), inp.character.weights, inp.character.skeleton.names)
    out.append("The largest per-vertex errors (top 2 % of vertices) are skinned mostly to "
               + ", ".join(f"{b} ({100 * sh:.0f} %, mean {fmt(e)})" for b, sh, e in regions)
               + " (bone of the largest skin weight; see the painted body).")
    views = ctx.metrics["views"]["mean"]
    if "gt_vs_reference" in views:
        out.append(f"Image MAE: model vs GT raster (a) {fmt(views['model_vs_gt']['mae'])}; GT per-vertex raster vs "
                   f"Mitsuba per-pixel AO (b) {fmt(views['gt_vs_reference']['mae'])}, the cost of storing AO per "
                   f"vertex at all; end to end (c) {fmt(views['model_vs_reference']['mae'])}.")
    ho = st.get("held_out_class")
    if ho:
        c = ho["worst_class"]
        v = ho["classes"][c]
        sc = acc["static_on_test"]["per_class"].get(c)
        cmp = "" if sc is None else (f", {'worse than' if v['held_out'] > sc else 'still better than'} the "
                                     f"static baseline on those frames ({fmt(sc)})")
        out.append(f"Unseen motion is the weak spot: with {c} left out of training its error (vs the dataset "
                   f"GT) grows {fmt(v['ratio'], 2)}x to {fmt(v['held_out'])}{cmp}.")
    tr = st.get("transitions", {})
    if tr.get("pop") is not None:
        out.append(f"Cluster switches: pop {fmt(tr['pop'], 3)} with blending, {fmt(tr['pop_without_blending'], 3)} "
                   f"without ({tr['switches']} switches in the test sequences).")
    ex = st.get("extrapolation")
    if ex and ex.get("far_near_ratio") is not None:
        out.append(f"Poses far from every cluster err more: the farthest 10 % have {fmt(ex['far_near_ratio'], 2)}x "
                   f"the error of the nearest half (rank correlation {fmt(ex['spearman'], 2)}).")
    return out


def _write_page(ctx, verdict, passed, sections, command):
    page = ctx.page
    d, m, pr = ctx.metrics["data"], ctx.metrics["model"], ctx.metrics["protocol"]
    n_skip = sum("skipped" in v for v in verdict.values())
    page.banner(passed, ("PASS" if passed else "FAIL") + f": {sum(v['passed'] is False for v in verdict.values())} "
                + (f"of {len(verdict) - n_skip} measured thresholds failed, {n_skip} skipped (no training frames)"
                   if n_skip else f"of {len(verdict)} thresholds failed"))
    page.h2("Findings", "findings")
    page.raw("<ul>" + "".join(f"<li>{_esc(x)}</li>" for x in _findings(ctx)) + "</ul>")
    page.h2("Thresholds", "thresholds")
    rows, cls = [], []
    for name, v in verdict.items():
        status = {True: "pass", False: "FAIL", None: "not measured"}[v["passed"]]
        if "skipped" in v:
            status = f"skipped: {v['skipped']}"
        rows.append([name, v["what"], v["value"], ("<= " if v["direction"] == "max" else ">= ") + fmt(v["limit"]), status])
        cls.append({4: "pass" if v["passed"] else ("fail" if v["passed"] is False else "")})
    page.table(["threshold", "measures", "value", "limit", "result"], rows, left_cols=2, classes=cls)
    page.p("Defaults and their justification: <code>aomitsuba/validate/thresholds.py</code>; override with "
           "<code>--thresholds FILE</code>.")
    if ctx.skipped:
        page.p("<b>Skipped sections</b> (not measured; no pass is claimed for their thresholds; the verdict is "
               "that of the measured thresholds):")
        page.table(["section", "reason"], [[k, r] for k, r in ctx.skipped.items()], left_cols=2)
    page.h2("Data and model", "data")
    page.table(["", ""], [
        ["dataset", d["dataset"]], ["character", f"{d['character']} ({d['vertices']:,} vertices, hash {d['character_hash']})"],
        ["frames", f"{d['frames']:,} in {d['sequences']} sequences; test: {d['test_frames']:,} frames in "
                   f"{d['test_sequences']} sequences"],
        ["protocol", f"{pr['kind']}: {pr['description']}. Test {pr['test_frames']:,} frames in "
                     f"{pr['test_sequences']} sequences, train {pr['train_frames']:,} frames in "
                     f"{pr['train_sequences']} sequences"
                     + (f"; {pr['sequences_in_both']} sequences have frames in both" if pr["sequences_in_both"] else "")],
        ["classes", ", ".join(f"{c} {n}" for c, n in d["classes"].items())],
        ["GT", f"{d['gt_spp']} spp per vertex, mean std error on test frames {fmt(d['gt_noise_test'])}"],
        ["reference", f"{ctx.metrics['reference']['spp']} spp on {len(ctx.metrics['reference']['frames'])} test frames, "
                      f"mean std error {fmt(ctx.metrics['reference']['mean_std_error'])}; dataset GT vs reference "
                      f"{fmt(ctx.metrics['reference']['dataset_gt_vs_reference'])}"],
        ["model", f"{m['file']}: {m['estimator']} K={m['clusters']} D={m['dims']}, {m['bytes']:,} bytes"],
        ["parameters", json.dumps(m["params"])]], left_cols=2)
    for write in sections:
        write(page)
    page.h2("Reproduce", "reproduce")
    page.p(f"<code>{command}</code>" if command else "Generated by aomitsuba.validate.run_validation.")
    page.p("Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()) +
           f". Run time {fmt(ctx.timings.get('total', 0.0), 1)} s.")
    page.write(ctx.out / "report.html")
