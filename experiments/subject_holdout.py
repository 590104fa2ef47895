"""Table 1 on real motion, held out by subject: the protocol and its measurements.

Protocol (fixed before any score was seen, see ``scripts/bake_cmu_data.sh``):

- Data: the shipped CMU library (:mod:`aomitsuba.motion.cmu`, subjects 1, 3, 5, 6, 7). Train
  set: every 4th frame at 30 fps (7.5 fps) at 128 spp. Test set: every 30th frame, offset 1
  (1 fps; never a training frame) at >= 4096 spp.
- Leave one subject out: for each subject s, every model is fitted on the train frames of the
  other four subjects (ridge lambdas cross-validated over whole clips, ``groups`` = sequence;
  the proxy model: its default fixed lambda, ``reports/proxy_fit_cmu``)
  and scored on s's test frames. A subject's clips are mostly one class (1 climbs, 5 dances,
  6 dribbles, 3 and 7 walk), so most folds also test a kind of motion never trained on.
- Headline: mean abs AO error over every held-out test frame and vertex, pooled over the
  five folds (each test frame scored once, by the models that never saw its subject). Also
  reported: per subject (fold), per motion class, and the mean over subjects.
- A second, unseen source: models fitted on all five subjects' train frames, scored on the
  DeepMimic clips (15 clips, 4096 spp), when that dataset is given.
"""

from __future__ import annotations

import platform
import sys
import time

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.model import NearestClusterAO, make_estimator
from aomitsuba.model.data import load_training_data
from aomitsuba.model.evaluate import predict
from aomitsuba.model.io import model_bytes
from aomitsuba.model.regions import dataset_regions
from aomitsuba.motion.cmu import label_class, label_subject
from aomitsuba.paper import TABLE1 as PAPER
from aomitsuba.paper import TABLE1_GRID as GRID


def methods(regions, grid=GRID, regional_grid=((5, 5),)):
    """[(name, clusters, dims, estimator)] of one fold: the paper's grid (MLS), the regional
    model at ``regional_grid`` (needs ``regions`` [V]), baselines. Each fitted clustered model
    is also scored without blending ("nearest-cluster", :meth:`NearestClusterAO.of`)."""
    out = [("static", None, None, make_estimator("static")),
           ("global-linear", None, None, make_estimator("global-linear"))]
    for k in grid:
        for d in grid:
            out.append(("clustered", k, d, make_estimator("clustered", k, d)))
    if regions is not None:
        out += [("regional", k, d, make_estimator("regional", k, d, regions=regions)) for k, d in regional_grid]
    return out


def _frame_errors(model, x, ao) -> np.ndarray:
    return np.abs(predict(model, x).astype(np.float64) - ao).mean(axis=1)


def _check(train_meta, test_meta, train_shape, test_shape, test_path, min_spp):
    planned = test_meta.get("n_frames")
    if isinstance(planned, int) and test_meta.get("frames", planned) < planned:
        raise AomitsubaError(f"{test_path}: unfinished bake ({test_meta['frames']} of {planned} "
                             "frames); rerun its bake")
    if train_shape != test_shape:
        raise AomitsubaError(f"{test_path}: {test_shape[0]} vertices / {test_shape[1]} features, "
                             f"the train set has {train_shape[0]} / {train_shape[1]}")
    if train_meta.get("character_hash") != test_meta.get("character_hash"):
        raise AomitsubaError(f"{test_path}: another character than the train set's")
    if not (isinstance(test_meta.get("spp"), (int, float)) and test_meta["spp"] >= min_spp):
        raise AomitsubaError(f"{test_path}: test set spp is {test_meta.get('spp')}, the protocol "
                             f"needs >= {min_spp}")


def run(train_path, test_path, mocap_path=None, grid=GRID, min_test_spp: int = 4096,
        log=lambda s: print(s, file=sys.stderr)) -> dict:
    """Every method on every fold (and on the mocap source); returns the JSON-able result."""
    xtr, atr, _, ltr, seq, mtr = load_training_data(train_path)
    xte, ate, ste, lte, _, mte = load_training_data(test_path)
    _check(mtr, mte, atr.shape[1:] + xtr.shape[1:], ate.shape[1:] + xte.shape[1:], test_path, min_test_spp)
    str_, ste_ = np.array([label_subject(s) for s in ltr]), np.array([label_subject(s) for s in lte])
    if None in set(str_) or None in set(ste_):
        raise AomitsubaError(f"{train_path}/{test_path}: labels must name subjects (class:sN)")
    subjects = sorted(int(s) for s in set(ste_))
    regions = dataset_regions(mtr, train_path, atr.shape[1])
    names = [(n, k, d) for n, k, d, _ in methods(regions, grid)]
    names += [("nearest-cluster", k, d) for n, k, d in names if n == "clustered"]
    errors = {key: np.full(len(ate), np.nan) for key in names}  # [test frames] per method
    info = {key: {"bytes": None, "fit_seconds": []} for key in names}
    for s in subjects:
        tr, te = str_ != s, ste_ == s
        log(f"subject {s}: train {tr.sum()} frames ({', '.join(sorted(set(ltr[tr])))}), test {te.sum()}")
        for name, k, d, est in methods(regions, grid):
            t0 = time.perf_counter()
            est.fit(xtr[tr], atr[tr], groups=seq[tr])
            info[(name, k, d)]["fit_seconds"].append(time.perf_counter() - t0)
            info[(name, k, d)]["bytes"] = model_bytes(est)
            errors[(name, k, d)][te] = _frame_errors(est, xte[te], ate[te])
            log(f"  {name}({k},{d}): {errors[(name, k, d)][te].mean():.4f}")
            if name == "clustered":
                near = NearestClusterAO.of(est)
                info[("nearest-cluster", k, d)]["fit_seconds"].append(0.0)  # the same fit
                info[("nearest-cluster", k, d)]["bytes"] = model_bytes(near)
                errors[("nearest-cluster", k, d)][te] = _frame_errors(near, xte[te], ate[te])
    classes = sorted({label_class(c) for c in lte})
    cls = np.array([label_class(c) for c in lte])
    rows = []
    for key in names:
        e = errors[key]
        rows.append({"method": key[0], "clusters": key[1], "dims": key[2],
                     "mean_abs_error": float(e.mean()),
                     "per_subject": {str(s): float(e[ste_ == s].mean()) for s in subjects},
                     "mean_over_subjects": float(np.mean([e[ste_ == s].mean() for s in subjects])),
                     "per_class": {c: float(e[cls == c].mean()) for c in classes},
                     "bytes": int(info[key]["bytes"]), "bytes_per_vertex": info[key]["bytes"] / atr.shape[1],
                     "fit_seconds": float(np.mean(info[key]["fit_seconds"])),
                     "paper": PAPER.get((key[1], key[2])) if key[0] == "clustered" else None})
    res = {"train": {"path": str(train_path), "frames": int(len(atr)), "spp": mtr.get("spp"),
                     "classes": {str(c): int(n) for c, n in zip(*np.unique(ltr, return_counts=True))}},
           "test": {"path": str(test_path), "frames": int(len(ate)), "spp": mte.get("spp"),
                    "gt_noise": float(np.sqrt(2 / np.pi) * np.nanmean(ste)),
                    "classes": {str(c): int(n) for c, n in zip(*np.unique(lte, return_counts=True))}},
           "vertices": int(atr.shape[1]), "features": int(xtr.shape[1]), "subjects": subjects,
           "rows": rows, "machine": platform.platform(), "mocap": None}
    if mocap_path is not None:
        res["mocap"] = _score_mocap(xtr, atr, seq, mtr, mocap_path, regions, grid, min_test_spp, log)
    return res


def _score_mocap(xtr, atr, seq, mtr, mocap_path, regions, grid, min_spp, log) -> dict:
    """Models fitted on every train frame, scored on a second source (DeepMimic)."""
    xm, am, sm, lm, _, mm = load_training_data(mocap_path)
    _check(mtr, mm, atr.shape[1:] + xtr.shape[1:], am.shape[1:] + xm.shape[1:], mocap_path, min_spp)
    out = {"path": str(mocap_path), "frames": int(len(am)), "spp": mm.get("spp"),
           "gt_noise": float(np.sqrt(2 / np.pi) * np.nanmean(sm)), "rows": []}
    for name, k, d, est in methods(regions, grid):
        est.fit(xtr, atr, groups=seq)
        for label, model in ((name, est),) + ((("nearest-cluster", NearestClusterAO.of(est)),)
                                              if name == "clustered" else ()):
            e = _frame_errors(model, xm, am)
            out["rows"].append({"method": label, "clusters": k, "dims": d,
                                "mean_abs_error": float(e.mean()),
                                "per_clip": {c: float(e[lm == c].mean()) for c in dict.fromkeys(lm)}})
            log(f"  mocap {label}({k},{d}): {e.mean():.4f}")
    return out
