"""Choosing the proxy model's feature map (its per-vertex regressors) by cross-validation on
training frames only.

Protocol (no test frame is read; the candidate list was built in three rounds of this same
inner CV on 2026-12-15 -- round 1: base, fine, joint, fine+joint, sq; round 2: penetration
sums; round 3: pair features; variants scored in those rounds and left out of the list below,
fine+joint and one- or two-sum penetration variants, are not reported -- and none of them was
scored on test frames):
- Data: ``data/cmu_train128.zarr`` only (the CMU library, every 4th frame, 128 spp).
- Spheres: ``ProxyRig.of`` the dataset's character, each bone's list cut once at ``ProxyAO``'s
  default share (0.9), ranked on 32 evenly spaced frames of the whole training set
  (``spheres.restrict(rig, spheres.sphere_relevance(rig, x[rank]), 0.9)``), shared by every
  candidate.
- Score: leave one CMU subject out over the training frames: fit per vertex by ridge least
  squares on four subjects (constant unpenalized, penalty lambda * frames on the rest, lambda
  1e-5); mean abs error of clamp(prediction, 0, 1) on the fifth subject's frames, pooled over
  the five.
- Candidates (per-vertex designs; K regressors). g: the 7 group sums of the vertex's listed
  spheres' occlusion (``spheres.GROUPS``: torso, head, 2 arms, 2 legs, adjacent), T the sum of
  the 6 part groups. R_j: the 3x3 rotation part of skinning matrix j (the skin inputs [F,12J]:
  rows 0-2 of each 4x4, relative to the root). Penetration sums over the vertex's listed spheres, with
  q = |c_s - p|^2 / r_s^2 (c_s the posed sphere centre, p the vertex skinned by its 4
  influences): h_in = sum over the non-adjacent ones of max(0, 1 - q), h_near = the same with
  max(0, 1 - q/4), h_adj = sum over the adjacent-group ones of max(0, 1 - q).
- base (9): [1, g, T^2] (``ProxyAO``'s design before this report).
- fine (17): [1, the listed spheres summed per body region of their bone (the 14 of
  ``BODY_REGIONS``) and the adjacent group, T'^2] with T' the sum of the 14 regions.
- sq (15): base + the squares of the 6 part groups.
- joint (18): base + the 9 entries of R_p^T R_b - I, b the vertex's dominant bone, p its nearest
  ancestor that has skin (the root itself for the root).
- base+in2 (12): base + h_in, h_near, h_adj.
- joint+in2 (21): joint + the three.
- pair+in2 (21): base + the 9 entries of R_j0^T R_j1 - I for the vertex's two largest skin
  influences j0, j1 (a vertex with one influence: j1 is the empty slot of ``ProxyRig.joints``,
  joint 0, the root) + the three.
- joint2+in2 (30): joint + the pair entries + the three.
- Choice: the lowest pooled inner error; candidates within 1e-4 of it go to the smallest K.
- Reported per candidate: K, the pooled error, the walking clips (label class "walk"), the
  hands (left and right hand regions), per subject, per body part.

Every candidate is a choice of columns of one design (:data:`BLOCKS`), so one pass over the
frames gives each subject's normal equations of all of them (:func:`subject_stats`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from aomitsuba.character.regions import BODY_REGIONS, body_regions
from aomitsuba.errors import AomitsubaError
from aomitsuba.model.data import load_training_data, skin_inputs_of
from aomitsuba.model.proxy import DEFAULT_SHARE, SHARE_FRAMES, normal_equations, ridge_coef
from aomitsuba.model.sphere_kernel import evaluate
from aomitsuba.model.spheres import GROUPS, IGNORED, ProxyRig, bend, design, features, restrict, sphere_relevance
from aomitsuba.motion.cmu import label_class, label_subject

from . import protocol_markdown
from .proxy_holdout import HANDS

INNER_RIDGE = 1e-5
TIE = 1e-4
CHUNK = 64                       # frames per pass (a [64,V,52] f64 design: 360 MB at V = 13,380)
N_REGIONS = len(BODY_REGIONS)
ADJACENT = GROUPS.index("adjacent")
#: the columns of the full design, in order: name -> width
BLOCKS = {"one": 1, "groups": 8, "regions": N_REGIONS + 2, "squares": 6, "joint": 9, "pair": 9, "inside": 3}
_BASE = ("one", "groups")
CANDIDATES = {"base": _BASE, "fine": ("one", "regions"), "sq": _BASE + ("squares",), "joint": _BASE + ("joint",),
              "base+in2": _BASE + ("inside",), "joint+in2": _BASE + ("joint", "inside"),
              "pair+in2": _BASE + ("pair", "inside"), "joint2+in2": _BASE + ("joint", "pair", "inside")}


def columns(blocks) -> np.ndarray:
    """Indices into the full design of the blocks ``blocks`` (in that order; "one" first)."""
    if blocks[0] != "one":
        raise ValueError("a candidate's first block is the constant")
    start = dict(zip(BLOCKS, np.cumsum([0] + list(BLOCKS.values()))))
    return np.concatenate([np.arange(start[b], start[b] + BLOCKS[b]) for b in blocks])


def relative_rotations(a: np.ndarray, first, second) -> np.ndarray:
    """[F,n,9] f64: ``R_first^T R_second - I`` (row-major) per frame of skinning matrices ``a``
    [F,J,3,4] for bone index arrays ``first``, ``second`` [n] (each distinct pair once)."""
    pairs, inv = np.unique(np.stack([first, second], 1), axis=0, return_inverse=True)
    r = np.asarray(a, np.float64)[..., :3]
    rel = np.einsum("fpki,fpkl->fpil", r[:, pairs[:, 0]], r[:, pairs[:, 1]]) - np.eye(3)
    return rel.reshape(len(r), len(pairs), 9)[:, inv.reshape(-1)]


def region_table(rig: ProxyRig, bone_names) -> np.ndarray:
    """[J,S] u8 group table of "fine": a listed sphere's group is its bone's body region
    (0..13), an adjacent one's 14, a sphere not listed 15."""
    j = rig.n_joints
    of_joint = {b: i for i, bones in enumerate(BODY_REGIONS.values()) for b in bones}
    region = np.array([of_joint[bone_names[b]] for b in rig.sphere_bone], np.int32)   # [S]
    tab = np.tile(region[None], (j, 1)).astype(np.uint8)
    tab[rig.sphere_group == ADJACENT] = N_REGIONS
    tab[rig.sphere_group == IGNORED] = N_REGIONS + 1
    return tab


@dataclass(frozen=True, eq=False)
class Features:
    """What the full design of a frame is made of: skinning matrices ``a`` [F,J,3,4], group sums
    ``groups`` [F,V,7] and penetration sums ``inside`` [F,V,3] (the model's own,
    :func:`~aomitsuba.model.spheres.features`), region sums ``regions`` [F,V,15], and per vertex
    its two largest skin influences (``skin_pair`` [2,V], the "pair" rotation); the "joint"
    block is the model's bend (:func:`~aomitsuba.model.spheres.bend`)."""

    rig: ProxyRig
    a: np.ndarray
    groups: np.ndarray
    regions: np.ndarray
    inside: np.ndarray
    skin_pair: np.ndarray

    @classmethod
    def of(cls, rig: ProxyRig, skeleton, a: np.ndarray) -> "Features":
        n = len(GROUPS)
        f = features(rig, a.reshape(len(a), -1))
        g, inside = f[..., :n].copy(), f[..., n:n + 3].copy()
        del f
        fine = replace(rig, sphere_group=region_table(rig, skeleton.names))
        r = evaluate(fine, a, None, N_REGIONS + 1, N_REGIONS + 1)[..., :N_REGIONS + 1]
        return cls(rig, a, g, r, inside, np.stack([rig.joints[:, 0], rig.joints[:, 1]]))

    def design(self, rows) -> np.ndarray:
        """[f,V,52] f64: every block of :data:`BLOCKS` for the frames ``rows``."""
        g = self.groups[rows]
        t6 = g[..., :ADJACENT].sum(-1, keepdims=True)
        base = np.concatenate([np.ones_like(t6), g, t6 * t6], -1)                  # [1, g, T^2]
        fine = self.regions[rows]
        t = fine[..., :N_REGIONS].sum(-1, keepdims=True)
        a = self.a[rows]
        parts = [base, fine, t * t, base[..., 1:7] ** 2, bend(self.rig, a),
                 relative_rotations(a, *self.skin_pair), self.inside[rows]]
        return np.concatenate([x.astype(np.float64) for x in parts], -1)


def skin_design(rig: ProxyRig, inputs: np.ndarray):
    """``design_of`` for :func:`row_stats`: rows -> [f,V,21] f64, the model's regressors
    (:func:`~aomitsuba.model.spheres.design` of its features) of skin inputs ``inputs[rows]``."""
    return lambda rows: design(features(rig, inputs[rows])).astype(np.float64)


def row_stats(rows, design_of, ao: np.ndarray, chunk: int = CHUNK) -> tuple:
    """(X^T X [V,K,K], X^T a [V,K], a^T a [V], frames) of the design ``design_of(r)`` [f,V,K]
    against the AO [F,V] over the frames ``rows``, ``chunk`` frames at a time."""
    xtx = xty = yty = 0.0
    for i in range(0, len(rows), chunk):
        r = rows[i:i + chunk]
        part = normal_equations(design_of(r), ao[r].astype(np.float64))
        xtx, xty, yty = xtx + part[0], xty + part[1], yty + part[2]
    return xtx, xty, yty, len(rows)


def subject_stats(design_of, ao: np.ndarray, subjects: np.ndarray, chunk: int = CHUNK) -> dict:
    """Per subject s: (X^T X [V,K,K], X^T a [V,K], frames) of the design ``design_of(rows)``
    [f,V,K] against the AO [F,V] on s's frames (:func:`row_stats`)."""
    out = {}
    for s in np.unique(subjects):
        xtx, xty, _, n = row_stats(np.flatnonzero(subjects == s), design_of, ao, chunk)
        out[s.item()] = (xtx, xty, n)
    return out


def loso_coefs(stats: dict, candidates: dict, lam: float = INNER_RIDGE) -> dict:
    """{candidate: {subject s: [V,k] coefficients}}: per candidate (its design columns, the
    constant first), the ridge fit on every subject but s (the constant unpenalized, the rest
    ``lam * frames``)."""
    out = {c: {} for c in candidates}
    for s in stats:
        rest = [stats[k] for k in stats if k != s]
        xtx, xty, n = sum(x[0] for x in rest), sum(x[1] for x in rest), sum(x[2] for x in rest)
        for c, cols in candidates.items():
            out[c][s] = ridge_coef(xtx[:, cols[:, None], cols], xty[:, cols], lam, n)
    return out


def loso_errors(design_of, ao: np.ndarray, subjects: np.ndarray, fits: dict, chunk: int = CHUNK) -> dict:
    """{candidate: [F,V] f32 |clamp(prediction, 0, 1) - AO|}, each frame predicted by the fit
    without its subject; ``fits``: {candidate: (columns, :func:`loso_coefs`)}."""
    err = {c: np.zeros(ao.shape, np.float32) for c in fits}
    for s in np.unique(subjects):
        rows = np.flatnonzero(subjects == s)
        for i in range(0, len(rows), chunk):
            r = rows[i:i + chunk]
            d = design_of(r)
            for c, (cols, coef) in fits.items():
                p = np.clip(np.einsum("fvi,vi->fv", d[..., cols], coef[s.item()]), 0, 1)
                err[c][r] = np.abs(p - ao[r])
    return err


def scores(e: np.ndarray, subjects, walk, regions, hands) -> dict:
    """Pooled, walking clips, hands, per subject and per body part mean abs error of ``e`` [F,V]."""
    return {"inner": float(e.mean()), "walk": float(e[walk].mean()), "hands": float(e[:, hands].mean()),
            "per_subject": {str(s): float(e[subjects == s].mean()) for s in np.unique(subjects)},
            "per_part": {n: float(e[:, regions == i].mean()) for i, n in enumerate(BODY_REGIONS)}}


def score_table(rows: dict, bold: str | None = None, error: str = "inner error") -> list[str]:
    """Markdown lines of a two-or-more-fit comparison: per fit (``rows``: name -> :func:`scores`)
    the pooled ``error``, its change against the first fit, the walking clips, the hands, per
    subject; the fit ``bold`` in bold."""
    names = list(rows)
    subs = list(rows[names[0]]["per_subject"])
    base = rows[names[0]]["inner"]
    out = [f"| fit | {error} | vs {names[0]} | walk clips | hands | " + " | ".join(f"s{s}" for s in subs) + " |",
           "|---|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for c, r in rows.items():
        b = "**" if c == bold else ""
        out.append(f"| {b}{c}{b} | {b}{r['inner']:.4f}{b} | {100 * (r['inner'] / base - 1):+.1f} % | {r['walk']:.4f} | "
                   f"{r['hands']:.4f} | " + " | ".join(f"{r['per_subject'].get(s, float('nan')):.4f}" for s in subs) + " |")
    return out


def part_table(rows: dict) -> list[str]:
    """Markdown lines: per body part, each fit's error (``rows``: name -> :func:`scores`)."""
    out = ["| part | " + " | ".join(rows) + " |", "|---|" + "---:|" * len(rows)]
    for part in BODY_REGIONS:
        out.append(f"| {part} | " + " | ".join(f"{r['per_part'][part]:.4f}" for r in rows.values()) + " |")
    return out


def choose(rows: dict, tie: float = TIE) -> str:
    """The candidate with the lowest pooled inner error; those within ``tie`` of it go to the
    smallest K (then the lower error)."""
    best = min(r["inner"] for r in rows.values())
    near = [c for c, r in rows.items() if r["inner"] <= best + tie]
    return min(near, key=lambda c: (rows[c]["K"], rows[c]["inner"]))


@dataclass(frozen=True, eq=False)
class Training:
    """The CMU training set of the inner-CV experiments: AO ``ao`` [F,V], skin inputs ``x``
    [F,12J], the character ``ch``, frame labels, the dataset's metadata, per frame its subject
    and walking-clip mask, per vertex its body region and hand mask, and the rig with each
    bone's list cut once at the default share (ranked on 32 evenly spaced frames)."""

    ao: np.ndarray
    x: np.ndarray
    ch: object
    labels: list
    meta: dict
    subjects: np.ndarray
    walk: np.ndarray
    regions: np.ndarray
    hands: np.ndarray
    rig: ProxyRig


def load_training(train_path, log=print) -> Training:
    """Load ``train_path`` as a :class:`Training` (every frame's label must name a CMU subject)."""
    _, ao, _, labels, _, meta = load_training_data(train_path)
    x, ch = skin_inputs_of(train_path, meta)
    missing = [c for c in labels if label_subject(c) is None]
    if missing:
        raise AomitsubaError(f"{train_path}: {len(missing)} frames have no CMU subject in their label "
                             f"(e.g. {missing[0]!r})")
    regions = body_regions(ch)
    full = ProxyRig.of(ch)
    rank = np.unique(np.linspace(0, len(x) - 1, SHARE_FRAMES).astype(int))
    rig = restrict(full, sphere_relevance(full, x[rank]), DEFAULT_SHARE)
    log(f"{full.summary()} -> {rig.summary()} (share {DEFAULT_SHARE})")
    return Training(ao, x, ch, list(labels), meta, np.array([label_subject(c) for c in labels]),
                    np.array([label_class(c) == "walk" for c in labels]), regions,
                    np.isin(regions, [list(BODY_REGIONS).index(h) for h in HANDS]), rig)


def run(train_path, log=print) -> dict:
    """Every candidate's inner scores and the choice (JSON-able)."""
    t = load_training(train_path, log)
    ao, x, ch, meta, subjects, walk, regions, hands, rig = t.ao, t.x, t.ch, t.meta, t.subjects, t.walk, \
        t.regions, t.hands, t.rig
    feats = Features.of(rig, ch.skeleton, x.reshape(len(x), rig.n_joints, 3, 4))
    log("features computed")
    stats = subject_stats(feats.design, ao, subjects)
    cols = {c: columns(b) for c, b in CANDIDATES.items()}
    coefs = loso_coefs(stats, cols)
    del stats
    fits = {c: (cols[c], coefs[c]) for c in cols}
    errs = loso_errors(feats.design, ao, subjects, fits)
    rows = {}
    for c, e in errs.items():
        rows[c] = {"K": int(len(fits[c][0])), "blocks": list(CANDIDATES[c]),
                   **scores(e, subjects, walk, regions, hands)}
        log(f"{c} (K {rows[c]['K']}): inner {rows[c]['inner']:.5f}, walk {rows[c]['walk']:.5f}, "
            f"hands {rows[c]['hands']:.5f}")
    return {"train": {"path": str(train_path), "frames": int(len(ao)), "spp": meta.get("spp"),
                      "frames_per_subject": {str(s): int((subjects == s).sum()) for s in np.unique(subjects)}},
            "vertices": int(ao.shape[1]), "spheres": int(len(rig.sphere_bone)), "share": DEFAULT_SHARE,
            "listed_per_vertex": float(rig.listed().mean()), "ridge": INNER_RIDGE, "tie": TIE,
            "rows": rows, "chosen": choose(rows)}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows, chosen = res["rows"], res["chosen"]
    subs = list(next(iter(rows.values()))["per_subject"])
    base = rows["base"]["inner"]
    out = ["# Proxy model: choosing the feature map by inner cross-validation (CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp; per subject "
           + ", ".join(f"s{s} {n}" for s, n in res["train"]["frames_per_subject"].items())
           + f"), {res['vertices']} vertices, {res['spheres']} spheres, {res['listed_per_vertex']:.1f} listed per "
           f"vertex (share {res['share']}).", "", "## Protocol", "", protocol_markdown(__doc__), "",
           "## Inner scores (leave one subject out, training frames)", "",
           "| candidate | K | inner error | vs base | walk clips | hands | " + " | ".join(f"s{s}" for s in subs) + " |",
           "|---|---:|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for c, r in rows.items():
        m = "**" if c == chosen else ""
        out.append(f"| {m}{c}{m} | {r['K']} | {m}{r['inner']:.4f}{m} | {100 * (r['inner'] / base - 1):+.1f} % "
                   f"| {r['walk']:.4f} | {r['hands']:.4f} | "
                   + " | ".join(f"{r['per_subject'][s]:.4f}" for s in subs) + " |")
    ch = rows[chosen]
    out += ["", f"**Chosen: {chosen}** (K {ch['K']}, blocks {' + '.join(ch['blocks'])}): inner error "
            f"{ch['inner']:.4f} against base's {base:.4f} ({100 * (ch['inner'] / base - 1):+.1f} %).", "",
            "## Per body part (inner error)", "", "| part | " + " | ".join(rows) + " |", "|---|" + "---:|" * len(rows)]
    for part in BODY_REGIONS:
        out.append(f"| {part} | " + " | ".join(f"{r['per_part'][part]:.4f}" for r in rows.values()) + " |")
    out += ["", "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
