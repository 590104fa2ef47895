"""What the real-motion error is made of: measured before a fix is chosen.

On the held-out-subject protocol of :mod:`.subject_holdout` (leave one CMU subject out), the
static, global-linear and regional (5,5) models' per-vertex errors on every held-out test frame
are broken down

- per body part (:data:`aomitsuba.character.regions.BODY_REGIONS`): mean error and share of the total;
- by contact: each vertex's distance, in its posed frame, to the nearest vertex of another body
  part that is not joined to its own by a face (so hand-thigh or forearm-chest counts, the
  shoulder seam does not), in bins;
- by interpenetration: vertices inside the posed skin (a ray-parity inside test, trimesh), per
  clip, and their error against the rest;
- by training data: global linear fitted on a random 25 %, 50 % and all of each fold's
  training frames.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from aomitsuba.bake.dataset import Dataset
from aomitsuba.character import load_character
from aomitsuba.character.inside import inside_skin
from aomitsuba.character.regions import BODY_REGIONS, body_regions
from aomitsuba.model import GlobalLinearAO, make_estimator
from aomitsuba.model.data import load_training_data
from aomitsuba.motion.cmu import label_class, label_subject
from aomitsuba.motion.retarget import skin

DISTANCE_BINS = (0.0, 0.01, 0.03, 0.10, np.inf)   # metres
FRACTIONS = (0.25, 0.5, 1.0)


def region_adjacency(regions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[R,R] bool: regions joined by a face (and each region to itself)."""
    r = len(BODY_REGIONS)
    adj = np.eye(r, dtype=bool)
    rf = regions[faces]
    for a, b in ((0, 1), (1, 2), (0, 2)):
        adj[rf[:, a], rf[:, b]] = True
        adj[rf[:, b], rf[:, a]] = True
    return adj


def contact_distance(vertices: np.ndarray, regions: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """[V] distance of each vertex to the nearest vertex of a region not adjacent to its own."""
    out = np.full(len(vertices), np.inf)
    trees = {r: cKDTree(vertices[regions == r]) for r in np.unique(regions)}
    for r in np.unique(regions):
        mine = regions == r
        for s, tree in trees.items():
            if not adjacency[r, s]:
                d, _ = tree.query(vertices[mine])
                out[mine] = np.minimum(out[mine], d)
    return out


def _posed(ds_path):
    """Posed vertices and normals [F,V,3] of every finished frame of a dataset (each motion
    skinned with its own retargeting, as ``Dataset.motions`` gives them) and its character."""
    ds = Dataset.open(ds_path)
    character = load_character(ds.attrs["character"])
    posed = [skin(character, m) for m in ds.motions()]
    return (np.concatenate([v for v, _ in posed]), np.concatenate([n for _, n in posed]), character)


def run(train_path, test_path, log=print) -> dict:
    """Every breakdown above; returns the JSON-able result."""
    xtr, atr, _, ltr, seq, mtr = load_training_data(train_path)
    xte, ate, _, lte, seq_te, _ = load_training_data(test_path)
    verts, normals, character = _posed(test_path)
    regions = body_regions(character)
    names = list(BODY_REGIONS)
    s_tr = np.array([label_subject(c) for c in ltr])
    s_te = np.array([label_subject(c) for c in lte])
    models = {"static": lambda: make_estimator("static"), "global-linear": lambda: make_estimator("global-linear"),
              "regional(5,5)": lambda: make_estimator("regional", 5, 5, regions=regions)}
    err = {m: np.zeros(ate.shape, np.float32) for m in models}
    curve = {f: np.zeros(len(ate)) for f in FRACTIONS}
    rng = np.random.default_rng(0)
    for s in sorted(set(s_te)):
        tr, te = s_tr != s, s_te == s
        for name, make in models.items():
            m = make().fit(xtr[tr], atr[tr], groups=seq[tr])
            err[name][te] = np.abs(m.predict(xte[te]) - ate[te])
            log(f"subject {s} {name}: {err[name][te].mean():.4f}")
        for f in FRACTIONS:   # a random share of the fold's training frames
            keep = tr & (rng.random(len(tr)) < f) if f < 1 else tr
            m = GlobalLinearAO().fit(xtr[keep], atr[keep], groups=seq[keep])
            curve[f][te] = np.abs(m.predict(xte[te]) - ate[te]).mean(axis=1)
    # geometry of every test frame
    adjacency = region_adjacency(regions, character.faces)
    dist = np.stack([contact_distance(v, regions, adjacency) for v in verts])
    inside = np.stack([inside_skin(v, n, character.faces) for v, n in zip(verts, normals)])
    log(f"geometry: {len(verts)} frames, {inside.sum(1).mean():.0f} vertices inside per frame")

    total = {m: float(e.sum()) for m, e in err.items()}
    parts = {n: {"vertices": int((regions == r).sum()),
                 **{m: {"error": float(e[:, regions == r].mean()),
                        "share": float(e[:, regions == r].sum() / total[m])} for m, e in err.items()}}
             for r, n in enumerate(names)}
    bins = []
    for lo, hi in zip(DISTANCE_BINS[:-1], DISTANCE_BINS[1:]):
        sel = (dist >= lo) & (dist < hi)
        bins.append({"from_m": lo, "to_m": None if np.isinf(hi) else hi,
                     "vertex_frames": float(sel.mean()),
                     **{m: {"error": float(e[sel].mean()) if sel.any() else None,
                            "share": float(e[sel].sum() / total[m])} for m, e in err.items()}})
    clip_of = np.array([f"{label_class(c)}:s{label_subject(c)}#{q}" for c, q in zip(lte, seq_te)])
    per_clip = {}
    for c in dict.fromkeys(clip_of):
        sel = clip_of == c
        per_clip[c] = {"frames": int(sel.sum()), "inside_per_frame": float(inside[sel].sum(1).mean()),
                       "inside_max": int(inside[sel].sum(1).max())}
    pen = {"inside_per_frame": float(inside.sum(1).mean()), "inside_share": float(inside.mean()),
           "per_region_inside_per_frame": {n: float(inside[:, regions == r].sum(1).mean())
                                           for r, n in enumerate(names)},
           **{m: {"error_inside": float(e[inside].mean()), "error_outside": float(e[~inside].mean()),
                  "share_inside": float(e[inside].sum() / total[m])} for m, e in err.items()},
           "per_clip": per_clip}
    return {"train": str(train_path), "test": str(test_path), "frames": int(len(ate)),
            "vertices": int(ate.shape[1]),
            "models": {m: float(e.mean()) for m, e in err.items()}, "parts": parts,
            "contact": bins, "interpenetration": pen,
            "training_data": {str(f): float(curve[f].mean()) for f in FRACTIONS},
            "training_frames_per_fold": {str(s): int((s_tr != s).sum()) for s in sorted(set(s_te))}}
