"""Train/hold-out errors of the model stage's estimators on one baked dataset.

``scripts/model_holdout.py DS [--json OUT.json] [--select] [--ablate]`` runs :func:`run`.

The hold-out split is ``aomitsuba.validate.stability.holdout_split(labels, sequence, 0.25)``
(per class, its last quarter of sequences). Every estimator is fitted on the training
sequences with ``groups`` = sequence ids (ridge lambdas by CV over sequences) and scored by
mean abs error on the training and the held-out frames, against the dataset's own AO (so an
error near the dataset's GT noise is limited by the GT). ``--select`` also runs
``select_model`` on the training part (clusters x dims in {5,10}^2, 3 class-stratified
sequence folds) and lists its CV error beside the hold-out error of the same grid point.
``--ablate`` adds (5,5) fits with the old choices: ridge by GCV, and no coordinate clamp.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from aomitsuba.model import make_estimator
from aomitsuba.model.data import load_training_data
from aomitsuba.model.evaluate import mean_abs_error
from aomitsuba.model.select import select_model
from aomitsuba.validate.stability import holdout_split

GRID = ((5, 5), (10, 5), (5, 10), (10, 10), (15, 15))


def _err(model, x, a) -> float:
    return mean_abs_error(model.predict(x), a)


def run(path, select: bool = False, ablate: bool = False) -> dict:
    """Fit and score every estimator on dataset ``path`` (see the module docstring); returns the
    JSON-able result."""
    x, a, std, labels, seq, meta = load_training_data(path)
    te = holdout_split(labels, seq, 0.25)
    tr = ~te
    models = [("static", make_estimator("static")), ("global-linear", make_estimator("global-linear"))]
    models += [(f"clustered({k},{d})", make_estimator("clustered", k, d)) for k, d in GRID]
    models += [("nearest-cluster(5,5)", make_estimator("nearest-cluster", 5, 5))]
    if ablate:
        models += [("clustered(5,5) ridge=gcv", make_estimator("clustered", 5, 5, ridge="gcv")),
                   ("clustered(5,5) no clamp", make_estimator("clustered", 5, 5, y_margin=None)),
                   ("global-linear ridge=gcv", make_estimator("global-linear", ridge="gcv")),
                   ("global-linear no clamp", make_estimator("global-linear", y_margin=None))]
    res = {"dataset": str(path), "frames": int(len(a)), "vertices": int(a.shape[1]),
           "train_frames": int(tr.sum()), "test_frames": int(te.sum()),
           "train_sequences": int(len(np.unique(seq[tr]))), "spp": meta.get("spp"),
           "gt_noise": float(np.nanmean(std)) if np.isfinite(std).any() else None, "models": []}
    for name, m in models:
        t0 = time.perf_counter()
        m.fit(x[tr], a[tr], groups=seq[tr])
        row = {"model": name, "train": _err(m, x[tr], a[tr]), "test": _err(m, x[te], a[te]),
               "fit_seconds": time.perf_counter() - t0,
               "ridge": [float(r) for r in m.ridge_]}
        res["models"].append(row)
        print(f"{name:28s} train {row['train']:.4f} test {row['test']:.4f} "
              f"fit {row['fit_seconds']:.1f} s", file=sys.stderr, flush=True)
    if select:
        hold = {r["model"]: r["test"] for r in res["models"]}
        sel = select_model(x[tr], a[tr], seq[tr], max_error=1e-12, clusters=(5, 10), dims=(5, 10),
                           labels=labels[tr])
        res["select"] = [{"clusters": r["clusters"], "dims": r["dims"], "cv": r["cv_mean_abs_error"],
                          "holdout": hold.get(f"clustered({r['clusters']},{r['dims']})")}
                         for r in sel.table]
        for r in res["select"]:
            print(f"select ({r['clusters']},{r['dims']}): CV {r['cv']:.4f} hold-out {r['holdout']:.4f}",
                  file=sys.stderr)
    return res
