"""The proxy model's Dr.Jit LLVM kernel (:mod:`.spheres` holds the numpy reference).

One lane per (frame, vertex); per lane the 4-influence skinning, then the sphere loop unrolled
(each sphere's radius and group table column are literals of the compiled kernel; its posed
centre is gathered per frame) accumulating the group and penetration sums, then the bend of
the vertex's dominant bone (:data:`~.spheres.FEATURES`; the last group is "adjacent").
Vertices are evaluated in *cells* (:func:`cells`): sets of dominant bones whose visible spheres (table entries other than :data:`~.spheres.IGNORED`) are
nearly the same, each cell one kernel over the union of its bones' visible spheres. A rig whose
every bone sees nearly every sphere is one cell (the unrestricted rig: one kernel, as before);
a rig restricted to short per-bone lists (:func:`~.spheres.restrict`) costs about its mean list
length per vertex instead of every sphere.
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError

CHUNK_LANES = 1 << 20            # (frame, vertex) lanes per launch of the features (19 floats each)
N_PENETRATION, N_BEND = 3, 9
AO_CHUNK_LANES = 1 << 24         # ... of the AO (one float each: 64 MiB); tracing is paid per chunk
MOMENT_LANES = 1 << 26           # (frame, vertex, sphere) outputs per launch of occlusion_moments (256 MiB)
#: a bone joins a cell when that adds at most this share of the pairs the two would evaluate apart
MERGE_SLACK = 0.15


def cells(table: np.ndarray, vertex_bone: np.ndarray, ignored: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(vertices [n] i64, spheres [k] i64)]: a partition of the vertices by dominant bone.

    ``table`` [J,S] the group table, ``vertex_bone`` [V]. Greedy, deterministic: bones by
    decreasing vertex count; a bone joins the cell where the extra pair evaluations (the cell's
    vertices over the bone's new spheres, the bone's vertices over the cell's others) are
    smallest, if at most :data:`MERGE_SLACK` of the pairs both evaluate apart, else opens a
    cell. Spheres no vertex of a cell sees are not in its list.
    """
    bones, counts = np.unique(vertex_bone, return_counts=True)
    order = np.lexsort((bones, -counts))
    out: list[list] = []                      # [bones, n vertices, visible set]
    for i in order:
        b, n = int(bones[i]), int(counts[i])
        vis = set(np.flatnonzero(table[b] != ignored).tolist())
        best, best_extra = None, None
        for c in out:
            union = c[2] | vis
            extra = c[1] * (len(union) - len(c[2])) + n * (len(union) - len(vis))
            if extra <= MERGE_SLACK * (c[1] * len(c[2]) + n * len(vis)) and \
                    (best_extra is None or extra < best_extra):
                best, best_extra = c, extra
        if best is None:
            out.append([[b], n, vis])
        else:
            best[0].append(b)
            best[1] += n
            best[2] |= vis
    return [(np.flatnonzero(np.isin(vertex_bone, c[0])), np.array(sorted(c[2]), np.int64)) for c in out]


def pairs_per_vertex(rig, ignored: int) -> float:
    """(vertex, sphere) pairs per vertex that :func:`evaluate` computes for ``rig`` (over its
    cells: each cell's vertices times the union of its bones' lists)."""
    return sum(len(v) * len(s) for v, s in cells(rig.sphere_group, rig.vertex_bone, ignored)) / len(rig.vertices)


def group_codes(table: np.ndarray, bones: np.ndarray, spheres: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """The [J,S] group table's columns ``spheres`` packed 2 bits each for the rows ``bones``:
    ``codes`` [J, ceil(k/16)] u32 (code of the i-th listed sphere for bone j at bits 2(i%16).. of
    word i//16) and ``values[i]``: the groups code c stands for (the distinct entries of that
    column over ``bones``; at most 4: its body part, "adjacent", not seen, ...). More than 4:
    AomitsubaError."""
    t = np.asarray(table)
    codes = np.zeros((t.shape[0], (len(spheres) + 15) // 16), np.uint32)
    values = []
    for i, s in enumerate(spheres):
        vals = sorted(set(t[bones, s].tolist()))
        if len(vals) > 4:
            raise AomitsubaError(f"proxy sphere {s} is in {len(vals)} groups across bones (at most 4)")
        values.append(vals)
        code = np.searchsorted(vals, np.minimum(t[:, s], max(vals)))
        code = np.where(np.isin(t[:, s], vals), code, 0).astype(np.uint32)
        codes[:, i // 16] |= code << np.uint32(2 * (i % 16))
    return codes, values


def evaluate(rig, a: np.ndarray, coef: np.ndarray | None, n_groups: int, ignored: int) -> np.ndarray:
    """The features [F,V,G+12] (``coef`` None: G group sums, the 3 penetration sums, the 9
    bend entries) or the clamped AO [F,V] (``coef`` [V,G+14], the regressors of
    :func:`~.spheres.design`) of ``rig`` (a :class:`~.spheres.ProxyRig`) for skinning
    matrices ``a`` [F,J,3,4]. Every cell of a chunk of frames is traced first and all are
    launched together (one wait)."""
    import drjit as dr
    from drjit.llvm import Float
    f_all, v_n = len(a), len(rig.vertices)
    n_feat = n_groups + N_PENETRATION + N_BEND
    out = np.zeros((f_all, v_n) + (() if coef is not None else (n_feat,)), np.float32)
    if f_all == 0:
        return out
    centres = rig.sphere_centres(a.reshape(f_all, -1))                  # [F,S,3]
    parts = [_Cell(rig, verts, spheres, coef) for verts, spheres in cells(rig.sphere_group, rig.vertex_bone, ignored)]
    step = max(1, (CHUNK_LANES if coef is None else AO_CHUNK_LANES) // v_n)
    for f0 in range(0, f_all, step):
        blk = a[f0:f0 + step]
        nf = len(blk)
        bend = Float(np.ascontiguousarray(bone_bend(rig, blk)).ravel())
        res = [c.trace(blk, centres[f0:f0 + nf], n_groups, bend=bend) for c in parts]
        dr.eval(res)
        for c, r in zip(parts, res):
            if coef is None:   # a group a cell never sees stays a literal 0
                out[f0:f0 + nf, c.verts] = np.stack([np.broadcast_to(np.asarray(x), (nf * len(c.verts),))
                                                     for x in r], -1).reshape(nf, len(c.verts), n_feat)
            else:
                out[f0:f0 + nf, c.verts] = np.asarray(r).reshape(nf, len(c.verts))
    return out


def occlusion_moments(rig, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sum, sum of squares) over the frames of ``a`` [F,J,3,4] of each sphere's occlusion of
    each vertex: [V,S] f64 each, every pair, seen or not (what :func:`~.spheres.sphere_relevance`
    ranks by; :func:`~.spheres.pair_occlusion` is the numpy reference)."""
    import drjit as dr
    v_n, s_n = len(rig.vertices), len(rig.sphere_bone)
    s1, s2 = np.zeros((v_n, s_n)), np.zeros((v_n, s_n))
    if len(a) == 0 or s_n == 0:
        return s1, s2
    cell = _Cell(rig, np.arange(v_n), np.arange(s_n), None)
    centres = rig.sphere_centres(a.reshape(len(a), -1))
    step = max(1, MOMENT_LANES // (v_n * s_n))
    for f0 in range(0, len(a), step):
        blk = a[f0:f0 + step]
        o = cell.trace(blk, centres[f0:f0 + len(blk)], 0, per_sphere=True)
        dr.eval(o)
        for i, x in enumerate(o):
            x = np.asarray(x, np.float64).reshape(len(blk), v_n)
            s1[:, i] += x.sum(0)
            s2[:, i] += (x * x).sum(0)
    return s1, s2


class _Cell:
    """One cell's per-vertex constants on the device and its trace (see :func:`cells`)."""

    def __init__(self, rig, verts, spheres, coef):
        import drjit as dr
        from drjit.llvm import Array3f, Float, UInt32
        self.rig, self.verts, self.spheres = rig, verts, spheres
        self.rest, self.nrm = Array3f(rig.vertices[verts].T), Array3f(rig.normals[verts].T)
        self.joints = [UInt32(rig.joints[verts, k].astype(np.uint32)) for k in range(4)]
        self.weights = [Float(rig.weights[verts, k]) for k in range(4)]
        codes, self.values = group_codes(rig.sphere_group, np.unique(rig.vertex_bone[verts]), spheres)
        vb = UInt32(rig.vertex_bone[verts].astype(np.uint32))
        self.words = [dr.gather(UInt32, UInt32(codes[:, w]), vb) for w in range(codes.shape[1])]
        self.bone = vb
        self.r2 = (rig.sphere_radius[spheres].astype(np.float64) ** 2).tolist()
        self.coef = Float(np.asarray(coef[verts], np.float32).ravel()) if coef is not None else None
        self.n_coef = None if coef is None else coef.shape[1]

    def trace(self, blk, centres, n_groups, per_sphere=False, bend=None):
        """The cell's features (a list of G+12 arrays) or AO for frames ``blk`` [nf,J,3,4] with
        posed sphere centres ``centres`` [nf,S,3], one lane per (frame, cell vertex);
        ``per_sphere``: each listed sphere's occlusion instead (a list of k arrays, no groups);
        ``bend``: the frames' :func:`bone_bend` on the device (flattened; not for ``per_sphere``)."""
        import drjit as dr
        from drjit.llvm import Array3f, Float, UInt32
        nf, c_n, j_n, k_n = len(blk), len(self.verts), self.rig.n_joints, len(self.spheres)
        mats = Float(np.ascontiguousarray(blk, np.float32).ravel())
        cbuf = Float(np.ascontiguousarray(centres[:, self.spheres], np.float32).ravel())
        lane = dr.arange(UInt32, nf * c_n)
        fr = lane // c_n
        v = lane - fr * c_n
        m = [Float(0.0) for _ in range(12)]
        for k in range(4):
            wk = dr.gather(Float, self.weights[k], v)
            base = (fr * j_n + dr.gather(UInt32, self.joints[k], v)) * 12
            for e in range(12):
                m[e] = dr.fma(wk, dr.gather(Float, mats, base + e), m[e])
        x0, n0 = dr.gather(Array3f, self.rest, v), dr.gather(Array3f, self.nrm, v)
        p = Array3f(*[m[4 * r] * x0.x + m[4 * r + 1] * x0.y + m[4 * r + 2] * x0.z + m[4 * r + 3]
                      for r in range(3)])
        n = dr.normalize(Array3f(*[m[4 * r] * n0.x + m[4 * r + 1] * n0.y + m[4 * r + 2] * n0.z
                                   for r in range(3)]))
        acc, per = [Float(0.0) for _ in range(n_groups)], []
        pen = [Float(0.0) for _ in range(N_PENETRATION)]            # h_in, h_near, h_adj
        adjacent = n_groups - 1
        lane_words = [dr.gather(UInt32, w, v) for w in self.words]
        for i in range(k_n):
            c = Array3f(*[dr.gather(Float, cbuf, (fr * k_n + i) * 3 + e) for e in range(3)])
            d = c - p
            dd = dr.squared_norm(d)
            inv2 = dr.rcp(dr.maximum(dd, 1e-12))
            cos = dr.dot(d, n) * dr.sqrt(inv2)
            o = _occlusion_dr(dr, cos, dr.minimum(self.r2[i] * inv2, 0.999))
            if per_sphere:
                per.append(o)
                continue
            q = dd * (1.0 / self.r2[i])
            inside = dr.maximum(1.0 - q, 0.0)
            code = (lane_words[i // 16] >> (2 * (i % 16))) & 3
            for j, g in enumerate(self.values[i]):      # the few groups this sphere can be in
                if g >= n_groups:
                    continue
                mask = (code == j) if len(self.values[i]) > 1 else None

                def add(x, mask=mask):
                    return x if mask is None else dr.select(mask, x, 0.0)
                acc[g] += add(o)
                if g == adjacent:
                    pen[2] += add(inside)
                else:
                    pen[0] += add(inside)
                    pen[1] += add(dr.maximum(1.0 - 0.25 * q, 0.0))
        if per_sphere:
            return per
        feats = acc + pen + self._bend(bend, fr, v, j_n)
        if self.coef is None:
            return feats
        total = acc[0]
        for x in acc[1:n_groups - 1]:
            total = total + x
        ao = Float(0.0)
        for k, x in enumerate([Float(1.0)] + acc + [total * total] + feats[n_groups:]):
            ao = dr.fma(dr.gather(Float, self.coef, v * self.n_coef + k), x, ao)
        return dr.clip(ao, 0.0, 1.0)

    def _bend(self, bend, fr, v, j_n):
        """The 9 entries of ``R_p^T R_b - I`` per lane (b the vertex's dominant bone), gathered
        from ``bend`` (:func:`bone_bend` of the frames, flattened)."""
        import drjit as dr
        from drjit.llvm import Float, UInt32
        base = (fr * j_n + dr.gather(UInt32, self.bone, v)) * N_BEND
        return [dr.gather(Float, bend, base + e) for e in range(N_BEND)]


def bone_bend(rig, a: np.ndarray) -> np.ndarray:
    """[F,J,9] f32: per frame and bone j the entries of ``R_p^T R_j - I`` (row-major), p its
    ``bone_parent``, R the rotation part of the skinning matrices ``a`` [F,J,3,4]."""
    r = np.asarray(a, np.float64)[..., :3]
    rel = np.einsum("fjmi,fjmk->fjik", r[:, rig.bone_parent], r) - np.eye(3)
    return rel.reshape(len(r), rig.n_joints, N_BEND).astype(np.float32)


def _occlusion_dr(dr, cos, s):
    """:func:`~.spheres.sphere_occlusion` in Dr.Jit (``s`` already clamped), rewritten with one
    root: with ``t = sqrt((s - cos^2)/(1 - s))`` the straddling case is
    ``(cos s atan2(t, -cos) - (1 - s) t + atan(t)) / pi`` (the same closed form: its arc cosine
    is ``atan2(t, -cos)``, its other arc tangent ``atan(t)``; equal to float rounding)."""
    t = dr.safe_sqrt((s - cos * cos) * dr.rcp(1.0 - s))
    straddling = (cos * s * dr.atan2(t, -cos) - (1.0 - s) * t + dr.atan(t)) * (1.0 / np.pi)
    return dr.select(cos * cos > s, s * dr.maximum(cos, 0.0), dr.maximum(straddling, 0.0))
