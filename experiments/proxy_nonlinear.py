"""Is it the linear map or the features? The proxy model against a nonlinear regressor of the
same features, held out by subject on real motion.

Protocol (fixed before any score was seen; it chooses nothing): the data and folds of
:mod:`.proxy_holdout` (train every 4th frame of the CMU library at 128 spp, test every 30th,
offset 1, at 4096 spp, leave one subject out, pooled). Per fold, ``ProxyAO`` as fitted by
default then (least squares, the default until 2026-12-24) on the frames as baked (its sphere lists cut on the fold's training frames; since the
default also fits mirror frames, ``reports/proxy_mirror_cmu``, this report pins ``mirror=False``
so both regressors see the same frames: its figures are the as-baked fit's); then, on a random sample of
:data:`SAMPLE` vertices (seed 0, uniform over the skin), per vertex a gradient-boosted tree
ensemble (``sklearn`` ``HistGradientBoostingRegressor``, :data:`GBR` -- near its defaults,
set once on an inner probe of training frames and not tuned) fitted to the same 19 features
(``spheres.features`` of the fold's cut rig) on the same training frames, clamped to [0,1].
Both are scored on the sample's vertices of the held-out subject's test frames: pooled, the
hands, the walking clips, the upper arms, per subject; also each one's error on its own
training frames (all five subjects' training frames, fitted on them).

Reading: a tree ensemble can follow any function of the features the data supports (it
pays in variance); where it does no better held out than the linear map, the error is not
the linear map's, and no per-vertex regression of these features reaches far below it.
"""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor

from aomitsuba.character.regions import BODY_REGIONS
from aomitsuba.model.proxy import ProxyAO
from aomitsuba.model.spheres import FEATURES, features

from . import protocol_markdown
from .proxy_holdout import LEAST_SQUARES, load_holdout

SAMPLE = 400
GBR = {"max_iter": 150, "learning_rate": 0.1, "max_leaf_nodes": 15, "min_samples_leaf": 20}
UPPER_ARMS = ("left upper arm", "right upper arm")
FITS = ("proxy (linear)", "trees, same features")


def _trees(f_train, a_train, f_test) -> np.ndarray:
    """[f_test, v] per-vertex tree-ensemble predictions, clamped, from features [F,v,19]."""
    out = np.zeros(f_test.shape[:2], np.float32)
    for j in range(f_train.shape[1]):
        m = HistGradientBoostingRegressor(random_state=0, **GBR).fit(f_train[:, j], a_train[:, j])
        out[:, j] = np.clip(m.predict(f_test[:, j]), 0.0, 1.0)
    return out


def run(train_path, test_path, log=print) -> dict:
    """The measurements of the module docstring (JSON-able)."""
    d = load_holdout(train_path, test_path)
    vs = np.sort(np.random.default_rng(0).choice(len(d.rig.vertices), min(SAMPLE, len(d.rig.vertices)), replace=False))
    truth = d.ao_test[:, vs]
    pred = {k: np.zeros(truth.shape, np.float32) for k in FITS}
    for s in sorted(set(d.subjects_test)):
        tr, te = d.subjects_train != s, d.subjects_test == s
        m = ProxyAO(d.rig, mirror=False, loss=LEAST_SQUARES).fit(d.skin_train[tr], d.ao_train[tr], groups=d.groups[tr])
        pred[FITS[0]][te] = m.predict(d.skin_test[te])[:, vs]
        f_tr = features(m.rig_, d.skin_train[tr])[:, vs]
        pred[FITS[1]][te] = _trees(f_tr, d.ao_train[tr][:, vs], features(m.rig_, d.skin_test[te])[:, vs])
        log(f"subject {s}: " + ", ".join(f"{k} {np.abs(p[te] - truth[te]).mean():.4f}" for k, p in pred.items()))
    m = ProxyAO(d.rig, mirror=False, loss=LEAST_SQUARES).fit(d.skin_train, d.ao_train, groups=d.groups)
    f_all = features(m.rig_, d.skin_train)[:, vs]
    seen = {FITS[0]: np.abs(m.predict(d.skin_train)[:, vs] - d.ao_train[:, vs]).mean(),
            FITS[1]: np.abs(_trees(f_all, d.ao_train[:, vs], f_all) - d.ao_train[:, vs]).mean()}
    reg = d.regions[vs]
    hands, arms = d.hands[vs], np.isin(reg, [list(BODY_REGIONS).index(h) for h in UPPER_ARMS])
    rows = {}
    for k, p in pred.items():
        e = np.abs(p - truth)
        rows[k] = {"held_out": float(e.mean()), "hands": float(e[:, hands].mean()), "walk": float(e[d.walk].mean()),
                   "upper_arms": float(e[:, arms].mean()), "training_frames": float(seen[k]),
                   "per_subject": {str(s): float(e[d.subjects_test == s].mean()) for s in sorted(set(d.subjects_test))}}
    return {"train": str(train_path), "test": str(test_path), "frames": int(len(truth)), "sample": int(len(vs)),
            "features": list(FEATURES), "gbr": GBR, "gt_noise": d.gt_noise,
            "sample_vertices": {"hands": int(hands.sum()), "upper_arms": int(arms.sum())}, "rows": rows}


def markdown(r: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    subs = list(next(iter(r["rows"].values()))["per_subject"])
    lin, tree = (r["rows"][k] for k in FITS)
    out = ["# The proxy model's linear map against trees on the same features (CMU, held out by subject)", "",
           f"Command: `{command}`  ", f"Train `{r['train']}`, test `{r['test']}` ({r['frames']} frames, GT noise "
           f"{r['gt_noise']:.4f}); a sample of {r['sample']} vertices ({r['sample_vertices']['hands']} on the hands, "
           f"{r['sample_vertices']['upper_arms']} on the upper arms).", "", "## Protocol", "",
           protocol_markdown(__doc__, "Reading:"), "", "## Mean abs AO error on the sample", "",
           "| fit | held out | hands | walking clips | upper arms | on its training frames | "
           + " | ".join(f"s{s}" for s in subs) + " |", "|---|---:|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for k, x in r["rows"].items():
        out.append(f"| {k} | {x['held_out']:.4f} | {x['hands']:.4f} | {x['walk']:.4f} | {x['upper_arms']:.4f} | "
                   f"{x['training_frames']:.4f} | " + " | ".join(f"{x['per_subject'][s]:.4f}" for s in subs) + " |")
    out += ["", f"Held out, the trees are {100 * (tree['held_out'] / lin['held_out'] - 1):+.1f} % against the linear map "
            f"(hands {100 * (tree['hands'] / lin['hands'] - 1):+.1f} %, walking {100 * (tree['walk'] / lin['walk'] - 1):+.1f} %, "
            f"upper arms {100 * (tree['upper_arms'] / lin['upper_arms'] - 1):+.1f} %); on their own training frames "
            f"{tree['training_frames']:.4f} against {lin['training_frames']:.4f}.", "",
            "Reading: " + __doc__.split("Reading: ", 1)[1].strip().replace("\n", " "), ""]
    return "\n".join(out)
