"""Real mocap held out: models trained on the synthetic library, scored on DeepMimic clips.

``scripts/mocap_holdout.py --train DS --test DS_MOCAP [--out reports/mocap_holdout]`` runs
:func:`run` (and :func:`figure`) and writes :func:`markdown` and the result.

DS is the synthetic training library (``synth:4130:0``); DS_MOCAP a dataset of the same
character baked from ``aomitsuba motion mocap`` (the 15 DeepMimic clips at 15 fps), none of
whose frames any model sees in training. Every model (the RegionalAO rows need a dataset that
names its character) is fitted on DS with ``groups`` =
sequence ids and scored by mean abs AO error over all DS_MOCAP frames and vertices, and per
clip. The headline is all clips together, decided before any score was seen; clips far
outside the library's repertoire (crawl, roll, cartwheel, backflip, get-ups) are in it.
"Nearest pose" is each mocap frame's distance to its nearest training frame in the centred
pose-feature space (median per clip): how far the clip lies from what the models learned.
Writes OUT.md and OUT.json; with ``--figure`` (a zarr DS_MOCAP) also OUT.png: one frame of
each of ``FIGURE_CLIPS`` drawn with ground-truth and predicted AO as a vertex attribute.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from aomitsuba.bake.dataset import Dataset
from aomitsuba.camera import Camera
from aomitsuba.character import load_character
from aomitsuba.character.regions import BODY_REGIONS
from aomitsuba.errors import AomitsubaError
from aomitsuba.model import make_estimator
from aomitsuba.model.data import load_training_data
from aomitsuba.model.evaluate import predict
from aomitsuba.model.io import model_bytes
from aomitsuba.model.regions import dataset_regions
from aomitsuba.motion.retarget import skin
from aomitsuba.validate.inputs import motion_at
from aomitsuba.validate.metrics import save_figure
from aomitsuba.validate.raster import Rasterizer

from .poses import nearest_pose_distance

# name -> estimator given the body regions of the character ([V], or None: model skipped)
MODELS = (("static", lambda r: make_estimator("static")),
          ("global-linear", lambda r: make_estimator("global-linear")),
          ("clustered(5,5)", lambda r: make_estimator("clustered", 5, 5)),
          ("clustered(5,5) RRR", lambda r: make_estimator("clustered", 5, 5, reduction="rrr")),
          ("nearest-cluster(5,5)", lambda r: make_estimator("nearest-cluster", 5, 5)),
          ("clustered(10,10)", lambda r: make_estimator("clustered", 10, 10)),
          ("clustered(15,15)", lambda r: make_estimator("clustered", 15, 15)),
          ("regional(5,5)", lambda r: None if r is None else make_estimator("regional", 5, 5, regions=r)),
          ("regional(15,10)", lambda r: None if r is None else make_estimator("regional", 15, 10, regions=r)))


FIGURE_CLIPS = ("walk", "kick", "dance_a", "crawl")
#: breakdown rows (not the headline): the library's own kinds of motion, and the hands, whose
#: fingers DeepMimic leaves straight (it has no finger data)
LOCOMOTION = ("walk", "run", "jump")
HANDS = ("left hand", "right hand")
FIGURE_MODELS = ("regional(5,5)", "clustered(5,5)", "global-linear", "static")


def run(train_path, test_path) -> tuple[dict, dict]:
    """Fit and score every model; returns (the JSON-able result, {name: (model, [F,V] prediction)})."""
    xtr, atr, _, ltr, seq, mtr = load_training_data(train_path)
    xte, ate, ste, lte, _, mte = load_training_data(test_path)
    if (atr.shape[1], xtr.shape[1]) != (ate.shape[1], xte.shape[1]):
        raise AomitsubaError(f"{test_path}: {ate.shape[1]} vertices / {xte.shape[1]} features, "
                             f"but {train_path} has {atr.shape[1]} / {xtr.shape[1]}")
    if mtr.get("character_hash") != mte.get("character_hash"):
        raise AomitsubaError(f"{test_path}: another character than {train_path}")
    clips = list(dict.fromkeys(lte))  # first-seen order
    near = nearest_pose_distance(xtr - xtr.mean(0), xte - xtr.mean(0))
    res = {"train": str(train_path), "test": str(test_path), "train_frames": int(len(atr)),
           "train_classes": {str(c): int(n) for c, n in zip(*np.unique(ltr, return_counts=True))},
           "train_spp": mtr.get("spp"), "test_frames": int(len(ate)), "test_spp": mte.get("spp"),
           "vertices": int(ate.shape[1]), "gt_noise": float(np.nanmean(ste)),
           "clips": {c: {"frames": int((lte == c).sum()),
                         "nearest_pose_median": float(np.median(near[lte == c]))} for c in clips},
           "models": []}
    fitted = {}
    regions = dataset_regions(mtr, train_path, atr.shape[1])
    hands = None if regions is None else np.isin(regions, [list(BODY_REGIONS).index(h) for h in HANDS])
    loco = np.isin(lte, LOCOMOTION)
    for name, make in MODELS:
        model = make(regions)
        if model is None:
            continue
        t0 = time.perf_counter()
        model.fit(xtr, atr, groups=seq)
        secs = time.perf_counter() - t0
        pred = predict(model, xte)
        fitted[name] = (model, pred)
        err = np.abs(pred.astype(np.float64) - ate)
        row = {"model": name, "mean_abs_error": float(err.mean()),
               "p99_abs_error": float(np.percentile(err, 99)), "bytes": model_bytes(model),
               "fit_seconds": secs,
               "per_clip": {c: float(err[lte == c].mean()) for c in clips}}
        if hands is not None and hands.any():
            row["hands"] = float(err[:, hands].mean())
            row["no_hands"] = float(err[:, ~hands].mean())
            row["locomotion_no_hands"] = float(err[loco][:, ~hands].mean()) if loco.any() else None
        res["models"].append(row)
        print(f"{name:22s} {row['mean_abs_error']:.4f}  ({secs:.0f} s)", flush=True)
    return res, fitted


def figure(test_path, fitted: dict, out_png, clips=FIGURE_CLIPS) -> None:
    """One middle frame per clip of ``clips``: GT AO, then each FIGURE_MODELS prediction and its
    |error|, rasterized (float32 moderngl) from a camera in front of the frame's bounding box."""
    import matplotlib  # deferred: slow, and its backend is chosen here
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = Dataset.open(test_path)
    character, motions, labels, gt = load_character(ds.attrs["character"]), ds.motions(), ds.labels, ds.ao
    shown_models = [n for n in FIGURE_MODELS if n in fitted]
    cols = ["ground truth"] + [c for n in shown_models for c in (n, f"|error| {n}")]
    fig, axes = plt.subplots(len(clips), len(cols), figsize=(1.6 * len(cols), 2.4 * len(clips)), squeeze=False)
    with Rasterizer(200, 300) as r:
        for i, clip in enumerate(clips):
            rows = np.flatnonzero(labels == clip)
            row = int(rows[len(rows) // 2])
            motion, k = motion_at(motions, row)
            verts = skin(character, motion, frames=[k])[0][0]
            lo, hi = verts.min(0), verts.max(0)
            c, size = (lo + hi) / 2, float(np.max(hi - lo))
            cam = Camera("front", tuple(c + np.array([0.35, -1.0, 0.25]) * 1.7 * size), tuple(c),
                         fov_deg=30.0, width=200, height=300)
            shown = [(gt[row], "gray")]
            for n in shown_models:
                pred = fitted[n][1][row]
                shown += [(pred, "gray"), (np.abs(pred.astype(np.float64) - gt[row]), "magma")]
            for j, (values, cmap) in enumerate(shown):
                img = r.render(verts, character.faces, cam, values=np.asarray(values, np.float32)).value
                ax = axes[i, j]
                ax.imshow(np.ma.masked_invalid(img), cmap=cmap, vmin=0.0,
                          vmax=1.0 if cmap == "gray" else 0.1, interpolation="nearest")
                ax.set_facecolor((0.8, 0.8, 0.85))
                ax.set_xticks([]), ax.set_yticks([])
                if i == 0:
                    ax.set_title(cols[j], fontsize=7)
            axes[i, 0].set_ylabel(f"{clip} (frame {row})", fontsize=8)
    fig.suptitle("Real mocap, trained on the synthetic library: AO (0..1) and |error| (0..0.1)", fontsize=9)
    save_figure(fig, out_png)


def _wins(m: dict, by: dict) -> int:
    """Clips where model row ``m`` has a lower error than both static and global linear."""
    base = [by[b]["per_clip"] for b in ("static", "global-linear")]
    return sum(e < min(b[c] for b in base) for c, e in m["per_clip"].items())


def markdown(res: dict) -> str:
    """The report's text (OUT.md) of :func:`run`'s result (with ``out``, ``note``, ``figure``
    where the script set them)."""
    by = {m["model"]: m for m in res["models"]}
    gl = by["global-linear"]["mean_abs_error"]
    lines = ["# Real mocap held out (DeepMimic clips)", "",
             f"Train: `{res['train']}`, {res['train_frames']} synthetic frames at "
             f"{res['train_spp']} spp ("
             + ", ".join(f"{c} {n}" for c, n in res.get("train_classes", {}).items()) + "). Test: `{res['test']}`, {res['test_frames']} frames of "
             f"{len(res['clips'])} mocap clips at {res['test_spp']} spp; test GT noise (mean standard "
             f"error) {res['gt_noise']:.4f}. {res['vertices']} vertices. No test frame is seen "
             "in training; every model's hyper-parameters are fixed in advance (ridge by "
             "sequence CV on the training set).", ""] + ([res["note"], ""] if res.get("note") else []) + [
             "Clips on which a model beats both baselines (global linear and static): "
             + ", ".join(f"{m['model']} {_wins(m, by)}/{len(res['clips'])}" for m in res["models"]
                         if m["model"] not in ("static", "global-linear")) + ".", "",
             "| model | mean abs error | vs global linear | p99 | bytes/vertex | fit s |",
             "|---|---:|---:|---:|---:|---:|"]
    for m in res["models"]:
        lines.append(f"| {m['model']} | {m['mean_abs_error']:.4f} | {m['mean_abs_error'] / gl:.2f}x "
                     f"| {m['p99_abs_error']:.3f} | {m['bytes'] / res['vertices']:.0f} "
                     f"| {m['fit_seconds']:.1f} |")
    names = [m["model"] for m in res["models"]]
    if "hands" in res["models"][0]:
        lines += ["", f"Breakdown (not the headline): the hands' vertices (DeepMimic has no finger data, "
                  f"so its fingers stay straight), the rest of the body, and the rest on the "
                  f"library's own kinds of motion ({', '.join(LOCOMOTION)}):", "",
                  "| model | hands | without hands | " + "/".join(LOCOMOTION) + ", without hands |",
                  "|---|---:|---:|---:|"]
        for m in res["models"]:
            loco = m["locomotion_no_hands"]
            lines.append(f"| {m['model']} | {m['hands']:.4f} | {m['no_hands']:.4f} | "
                         f"{'-' if loco is None else format(loco, '.4f')} |")
    if res.get("figure"):
        lines += ["", f"![AO on one frame per clip, ground truth against the models]({res['figure']})"]
    lines += ["", "Per clip (mean abs error; nearest pose: median distance of the clip's frames to "
              "the nearest training frame in pose-feature space):", "",
              "| clip | frames | nearest pose | " + " | ".join(names) + " |",
              "|---|---:|---:|" + "---:|" * len(names)]
    for c, info in res["clips"].items():
        errs = " | ".join(f"{by[n]['per_clip'][c]:.4f}" for n in names)
        lines.append(f"| {c} | {info['frames']} | {info['nearest_pose_median']:.3f} | {errs} |")
    lines += ["", f"Regenerate: `python scripts/mocap_holdout.py --train {res['train']} --test "
              f"{res['test']} --out {res.get('out', 'OUT')} --figure` ({platform.platform()})", ""]
    return "\n".join(lines)
