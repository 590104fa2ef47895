"""How low the proxy-sphere model's error can go on real motion: held out, seen, and fitted on the test frames.

Protocol (fixed before any score was seen): the data and folds of :mod:`.proxy_holdout`
(train every 4th frame of the CMU library at 128 spp, test every 30th, offset 1, at 4096
spp). Three fits of :class:`~aomitsuba.model.proxy.ProxyAO`, least squares
(``loss="squared"``, its default until 2026-12-24: ``reports/proxy_bound_cmu``) or, with
``--loss absolute``, the absolute-error fit of today's default (``reports/proxy_bound_cmu_absolute``;
protocol written before its run), each scored on the same test frames:

- *held out*: leave one subject out (the headline protocol of ``reports/accuracy_cmu``);
- *subject seen*: fitted on every subject's training frames, the test subject's included
  (other frames of the same clips: 1/30 s from a test frame at the nearest);
- *fitted on the test frames*: per subject, fitted on that subject's test frames themselves
  (ridge 1e-6, no sign constraint, no mirror frames, the same loss), scored on them. No per-vertex linear map of these features
  has less error of that loss on those frames, so (up to the clamp to [0,1], for least squares
  the difference between squared and absolute error, for the absolute fit its few reweighting steps) this is a floor on what any training data or
  regularization can reach with the model's feature map; where it sits near or above a
  target, the target needs other features, not more data.

Scored per set: pooled mean abs error, the hands, the walking clips.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.proxy import ProxyAO
from aomitsuba.model.spheres import N_COEF

from . import protocol_markdown
from .proxy_holdout import EVERY_SPHERE, LEAST_SQUARES, load_holdout, scores

FITS = ("held out", "subject seen", "fitted on the test frames")
ORACLE_RIDGE = 1e-6


def run(train_path, test_path, loss=LEAST_SQUARES, log=print) -> dict:
    """The three fits of the module docstring with ``loss`` (ProxyAO's); returns the JSON-able result."""
    d = load_holdout(train_path, test_path)
    pred = {k: np.zeros(d.ao_test.shape, np.float32) for k in FITS}
    pred["subject seen"] = ProxyAO(d.rig, sphere_share=EVERY_SPHERE, loss=loss).fit(d.skin_train, d.ao_train, groups=d.groups).predict(d.skin_test)
    for s in sorted(set(d.subjects_test)):
        tr, te = d.subjects_train != s, d.subjects_test == s
        held = ProxyAO(d.rig, sphere_share=EVERY_SPHERE, loss=loss).fit(d.skin_train[tr], d.ao_train[tr], groups=d.groups[tr])
        pred["held out"][te] = held.predict(d.skin_test[te])
        own = ProxyAO(d.rig, ridge=ORACLE_RIDGE, sphere_share=EVERY_SPHERE, monotone=False,
                      mirror=False, loss=loss).fit(d.skin_test[te], d.ao_test[te])
        pred["fitted on the test frames"][te] = own.predict(d.skin_test[te])
        log(f"subject {s}: " + ", ".join(f"{k} {np.abs(p[te] - d.ao_test[te]).mean():.4f}" for k, p in pred.items()))
    return {"train": str(train_path), "test": str(test_path), "loss": loss, "frames": int(len(d.ao_test)),
            "frames_per_subject": {str(s): int((d.subjects_test == s).sum()) for s in sorted(set(d.subjects_test))},
            "gt_noise": d.gt_noise, "n_coef": N_COEF, "rows": {k: scores(np.abs(p - d.ao_test), d) for k, p in pred.items()}}


def markdown(r: dict, command: str, targets: dict | None = None) -> str:
    """The report page of :func:`run`'s result (``targets``: name -> value, shown beside)."""
    t = targets or {}
    L = ["# The proxy-sphere model's floor on real motion: held out, seen, fitted on the test frames", "",
         f"Command: `{command}`  ", f"Train `{r['train']}`, test `{r['test']}` ({r['frames']} frames, GT noise "
         f"{r['gt_noise']:.4f}); every fit's loss: {r.get('loss', LEAST_SQUARES)}.", "", "## Protocol", "",
         protocol_markdown(__doc__, "Scored per set"), "",
         "## Mean abs AO error", "",
         "Test frames per subject: " + ", ".join(f"s{s} {n}" for s, n in r.get("frames_per_subject", {}).items())
         + f" (the fit on a subject's own test frames has {r.get('n_coef', 9)} coefficients per vertex: on a few frames it "
         "fits them nearly exactly, a loose floor there).", "", "| fit | all | hands | walking clips | per subject |", "|---|---:|---:|---:|---|"]
    for k, x in r["rows"].items():
        subj = ", ".join(f"s{s} {e:.4f}" for s, e in x["per_subject"].items())
        L.append(f"| {k} | {x['mean_abs_error']:.4f} | {x['hands']:.4f} | {x['walk']:.4f} | {subj} |")
    if t:
        L.append(f"| target (issue 14) | {t.get('error', float('nan')):.3f} | {t.get('hands', float('nan')):.3f} | "
                 f"{t.get('walk', float('nan')):.3f} | |")
    return "\n".join(L) + "\n"
