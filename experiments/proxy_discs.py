"""Surface discs as occluders beside the proxy spheres: is there information the spheres miss?
Inner cross-validation on CMU training frames only.

Protocol (fixed before any score was seen; no test frame is read):
- Data: ``data/cmu_train128.zarr`` only (the CMU library, every 4th frame, 128 spp), the
  spheres of ``proxy_features`` (each bone's list cut once at the default share, ranked on 32
  evenly spaced training frames) and their 19 features as ``ProxyAO`` computes them.
- Discs (:func:`disc_rig`): the rest skin of each bone (vertices by dominant weight) split by
  k-means on (position, :data:`NORMAL_SCALE` x normal) into patches of about
  :data:`VERTICES_PER_DISC` vertices; a patch is one disc rigid to its bone: centre the
  area-weighted mean of its vertices, area vector ``sum a_i n_i`` (a_i a third of the vertex's
  triangles' area), so its area is the patch's area projected on its mean plane and its normal
  the unit area vector.
- Disc occlusion of a vertex (position p, unit normal n, both skinned) by a disc (posed centre
  c, normal m, area A; ``d = c - p``): ``A cos_r cos_e / (pi |d|^2 + A)`` with ``cos_r =
  max(0, n . d/|d|)`` and ``cos_e = max(0, -m . d/|d|)`` (the point-to-disc form factor, exact on
  the disc's axis; only the disc's outer face occludes). Summed per vertex in the spheres' 7
  groups (a disc's group is that of the spheres of its bone: the vertex's own bone left out,
  the bones joined to it in "adjacent"), every disc of every other bone (no list cut).
- Candidates (per-vertex designs; K regressors): "spheres" (21): ``ProxyAO``'s design
  (:func:`~aomitsuba.model.spheres.design`); "discs" (21): the same with the 7 sphere group
  sums and their part total replaced by the disc ones; "spheres+discs" (28): "spheres" and the 7
  disc group sums.
- Score: leave one CMU subject out over the training frames: ``ProxyAO``'s least-squares solve (ridge
  1e-5, the constant unpenalized; every occlusion and penetration sum's coefficient held <= 0)
  on four subjects' frames as baked (no mirror frames, for speed: every candidate alike); mean
  abs error of clamp(prediction, 0, 1) on the fifth subject's frames, pooled over the five.
- Choice: the lowest pooled inner error; within 1e-4 of it, the smallest K ("spheres" first).
- Reported: per candidate K, the pooled error, the walking clips, the hands, per subject, per
  body part; the discs' count and mean area; the occluders a vertex evaluates (its listed
  spheres, every sphere it sees, the discs it sees): the cost side of the choice.

What it decides: whether the model's next version should carry discs (a kernel, shader and
file change); nothing in ``ProxyAO`` changes with this report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.cluster import KMeans

from aomitsuba.character.skinning import vertex_normals
from aomitsuba.model.proxy import DEFAULT_RIDGE, monotone_coef
from aomitsuba.model.spheres import GROUPS, IGNORED, N_COEF, ProxyRig, design, features, posed_skin

from . import protocol_markdown
from .proxy_features import CHUNK, TIE, load_training, part_table, row_stats, scores

VERTICES_PER_DISC = 60
NORMAL_SCALE = 0.05              # metres per unit of normal difference in the patch clustering
N_GROUPS = len(GROUPS)
ADJACENT = GROUPS.index("adjacent")
N_SPHERE = len(GROUPS) + 3 + 9   # the sphere features: group sums, penetration sums, bend
#: columns of the full design [spheres' 21 | disc group sums 7 | disc part total squared]
_DISC = np.arange(N_COEF, N_COEF + N_GROUPS)
_DISC_T2 = N_COEF + N_GROUPS
CANDIDATES = {
    "spheres": np.arange(N_COEF),
    "discs": np.r_[0, _DISC, _DISC_T2, 2 + N_GROUPS:N_COEF],
    "spheres+discs": np.r_[np.arange(N_COEF), _DISC],
}
#: per candidate, its columns held <= 0 (occlusion and penetration sums)
_SIGNED_FULL = set(range(1, 1 + N_GROUPS)) | set(range(2 + N_GROUPS, 5 + N_GROUPS)) | set(_DISC.tolist())


@dataclass(frozen=True, eq=False)
class DiscRig:
    """Discs rigid to bones: bone [D] i32, centre [D,3], area vector [D,3] (rest pose, f64),
    group [J,D] u8 (as :attr:`ProxyRig.sphere_group`: the group of disc d for a vertex whose
    dominant bone is j, :data:`IGNORED` for its own bone's)."""

    bone: np.ndarray
    centre: np.ndarray
    area_vector: np.ndarray
    group: np.ndarray

    @property
    def area(self) -> np.ndarray:
        return np.linalg.norm(self.area_vector, axis=1)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[V] a third of the area of each vertex's triangles (``faces`` [T,3])."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    tri = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(f.ravel(), np.repeat(tri / 3.0, 3), len(v))


def disc_rig(character, full: ProxyRig, vertices_per_disc: int = VERTICES_PER_DISC,
             normal_scale: float = NORMAL_SCALE, random_state: int = 0) -> DiscRig:
    """The discs of ``character``'s rest skin (see the protocol); groups from ``full`` (the
    uncut :class:`ProxyRig` of the same character: every bone with skin has a sphere)."""
    v = np.asarray(character.vertices, np.float64)
    n = vertex_normals(v[None].astype(np.float32), character.faces)[0].astype(np.float64)
    a = vertex_areas(v, character.faces)
    dom = np.asarray(character.weights).argmax(1)
    bone, centre, vec, group = [], [], [], []
    for b in np.unique(dom):
        idx = np.flatnonzero(dom == b)
        k = max(1, int(round(len(idx) / vertices_per_disc)))
        lab = KMeans(k, n_init=4, random_state=random_state).fit(
            np.c_[v[idx], normal_scale * n[idx]]).labels_ if k > 1 else np.zeros(len(idx), int)
        column = full.sphere_group[:, np.flatnonzero(full.sphere_bone == b)[0]]
        for c in range(k):
            i = idx[lab == c]
            bone.append(b)
            centre.append((a[i, None] * v[i]).sum(0) / a[i].sum())
            vec.append((a[i, None] * n[i]).sum(0))
            group.append(column)
    return DiscRig(np.array(bone, np.int32), np.array(centre), np.array(vec), np.stack(group, 1).astype(np.uint8))


def disc_sums(discs: DiscRig, rig: ProxyRig, a: np.ndarray) -> np.ndarray:
    """[F,V,7] f32: per vertex the disc occlusion summed in the 7 groups, for skinning matrices
    ``a`` [F,J,3,4] (Dr.Jit LLVM; the vertex skinned by ``rig``'s 4 influences)."""
    import drjit as dr
    from drjit.llvm import Array3f, Float, UInt32
    f_n, v_n, d_n = len(a), len(rig.vertices), len(discs.bone)
    out = np.zeros((f_n, v_n, N_GROUPS), np.float32)
    # a disc's own body part: its column's entry for the viewers that see it as a part
    part = [int(col[col < ADJACENT].max()) if (col < ADJACENT).any() else ADJACENT for col in discs.group.T]
    code = np.where(discs.group == IGNORED, 2, np.where(discs.group == ADJACENT, 1, 0)).astype(np.uint32)
    table = UInt32(code.ravel())
    area = discs.area.tolist()
    unit = discs.area_vector / np.maximum(discs.area, 1e-30)[:, None]
    bones = UInt32(rig.vertex_bone.astype(np.uint32))
    step = max(1, (1 << 20) // v_n)
    for f0 in range(0, f_n, step):
        blk = np.asarray(a[f0:f0 + step], np.float64)
        nf = len(blk)
        p, n, _ = posed_skin(rig, blk)
        rb = blk[:, discs.bone]
        c = np.einsum("fdrc,dc->fdr", rb[..., :3], discs.centre) + rb[..., 3]
        m = np.einsum("fdrc,dc->fdr", rb[..., :3], unit)
        lane = dr.arange(UInt32, nf * v_n)
        fr = lane // v_n
        vb = dr.gather(UInt32, bones, lane - fr * v_n)
        pp = Array3f(*[Float(p[..., e].ravel().astype(np.float32)) for e in range(3)])
        nn = Array3f(*[Float(n[..., e].ravel().astype(np.float32)) for e in range(3)])
        cbuf, mbuf = Float(c.astype(np.float32).ravel()), Float(m.astype(np.float32).ravel())
        acc = [Float(0.0) for _ in range(N_GROUPS)]
        for i in range(d_n):
            ci = Array3f(*[dr.gather(Float, cbuf, (fr * d_n + i) * 3 + e) for e in range(3)])
            mi = Array3f(*[dr.gather(Float, mbuf, (fr * d_n + i) * 3 + e) for e in range(3)])
            d = ci - pp
            dd = dr.maximum(dr.squared_norm(d), 1e-12)
            inv = dr.rsqrt(dd)
            o = area[i] * dr.maximum(dr.dot(nn, d) * inv, 0.0) * dr.maximum(-dr.dot(mi, d) * inv, 0.0) \
                * dr.rcp(np.pi * dd + area[i])
            k = dr.gather(UInt32, table, vb * d_n + i)
            acc[part[i]] += dr.select(k == 0, o, 0.0)
            acc[ADJACENT] += dr.select(k == 1, o, 0.0)
        dr.eval(acc)
        out[f0:f0 + nf] = np.stack([np.broadcast_to(np.asarray(x), (nf * v_n,)) for x in acc], -1).reshape(nf, v_n, -1)
    return out


def full_design(sphere_feats: np.ndarray, disc_feats: np.ndarray) -> np.ndarray:
    """[f,V,29] f64: the spheres' 21 regressors, the 7 disc group sums, the disc part total squared."""
    t = disc_feats[..., :ADJACENT].sum(-1, keepdims=True)
    return np.concatenate([design(sphere_feats), disc_feats, t * t], -1).astype(np.float64)


def run(train_path, log=print) -> dict:
    """Every candidate's inner scores and the choice (JSON-able)."""
    t = load_training(train_path, log)
    full = ProxyRig.of(t.ch)
    discs = disc_rig(t.ch, full)
    log(f"{len(discs.bone)} discs, mean area {discs.area.mean() * 1e4:.1f} cm^2")
    a = t.x.reshape(len(t.x), t.rig.n_joints, 3, 4)
    sph = np.zeros(t.ao.shape + (N_SPHERE,), np.float32)
    dsc = np.zeros(t.ao.shape + (N_GROUPS,), np.float32)
    for i in range(0, len(a), CHUNK):
        sph[i:i + CHUNK] = features(t.rig, t.x[i:i + CHUNK])
        dsc[i:i + CHUNK] = disc_sums(discs, t.rig, a[i:i + CHUNK])
    log("features computed")

    def design_of(rows):
        return full_design(sph[rows], dsc[rows])
    stats = {s: row_stats(np.flatnonzero(t.subjects == s), design_of, t.ao) for s in np.unique(t.subjects)}
    err = {c: np.zeros(t.ao.shape, np.float32) for c in CANDIDATES}
    for s in stats:
        rest = [stats[k] for k in stats if k != s]
        xtx, xty, n = sum(r[0] for r in rest), sum(r[1] for r in rest), float(sum(r[3] for r in rest))
        coef = {}
        for c, cols in CANDIDATES.items():
            signed = np.array([i for i, col in enumerate(cols) if col in _SIGNED_FULL])
            coef[c] = monotone_coef(xtx[:, cols[:, None], cols], xty[:, cols],
                                    np.full((len(xty), 1, 1), DEFAULT_RIDGE), n, signed=signed)
        rows = np.flatnonzero(t.subjects == s)
        for i in range(0, len(rows), CHUNK):
            r = rows[i:i + CHUNK]
            d = design_of(r)
            for c, cols in CANDIDATES.items():
                err[c][r] = np.abs(np.clip(np.einsum("fvi,vi->fv", d[..., cols], coef[c]), 0.0, 1.0) - t.ao[r])
        log(f"subject {s}: " + ", ".join(f"{c} {err[c][rows].mean():.5f}" for c in CANDIDATES))
    res_rows = {c: {"K": int(len(CANDIDATES[c])), **scores(e, t.subjects, t.walk, t.regions, t.hands)}
                for c, e in err.items()}
    best = min(r["inner"] for r in res_rows.values())
    chosen = min((c for c, r in res_rows.items() if r["inner"] <= best + TIE), key=lambda c: res_rows[c]["K"])
    return {"train": {"path": str(train_path), "frames": int(len(t.ao)), "spp": t.meta.get("spp")},
            "vertices": int(t.ao.shape[1]), "spheres": int(len(t.rig.sphere_bone)),
            "per_vertex": {"spheres listed": float(t.rig.listed().mean()), "every sphere": float(full.listed().mean()),
                           "discs": float((discs.group[t.rig.vertex_bone] != IGNORED).sum(1).mean())},
            "discs": {"count": int(len(discs.bone)), "mean_area_cm2": float(discs.area.mean() * 1e4),
                      "vertices_per_disc": VERTICES_PER_DISC, "normal_scale": NORMAL_SCALE},
            "tie": TIE, "rows": res_rows, "chosen": chosen}


def markdown(res: dict, command: str) -> str:
    """The report page of :func:`run`'s result."""
    rows, chosen = res["rows"], res["chosen"]
    subs = list(rows["spheres"]["per_subject"])
    base = rows["spheres"]["inner"]
    d = res["discs"]
    out = ["# Proxy model: surface discs as occluders beside the spheres, by inner cross-validation "
           "(CMU training frames only)", "",
           f"Train {res['train']['frames']} frames ({res['train']['spp']} spp), {res['vertices']} vertices, "
           f"{res['spheres']} spheres; {d['count']} discs (about {d['vertices_per_disc']} vertices each, "
           f"mean area {d['mean_area_cm2']:.1f} cm^2). Occluders evaluated per vertex: "
           + ", ".join(f"{k} {v:.0f}" for k, v in res["per_vertex"].items()) + ".", "", "## Protocol", "", protocol_markdown(__doc__), "",
           "## Inner scores (leave one subject out, training frames)", "",
           "| candidate | K | inner error | vs spheres | walk clips | hands | " + " | ".join(f"s{s}" for s in subs) + " |",
           "|---|---:|---:|---:|---:|---:|" + "---:|" * len(subs)]
    for c, r in rows.items():
        b = "**" if c == chosen else ""
        out.append(f"| {b}{c}{b} | {r['K']} | {b}{r['inner']:.4f}{b} | {100 * (r['inner'] / base - 1):+.1f} % | "
                   f"{r['walk']:.4f} | {r['hands']:.4f} | " + " | ".join(f"{r['per_subject'][s]:.4f}" for s in subs) + " |")
    ch, pv = rows[chosen], res["per_vertex"]
    cost = "" if chosen == "spheres" else (f" It errs {100 * (ch['inner'] / base - 1):+.1f} % against the spheres alone, "
                                           f"with {ch['K']} coefficients per vertex against 21 and {pv['discs']:.0f} "
                                           f"discs per vertex beside its {pv['spheres listed']:.0f} listed spheres.")
    out += ["", f"**Chosen: {chosen}.**{cost}", "", "## Per body part (inner error)", "", *part_table(rows)]
    out += ["", "These are inner (training-frame) scores at 128 spp: they choose; they are not held-out figures.", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)
