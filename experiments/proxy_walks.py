"""What the proxy model reaches on the walking clips when it is fitted to walks alone (CMU, held
out by subject).

The model's walking error stays near 0.019 however many actors train it
(``reports/proxy_data_cmu``). One reason could be that a fit for every kind of motion spends its
coefficients on the dance and the climb; a model fitted to walks alone spends none there. Where
even that one stays above issue 14's 0.012 for an unseen walker, the walking target is out of
this model family's reach with this library's walks, whatever the training set's mix.

Protocol (fixed before any score was seen; it chooses nothing): the data and folds of
:mod:`.proxy_holdout` (train every 4th frame of the CMU library at 128 spp, test every 30th,
offset 1, at 4096 spp). Scored on the walking clips' test frames (label class "walk") of each
subject that has one, the fit leaving that subject out, pooled. Fits, each ``ProxyAO``'s least-squares
fit (its default until 2026-12-24; ridge 1e-5, the occlusion coefficients held <= 0, mirror frames), at the default sphere share
and with every sphere:

- *all motion, held out*: every training frame of the other subjects (at the default share,
  ``reports/accuracy_cmu``'s fold model before its fit became absolute-error; with every sphere, ``reports/proxy_bound_cmu``'s);
- *walks only, held out*: the other subjects' walking training frames only;
- *walks only, subject seen*: every subject's walking training frames, the test subject's
  included (other frames of the same clips).

Reported per fit: the pooled error on the walking test frames, per subject, and the training
frames (mean over the folds).
"""

from __future__ import annotations

import numpy as np

from aomitsuba.errors import AomitsubaError
from aomitsuba.model.data import load_training_data
from aomitsuba.model.proxy import DEFAULT_SHARE, ProxyAO
from aomitsuba.motion.cmu import label_class

from . import protocol_markdown
from .proxy_holdout import EVERY_SPHERE, LEAST_SQUARES, TARGETS, load_holdout

FITS = ("all motion, held out", "walks only, held out", "walks only, subject seen")
SHARES = {"default share": DEFAULT_SHARE, "every sphere": EVERY_SPHERE}


def run(train_path, test_path, log=print) -> dict:
    """Every fit of the module docstring at both shares (JSON-able)."""
    d = load_holdout(train_path, test_path)
    walk_train = np.array([label_class(c) == "walk" for c in load_training_data(train_path)[3]])
    walkers = sorted(set(d.subjects_test[d.walk]))
    short = [int(s) for s in walkers if (walk_train & (d.subjects_train != s)).sum() < 2]
    if not walkers or short:
        raise AomitsubaError(f"{train_path}: the walks-only fits need walking test frames and, for each walker, "
                             f"walking training frames of another subject (none for {short or 'any subject'})")
    rows = {}
    for share_name, share in SHARES.items():
        err = {f: [] for f in FITS}
        frames = {f: [] for f in FITS}
        def fitted(tr):
            return ProxyAO(d.rig, sphere_share=share, loss=LEAST_SQUARES).fit(d.skin_train[tr], d.ao_train[tr], groups=d.groups[tr])
        seen = fitted(walk_train)            # "subject seen" trains on the same frames in every fold
        for s in walkers:
            te = d.walk & (d.subjects_test == s)
            other = d.subjects_train != s
            for f, tr in zip(FITS, (other, other & walk_train, walk_train)):
                m = seen if tr is walk_train else fitted(tr)
                err[f].append(np.abs(m.predict(d.skin_test[te]) - d.ao_test[te]))
                frames[f].append(int(tr.sum()))
            log(f"{share_name}, subject {s}: " + ", ".join(f"{f} {err[f][-1].mean():.4f}" for f in FITS))
        for f in FITS:
            rows[f"{f} ({share_name})"] = {
                "walk": float(np.concatenate(err[f]).mean()),
                "per_subject": {str(s): float(e.mean()) for s, e in zip(walkers, err[f])},
                "training_frames": float(np.mean(frames[f]))}
    return {"train": str(train_path), "test": str(test_path), "gt_noise": d.gt_noise,
            "walk_test_frames": {str(s): int((d.walk & (d.subjects_test == s)).sum()) for s in walkers},
            "target": TARGETS["walk"], "rows": rows}


def markdown(r: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    subs = list(r["walk_test_frames"])
    out = ["# The proxy model on the walking clips, fitted to walks alone (CMU, held out by subject)", "",
           f"Command: `{command}`  ", f"Train `{r['train']}`, test `{r['test']}` (GT noise {r['gt_noise']:.4f}); "
           "walking test frames per subject: " + ", ".join(f"s{s} {n}" for s, n in r["walk_test_frames"].items()) + ".",
           "", "## Protocol", "", protocol_markdown(__doc__), "", "## Mean abs AO error on the walking test frames", "",
           "| fit | walking clips | training frames | " + " | ".join(f"s{s}" for s in subs) + " |",
           "|---|---:|---:|" + "---:|" * len(subs)]
    for k, x in r["rows"].items():
        out.append(f"| {k} | {x['walk']:.4f} | {x['training_frames']:.0f} | "
                   + " | ".join(f"{x['per_subject'][s]:.4f}" for s in subs) + " |")
    best = min(r["rows"], key=lambda k: r["rows"][k]["walk"] if "held out" in k else np.inf)
    out += [f"| target (issue 14) | {r['target']:.3f} | | " + " | " * (len(subs) - 1) + " |", "",
            f"Lowest held out: {best}, {r['rows'][best]['walk']:.4f} "
            f"({r['rows'][best]['walk'] / r['target']:.2f}x the target).", ""]
    return "\n".join(out)
