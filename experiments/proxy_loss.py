"""The proxy model's fit: squared against absolute error, by inner cross-validation (CMU training
frames only).

Every score in these reports is a mean *absolute* error, while ``ProxyAO`` fits least squares,
which chases the few frames with large residuals (skin pushed into the body, contact). A fit of
the same per-vertex map that minimizes absolute error instead is a change of the fit alone: the
model, its files and its shader stay as they are.

Protocol (fixed before any score was seen, the held-out step last below excepted; the inner CV reads no test frame):
- Data: ``data/cmu_train128.zarr`` only (the CMU library, every 4th frame, 128 spp), the
  spheres of ``proxy_features`` (each bone's list cut once at the default share, ranked on 32
  evenly spaced training frames); every frame's mirror pose too (``ProxyAO``'s default).
- "squared": ``ProxyAO``'s least-squares solve (ridge 1e-5 times the frames, the constant
  unpenalized, the occlusion and penetration coefficients held <= 0).
- "absolute": iteratively reweighted least squares from the "squared" solution,
  :data:`STEPS` steps; each step re-solves the same constrained ridge problem with per
  (frame, vertex) weights ``1 / max(|r|, DELTA)``, r the residual of the previous step's
  (unclamped) prediction, the penalty 1e-5 times that vertex's weight sum (so that a frame
  weighs alike in both fits when every residual is DELTA). :data:`DELTA` 0.01 is about the
  training AO's per-vertex noise at 128 spp, below which residuals are noise. (Since this
  report, ``ProxyAO(loss="absolute")`` is this fit, tested equal, and since 2026-12-24 the default.)
- Score: leave one CMU subject out over the training frames (the fits on the other four
  subjects' frames and their mirror poses); mean abs error of clamp(prediction, 0, 1) on the
  fifth subject's frames as baked, pooled over the five.
- Choice: the lower pooled inner error; within 1e-4: "squared" (one solve).
- Reported: the pooled error, the walking clips, the hands, per subject, per body part.
- Held out (with ``--test``; added after the inner scores were seen and before any test score
  of either fit; it chooses nothing): both fits on each fold's four subjects' training frames
  and their mirror poses, scored on the fifth subject's test frames (``data/cmu_test4096.zarr``,
  every 30th frame, 4096 spp), pooled. The spheres are the inner CV's: each bone's list ranked
  once on all five subjects' training frames, so the held-out subject's own training poses
  helped choose the lists (``reports/accuracy_cmu`` ranks them per fold); this compares the two
  fits on one rig and is not a headline figure.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.mirror import Mirror
from aomitsuba.model.proxy import (
    ABSOLUTE_DELTA,
    ABSOLUTE_STEPS,
    DEFAULT_RIDGE,
    absolute_weights,
    monotone_coef,
    weighted_normal_equations,
)
from aomitsuba.model.spheres import design, features
from aomitsuba.motion.cmu import label_class, label_subject

from . import protocol_markdown
from .proxy_features import CHUNK, TIE, load_training, part_table, score_table, scores

CANDIDATES = ("squared", "absolute")
STEPS = ABSOLUTE_STEPS
DELTA = ABSOLUTE_DELTA


def _stats(d_all, a_all, rows, coef=None, delta: float = DELTA):
    """Weighted normal equations (X^T W X [V,K,K], X^T W a [V,K], weight sums [V]) over ``rows``
    of the cached designs ``d_all`` [F,V,K] f32 and AO ``a_all`` [F,V]; weights 1 where ``coef``
    is None, else ``1 / max(|d . coef - a|, delta)``."""
    acc = [0.0, 0.0, 0.0]
    for i in range(0, len(rows), CHUNK):
        r = rows[i:i + CHUNK]
        d, a = d_all[r].astype(np.float64), a_all[r].astype(np.float64)
        w = np.ones(a.shape) if coef is None else absolute_weights(d, a, coef, delta)
        acc = [t + u for t, u in zip(acc, weighted_normal_equations(d, a, w))]
    return tuple(acc)


def fits(d_all, a_all, rows, steps: int = STEPS, delta: float = DELTA) -> dict:
    """{candidate: [V,K] coefficients} on ``rows``: "squared", and "absolute" reweighted from it."""
    xtx, xty, wsum = _stats(d_all, a_all, rows)
    out = {"squared": monotone_coef(xtx, xty, (DEFAULT_RIDGE * wsum)[:, None, None], 1.0)}
    coef = out["squared"]
    for _ in range(steps):
        xtx, xty, wsum = _stats(d_all, a_all, rows, coef, delta)
        coef = monotone_coef(xtx, xty, (DEFAULT_RIDGE * wsum)[:, None, None], 1.0)
    out["absolute"] = coef
    return out


def fit(d_all, a_all, rows, loss: str, steps: int = STEPS, delta: float = DELTA) -> np.ndarray:
    """[V,K] coefficients of the candidate ``loss`` ("squared" or "absolute") on ``rows``."""
    if loss not in CANDIDATES:
        raise ValueError(f"unknown loss {loss!r}")
    return fits(d_all, a_all, rows, steps if loss == "absolute" else 0, delta)[loss]


def run(train_path, log=print, test_path=None) -> dict:
    """Both candidates' inner scores and the choice, and with ``test_path`` their held-out
    scores (JSON-able)."""
    t = load_training(train_path, log)
    rig, x, ao, subjects = t.rig, t.x, t.ao, t.subjects
    mirror = Mirror.of(rig)
    f = len(x)
    xs, a_all = np.concatenate([x, mirror.inputs(x)]), np.concatenate([ao, mirror.ao(ao)])
    d_all = np.concatenate([design(features(rig, xs[i:i + CHUNK])) for i in range(0, len(xs), CHUNK)])
    log("designs cached")
    sub2 = np.concatenate([subjects, subjects])
    err = {c: np.zeros(ao.shape, np.float32) for c in CANDIDATES}
    for s in np.unique(subjects):
        train, test = np.flatnonzero(sub2 != s), np.flatnonzero(subjects == s)
        for c, coef in fits(d_all, a_all, train).items():
            for i in range(0, len(test), CHUNK):
                r = test[i:i + CHUNK]
                err[c][r] = np.abs(np.clip(np.einsum("fvi,vi->fv", d_all[r], coef), 0.0, 1.0) - ao[r])
        log(f"subject {s}: " + ", ".join(f"{c} {err[c][test].mean():.5f}" for c in CANDIDATES))
    rows = {c: scores(e, subjects, t.walk, t.regions, t.hands) for c, e in err.items()}
    a, b = (rows[c]["inner"] for c in CANDIDATES)
    out = {"train": {"path": str(train_path), "frames": int(f), "spp": t.meta.get("spp")},
           "vertices": int(ao.shape[1]), "steps": STEPS, "delta": DELTA, "tie": TIE, "rows": rows,
           "chosen": CANDIDATES[1] if b < a - TIE else CANDIDATES[0]}
    if test_path is not None:
        out["held_out"] = _held_out(t, d_all, a_all, sub2, test_path, log)
    return out


def _held_out(t, d_all, a_all, sub2, test_path, log) -> dict:
    """Both fits per fold on the cached training designs, scored on ``test_path``'s frames."""
    _, ao_te, _, labels, _, meta = load_training_data(test_path)
    x_te, _ = skin_inputs_of(test_path, meta)
    s_te = np.array([label_subject(c) for c in labels])
    walk = np.array([label_class(c) == "walk" for c in labels])
    err = {c: np.zeros(ao_te.shape, np.float32) for c in CANDIDATES}
    for s in np.unique(s_te):
        te = np.flatnonzero(s_te == s)
        d = design(features(t.rig, x_te[te]))
        for c, coef in fits(d_all, a_all, np.flatnonzero(sub2 != s)).items():
            err[c][te] = np.abs(np.clip(np.einsum("fvi,vi->fv", d, coef), 0.0, 1.0) - ao_te[te])
        log(f"held out, subject {s}: " + ", ".join(f"{c} {err[c][te].mean():.5f}" for c in CANDIDATES))
    return {"path": str(test_path), "frames": int(len(ao_te)), "spp": meta.get("spp"),
            "rows": {c: scores(e, s_te, walk, t.regions, t.hands) for c, e in err.items()}}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows, chosen = res["rows"], res["chosen"]
    out = ["# Proxy model: fitting squared or absolute error, by inner cross-validation (CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp) and their mirror poses, "
           f"{res['vertices']} vertices; absolute: {res['steps']} reweighting steps, delta {res['delta']}.",
           "", "## Protocol", "", protocol_markdown(__doc__), "",
           "## Inner scores (leave one subject out, training frames)", "", *score_table(rows, chosen),
           "", f"**Chosen: {chosen}.**", ""]
    if "held_out" in res:
        h = res["held_out"]
        out += [f"## Held out (test frames: {h['frames']} of `{h['path']}`, {h['spp']} spp; chooses nothing)", "",
                *score_table(h["rows"], error="held-out error"), ""]
    out += ["## Per body part (inner error)", "", *part_table(rows)]
    out += ["", "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
