"""Choosing the proxy spheres by cross-validation on training subjects only (nested).

Protocol (fixed before any score of these candidates was seen): the folds of
:mod:`.subject_holdout` (leave one CMU subject out). Candidates: the rig's
``vertices_per_sphere`` in (150, 300) (95 or 53 spheres on MakeHuman: about what 1000
frames/s on 2 cores needs, ``reports/bench_proxy.md``) x ``radius_scale`` in
(0.9, 1.2). For each outer fold (test subject s), each candidate is scored by leave one
subject out over the other four subjects' *training* frames (fit on three, mean abs error
on the fourth's frames, pooled), with ridge fixed at 1e-5 for speed (plain ridge on the frames
as baked: no sign constraint, no mirror frames); the best candidate is
refitted on all four (as ``ProxyAO`` fitted by default then: least squares) and scored on s's test
frames. Headline: that nested figure, pooled over the folds. Each candidate's own outer
score is reported too, for the sensitivity, and is used for nothing.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.proxy import ProxyAO, normal_equations, ridge_coef
from aomitsuba.model.spheres import N_COEF, ProxyRig, design, features
from aomitsuba.motion.cmu import label_subject

from .proxy_holdout import EVERY_SPHERE, LEAST_SQUARES

CANDIDATES = tuple((v, r) for v in (150, 300) for r in (0.9, 1.2))
INNER_RIDGE = 1e-5
CHUNK = 128


def _subject_stats(g_all, a, subjects):
    """Per subject: (X^T X [V,C,C], X^T a [V,C], frames) from the cached features."""
    out = {}
    for s in np.unique(subjects):
        rows = np.flatnonzero(subjects == s)
        xtx = np.zeros((a.shape[1], N_COEF, N_COEF))
        xty = np.zeros((a.shape[1], N_COEF))
        for i in range(0, len(rows), CHUNK):
            d = design(g_all[rows[i:i + CHUNK]]).astype(np.float64)
            part = normal_equations(d, a[rows[i:i + CHUNK]].astype(np.float64))
            xtx += part[0]
            xty += part[1]
        out[int(s)] = (xtx, xty, len(rows))
    return out


def _mae(coef, g, a) -> float:
    total = 0.0
    for i in range(0, len(a), CHUNK):
        p = np.clip(np.einsum("fvi,vi->fv", design(g[i:i + CHUNK]), coef), 0, 1)
        total += float(np.abs(p.astype(np.float64) - a[i:i + CHUNK]).sum())
    return total / a.size


def run(train_path, test_path, log=print) -> dict:
    """Inner scores, the choice per fold and the nested held-out errors (JSON-able)."""
    _, atr, _, ltr, seq, mtr = load_training_data(train_path)
    _, ate, _, lte, _, _ = load_training_data(test_path)
    xs_tr, ch = skin_inputs_of(train_path, mtr)
    xs_te, _ = skin_inputs_of(test_path)
    s_tr = np.array([label_subject(c) for c in ltr])
    s_te = np.array([label_subject(c) for c in lte])
    subjects = sorted(set(s_te))
    inner = {}       # (candidate, outer) -> inner mean abs error
    spheres = {}
    for cand in CANDIDATES:
        rig = ProxyRig.of(ch, vertices_per_sphere=cand[0], radius_scale=cand[1])
        spheres[str(cand)] = int(len(rig.sphere_bone))
        g = features(rig, xs_tr)                           # [F,V,19] for every train frame
        stats = _subject_stats(g, atr, s_tr)
        for o in subjects:
            err, n = 0.0, 0
            for i in subjects:
                if i == o:
                    continue
                fit = [stats[k] for k in subjects if k not in (o, i)]
                xtx, xty, f = sum(x[0] for x in fit), sum(x[1] for x in fit), sum(x[2] for x in fit)
                coef = ridge_coef(xtx, xty, INNER_RIDGE, f)
                rows = s_tr == i
                err += _mae(coef, g[rows], atr[rows]) * rows.sum()
                n += rows.sum()
            inner[(cand, o)] = err / n
        log(f"candidate {cand} ({spheres[str(cand)]} spheres): inner " +
            ", ".join(f"s{o} {inner[(cand, o)]:.4f}" for o in subjects))
        del g
    chosen = {o: min(CANDIDATES, key=lambda c: inner[(c, o)]) for o in subjects}
    errors = {str(c): np.zeros(len(ate)) for c in CANDIDATES}
    nested = np.zeros(len(ate))
    for cand in CANDIDATES:
        rig = ProxyRig.of(ch, vertices_per_sphere=cand[0], radius_scale=cand[1])
        for o in subjects:
            tr, te = s_tr != o, s_te == o
            m = ProxyAO(rig, sphere_share=EVERY_SPHERE, loss=LEAST_SQUARES).fit(xs_tr[tr], atr[tr], groups=seq[tr])
            errors[str(cand)][te] = np.abs(m.predict(xs_te[te]) - ate[te]).mean(1)
            if chosen[o] == cand:
                nested[te] = errors[str(cand)][te]
        log(f"candidate {cand}: outer {errors[str(cand)].mean():.4f} (reported, not used)")
    return {"candidates": [list(c) for c in CANDIDATES], "spheres": spheres,
            "inner": {f"{c}|s{o}": v for (c, o), v in inner.items()},
            "chosen": {f"s{o}": list(c) for o, c in chosen.items()},
            "nested_mean_abs_error": float(nested.mean()),
            "nested_per_subject": {f"s{o}": float(nested[s_te == o].mean()) for o in subjects},
            "outer_by_candidate": {c: float(e.mean()) for c, e in errors.items()},
            "test_frames": int(len(ate)), "train_frames": int(len(atr))}
