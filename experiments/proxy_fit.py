"""Choosing how the proxy model's per-vertex coefficients are fitted, by cross-validation on
training frames only.

Protocol (fixed before any score of it was seen, 2026-12-15; no test frame is read):
- Data: ``data/cmu_train128.zarr`` only (the CMU library, every 4th frame, 128 spp).
- Design: ``ProxyAO``'s 21 regressors (``spheres.design`` of ``spheres.features``), the spheres
  of ``ProxyRig.of`` the dataset's character, each bone's list cut once at the default share
  (0.9) ranked on 32 evenly spaced frames of the whole training set (as in
  ``reports/proxy_features_cmu``), shared by every candidate.
- Score: leave one CMU subject out over the training frames: fit on four subjects, mean abs
  error of clamp(prediction, 0, 1) on the fifth's frames, pooled over the five.
- Candidates (each a way to get the [V,21] coefficients from the four subjects' frames):
- ridge(lam) for lam in 1e-6, 1e-5, 1e-4, 1e-3, 1e-2: per-vertex ridge least squares, the
  constant unpenalized, penalty lam * frames on the other 20 (1e-5 is what
  ``reports/proxy_features_cmu`` scored with).
- auto-clip: lambda per vertex from ``proxy.RIDGE_GRID`` by 5-fold CV over whole clips of the
  four subjects (clip index mod 5), ``ProxyAO(ridge="auto")`` with clips as ``groups`` (what
  ``aomitsuba fit`` does).
- auto-subject: lambda per vertex from ``RIDGE_GRID`` by leaving each of the four subjects out
  in turn (the nested version of the score's own split).
- pool(r): the per-vertex normal equations (X^T X, X^T a) diffused r times over the skin's edge
  graph, S <- S/2 + (mean of S over the 1-ring)/2, before the ridge(1e-5) solve: a vertex's
  coefficients fitted to its own and its neighbours' frames (less variance, some bias), for r
  in 1, 3, 10.
- sign: ridge(1e-5) with the 7 group sums' and the 3 penetration sums' coefficients held
  <= 0 (more occluder can only darken), by projected coordinate descent on the normal
  equations from the unconstrained solution clipped (``proxy.monotone_coef``; up to 200 sweeps).
- sign+pool(3): both.
- Choice: the lowest pooled inner error; candidates within 1e-4 of it go to the first in the
  order above (simplest first).
- Reported per candidate: the pooled error, the walking clips (label class "walk"), the hands
  (left and right hand regions), per subject.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from aomitsuba.model.proxy import DEFAULT_SHARE, fold_lambdas, monotone_coef, ridge_coef
from aomitsuba.model.spheres import N_COEF, design, features

from . import protocol_markdown
from .proxy_features import CHUNK, load_training, row_stats, scores

REFERENCE = 1e-5
#: the candidate ``ProxyAO``'s default fits with (see :data:`ADOPTED_NOTE`)
ADOPTED = "sign"
ADOPTED_NOTE = (
    "**What ProxyAO's default adopted: sign** (ridge 1e-5, `monotone=True`), not the rule's choice. "
    "The default was set from this experiment's first run, whose solver (the coordinate descent without "
    "the final exact solve on its active set) put sign just over 1e-4 under ridge(1e-05), outside the tie, "
    "so the rule picked sign there. The final solver's run (this page) moved sign inside the tie (0.3 % "
    "under, 0.98e-4), and the rule now picks ridge(1e-05). This was noticed after the held-out reports "
    "had been rerun with the monotone default (chosen before any held-out score of it); it was kept, and "
    "is said here, in the proxy model's docstring and in the README. The two fits differ by 0.3 % on "
    "these inner scores; both are 2.2-2.5 % under the per-vertex CV lambdas of the previous default.")
TIE = 1e-4
SEQ_FOLDS = 5
CANDIDATES = ("ridge(1e-06)", "ridge(1e-05)", "ridge(0.0001)", "ridge(0.001)", "ridge(0.01)", "auto-clip",
              "auto-subject", "pool(1)", "pool(3)", "pool(10)", "sign", "sign+pool(3)")


def edge_mean(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """[n,n] sparse: row v averages v's 1-ring neighbours over the triangles ``faces`` [T,3]
    (a vertex in no triangle keeps itself)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(np.concatenate([e, e[:, ::-1]]), 1), axis=0)
    i, j = np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]])
    a = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(1)).ravel()
    lone = np.flatnonzero(deg == 0)
    a = a + sp.coo_matrix((np.ones(len(lone)), (lone, lone)), shape=(n, n)).tocsr()
    return sp.diags(1.0 / np.maximum(deg, 1.0) * (deg > 0) + (deg == 0)) @ a


def diffuse(stat: np.ndarray, mean: sp.csr_matrix, rounds: int) -> np.ndarray:
    """``stat`` [V,...] after ``rounds`` steps of S <- S/2 + (``mean`` S)/2."""
    flat = stat.reshape(len(stat), -1)
    for _ in range(rounds):
        flat = 0.5 * flat + 0.5 * (mean @ flat)
    return flat.reshape(stat.shape)


def fit_candidates(cells: dict, held, mean) -> dict:
    """{candidate: [V,21]} fitted on every (subject, clip fold) cell of ``cells`` whose subject
    is not ``held``."""
    train = {k: v for k, v in cells.items() if k[0] != held}
    xtx, xty, yty, n = (sum(v[i] for v in train.values()) for i in range(4))
    out = {}
    for lam in (1e-6, 1e-5, 1e-4, 1e-3, 1e-2):
        out[f"ridge({lam:g})"] = ridge_coef(xtx, xty, lam, n)
    folds = [tuple(sum(v[i] for k, v in train.items() if k[1] == f) for i in range(4))
             for f in sorted({k[1] for k in train})]
    subs = [tuple(sum(v[i] for k, v in train.items() if k[0] == s) for i in range(4))
            for s in sorted({k[0] for k in train})]
    for name, blocks in (("auto-clip", folds), ("auto-subject", subs)):
        lam = fold_lambdas(*(np.stack([b[i] for b in blocks]) for i in range(4)))
        out[name] = ridge_coef(xtx, xty, lam[:, None, None], n)
    pooled = {}
    for r in (1, 3, 10):
        pooled[r] = (diffuse(xtx, mean, r), diffuse(xty, mean, r))
        out[f"pool({r})"] = ridge_coef(*pooled[r], REFERENCE, n)
    out["sign"] = monotone_coef(xtx, xty, REFERENCE, n)
    out["sign+pool(3)"] = monotone_coef(*pooled[3], REFERENCE, n)
    return {c: out[c] for c in CANDIDATES}


def choose(rows: dict, tie: float = TIE) -> str:
    """The lowest pooled inner error; those within ``tie`` of it go to the first in :data:`CANDIDATES`."""
    best = min(r["inner"] for r in rows.values())
    return next(c for c in CANDIDATES if rows[c]["inner"] <= best + tie)


def run(train_path, log=print) -> dict:
    """Every candidate's inner scores and the choice (JSON-able)."""
    t = load_training(train_path, log)
    ao, x, ch, meta, subjects, walk, regions, hands, rig = t.ao, t.x, t.ch, t.meta, t.subjects, t.walk, \
        t.regions, t.hands, t.rig
    _, clip = np.unique(np.asarray(t.labels), return_inverse=True)
    feats = features(rig, x)

    def design_of(r):
        return design(feats[r]).astype(np.float64)

    cells = {}
    for s in np.unique(subjects):
        for f in range(SEQ_FOLDS):
            rows = np.flatnonzero((subjects == s) & (clip % SEQ_FOLDS == f))
            if len(rows):
                cells[(s.item(), f)] = row_stats(rows, design_of, ao)
    log("normal equations per (subject, clip fold) done")
    mean = edge_mean(np.asarray(ch.faces), ao.shape[1])
    err = {c: np.zeros(ao.shape, np.float32) for c in CANDIDATES}
    for s in np.unique(subjects):
        coef = fit_candidates(cells, s.item(), mean)
        rows = np.flatnonzero(subjects == s)
        for i in range(0, len(rows), CHUNK):
            r = rows[i:i + CHUNK]
            d = design_of(r)
            for c in CANDIDATES:
                err[c][r] = np.abs(np.clip(np.einsum("fvi,vi->fv", d, coef[c]), 0, 1) - ao[r])
        log(f"subject {s} scored")
    rows = {c: scores(e, subjects, walk, regions, hands) for c, e in err.items()}
    for c, r in rows.items():
        log(f"{c}: inner {r['inner']:.5f}, walk {r['walk']:.5f}, hands {r['hands']:.5f}")
    return {"train": {"path": str(train_path), "frames": int(len(ao)), "spp": meta.get("spp"),
                      "frames_per_subject": {str(s): int((subjects == s).sum()) for s in np.unique(subjects)}},
            "vertices": int(ao.shape[1]), "spheres": int(len(rig.sphere_bone)), "share": DEFAULT_SHARE,
            "coefficients": N_COEF, "tie": TIE, "rows": rows, "chosen": choose(rows), "adopted": ADOPTED}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows, chosen = res["rows"], res["chosen"]
    subs = list(next(iter(rows.values()))["per_subject"])
    ref = rows[f"ridge({REFERENCE:g})"]["inner"]
    out = ["# Proxy model: choosing the coefficient fit by inner cross-validation (CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp; per subject "
           + ", ".join(f"s{s} {n}" for s, n in res["train"]["frames_per_subject"].items())
           + f"), {res['vertices']} vertices, {res['spheres']} spheres (share {res['share']}), "
           f"{res['coefficients']} coefficients per vertex.", "", "## Protocol", "", protocol_markdown(__doc__), "",
           "## Inner scores (leave one subject out, training frames)", "",
           "| fit | inner error | vs ridge(1e-05) | walk clips | hands | " + " | ".join(f"s{s}" for s in subs) + " |",
           "|---|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for c, r in rows.items():
        m = "**" if c == chosen else ""
        out.append(f"| {m}{c}{m} | {m}{r['inner']:.4f}{m} | {100 * (r['inner'] / ref - 1):+.1f} % "
                   f"| {r['walk']:.4f} | {r['hands']:.4f} | "
                   + " | ".join(f"{r['per_subject'][s]:.4f}" for s in subs) + " |")
    ch = rows[chosen]
    out += ["", f"**Chosen: {chosen}**: inner error {ch['inner']:.4f} against ridge(1e-05)'s {ref:.4f} "
            f"({100 * (ch['inner'] / ref - 1):+.1f} %).", "", ADOPTED_NOTE, "",
            "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
