"""How low the proxy-sphere model's error can go on real motion: held out, seen, and fitted on the test frames.

Protocol (fixed before any score was seen): the data and folds of :mod:`.proxy_holdout`
(train every 4th frame of the CMU library at 128 spp, test every 30th, offset 1, at 4096
spp). Three fits of :class:`~aomitsuba.model.proxy.ProxyAO`, each scored on the same test frames:

- *held out*: leave one subject out (the headline protocol of ``reports/accuracy_cmu``);
- *subject seen*: fitted on every subject's training frames, the test subject's included
  (other frames of the same clips: 1/30 s from a test frame at the nearest);
- *fitted on the test frames*: per subject, fitted on that subject's test frames themselves
  (ridge 1e-6: least squares), scored on them. No per-vertex linear map of these features
  has less squared error on those frames, so (up to the difference between squared and
  absolute error, and the clamp to [0,1]) this is a floor on what any training data or
  regularization can reach with the model's feature map; where it sits near or above a
  target, the target needs other features, not more data.

Scored per set: pooled mean abs error, the hands, the walking clips.
"""

from __future__ import annotations

import numpy as np

from ..character.regions import BODY_REGIONS, body_regions
from ..model.data import load_training_data, skin_inputs_of
from ..model.proxy import ProxyAO
from ..model.spheres import ProxyRig
from ..motion.cmu import label_class, label_subject

HANDS = ("left hand", "right hand")
ORACLE_RIDGE = 1e-6


def run(train_path, test_path, log=print) -> dict:
    """The three fits of the module docstring; returns the JSON-able result."""
    _, atr, _, ltr, seq, mtr = load_training_data(train_path)
    _, ate, ste, lte, seq_te, _ = load_training_data(test_path)
    ktr, ch = skin_inputs_of(train_path, mtr)
    kte, _ = skin_inputs_of(test_path)
    rig = ProxyRig.of(ch)
    regions = body_regions(ch.weights, ch.skeleton.names)
    hands = np.isin(regions, [list(BODY_REGIONS).index(h) for h in HANDS])
    s_tr = np.array([label_subject(c) for c in ltr])
    s_te = np.array([label_subject(c) for c in lte])
    walk = np.array([label_class(c) == "walk" for c in lte])
    pred = {k: np.zeros(ate.shape, np.float32) for k in ("held out", "subject seen", "fitted on the test frames")}
    seen = ProxyAO(rig).fit(ktr, atr, groups=seq)
    pred["subject seen"] = seen.predict(kte)
    for s in sorted(set(s_te)):
        tr, te = s_tr != s, s_te == s
        pred["held out"][te] = ProxyAO(rig).fit(ktr[tr], atr[tr], groups=seq[tr]).predict(kte[te])
        pred["fitted on the test frames"][te] = ProxyAO(rig, ridge=ORACLE_RIDGE).fit(kte[te], ate[te]).predict(kte[te])
        log(f"subject {s}: " + ", ".join(f"{k} {np.abs(p[te] - ate[te]).mean():.4f}" for k, p in pred.items()))
    rows = {}
    for k, p in pred.items():
        e = np.abs(p - ate)
        rows[k] = {"mean_abs_error": float(e.mean()), "hands": float(e[:, hands].mean()),
                   "walk": float(e[walk].mean()),
                   "per_subject": {str(s): float(e[s_te == s].mean()) for s in sorted(set(s_te))}}
    return {"train": str(train_path), "test": str(test_path), "frames": int(len(ate)),
            "gt_noise": float(np.sqrt(2 / np.pi) * np.nanmean(ste)), "rows": rows}


def markdown(r: dict, command: str, targets: dict | None = None) -> str:
    """The report page of :func:`run`'s result (``targets``: name -> value, shown beside)."""
    t = targets or {}
    L = ["# The proxy-sphere model's floor on real motion: held out, seen, fitted on the test frames", "",
         f"Command: `{command}`  ", f"Train `{r['train']}`, test `{r['test']}` ({r['frames']} frames, GT noise "
         f"{r['gt_noise']:.4f}).", "", "## Protocol", "",
         __doc__.split("Protocol", 1)[1].split("Scored per set", 1)[0].strip(": \n"), "",
         "## Mean abs AO error", "", "| fit | all | hands | walking clips | per subject |", "|---|---:|---:|---:|---|"]
    for k, x in r["rows"].items():
        subj = ", ".join(f"s{s} {e:.4f}" for s, e in x["per_subject"].items())
        L.append(f"| {k} | {x['mean_abs_error']:.4f} | {x['hands']:.4f} | {x['walk']:.4f} | {subj} |")
    if t:
        L.append(f"| target (issue 14) | {t.get('error', float('nan')):.3f} | {t.get('hands', float('nan')):.3f} | "
                 f"{t.get('walk', float('nan')):.3f} | |")
    return "\n".join(L) + "\n"
