"""Proxy spheres of a character and their analytic occlusion: the inputs of :mod:`.proxy`.

Where the pose-space models (:mod:`.clustered`) regress AO on joint rotations, this model
regresses it on geometry: how much of each vertex's hemisphere the other body parts cover,
measured with spheres that follow the bones. That is what carries over to unseen subjects
and motions (``reports/table1_cmu.md``), and it is what engines evaluate in a vertex shader
(capsule/sphere occlusion with the proxies' centres as per-frame uniforms).

Proxies (:class:`ProxyRig`, from a character): the rest-pose vertices of each bone (by
dominant weight) split by k-means into spheres of about ``vertices_per_sphere`` vertices;
a sphere's centre is its vertices' mean, rigid to that bone; its radius ``radius_scale``
times their RMS distance to the centre.

Per vertex v and frame, with the vertex skinned by its 4 largest weights (position ``p``,
normal ``n`` = the skinned rest normal, normalized), the cosine-weighted share of the
hemisphere a sphere (centre ``c``, radius ``r``) covers is :func:`sphere_occlusion` of
``cos = n . (c - p)/|c - p|`` and ``s = r^2/|c - p|^2`` (clamped below 1): ``s cos`` when the
sphere is wholly above the horizon (exact), the horizon-clipped closed form of a spherical
cap's form factor (Snyder 1996) when it straddles it, 0 below. The spheres are summed in
groups by body part (:data:`GROUPS`: torso, head, each arm, each leg; the spheres of the
vertex's own bone are left out, and those of the bones joined to it (parent and children,
through bones with no vertices) go to the extra group "adjacent").

Besides the group sums, per vertex and frame (:data:`FEATURES`, chosen by cross-validation on
training subjects, ``reports/proxy_features_cmu.md``): three *penetration sums* over the same
listed spheres, with ``q = |c - p|^2 / r^2``: ``h_in`` = the sum of ``max(0, 1 - q)`` over the
non-adjacent spheres (the vertex inside another part's proxy: skin buried in the body, whose
AO is near 0 whatever the normal), ``h_near`` the same with ``max(0, 1 - q/4)`` (within two
radii), ``h_adj`` that of the adjacent spheres (a joint folding on the vertex); and the
*bend* of the vertex's dominant bone b: the 9 entries of ``R_p^T R_b - I``, R the rotation
part of the skinning matrices, p b's nearest ancestor with skin (``bone_parent``), so 0 in
the rest pose (creases that no sphere resolves).

:func:`design` turns the 19 features into the 21 regressors of :class:`~aomitsuba.model.proxy.ProxyAO`.
:func:`restrict` cuts each bone's sphere list to the spheres whose occlusion varies most
(:func:`sphere_relevance`); :mod:`.sphere_kernel` (Dr.Jit) then evaluates only the lists.

Inputs: the per-frame skinning matrices relative to the root bone,
:func:`skin_inputs` [F, 12 J] (the uniforms an engine's skinning shader already has), not the
pose features of the clustered models.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from sklearn.cluster import KMeans

from ..character.kinematics import forward_kinematics, skinning_matrices
from ..character.regions import BODY_REGIONS, bone_regions
from ..character.skinning import top_influences, vertex_normals
from ..errors import AomitsubaError
from ..motion import Motion, retarget
from . import sphere_kernel

GROUPS = ("torso", "head", "left arm", "right arm", "left leg", "right leg", "adjacent")
IGNORED = len(GROUPS)            # group id of a sphere a vertex does not see (its own bone's)
PENETRATION = ("h_in", "h_near", "h_adj")
BEND = tuple(f"bend_{i}{k}" for i in range(3) for k in range(3))
#: the per-vertex features the kernel computes, in order: group sums, penetration sums, bend
FEATURES = GROUPS + PENETRATION + BEND
#: the regressors of :func:`design`: 1, the 7 group sums, the squared sum of the 6 part
#: groups, the 3 penetration sums, the 9 bend entries
N_COEF = len(FEATURES) + 2


def _group_of_region(region: str) -> int:
    """The sphere group (:data:`GROUPS`) of a body region (:data:`~aomitsuba.character.regions.BODY_REGIONS`)."""
    if region in ("torso", "head"):
        return GROUPS.index(region)
    side = region.split()[0]
    limb = "arm" if ("arm" in region or "hand" in region) else "leg"
    return GROUPS.index(f"{side} {limb}")


@dataclass(frozen=True, eq=False)
class ProxyRig:
    """A character's skin and proxy spheres, everything :class:`ProxyAO` evaluates with.

    vertices [V,3], normals [V,3] f32 rest pose; joints [V,4] i32, weights [V,4] f32 (the 4
    largest skin weights, rows summing to 1); sphere_bone [S] i32; sphere_center [S,3] f32
    (rest pose); sphere_radius [S] f32; sphere_group [J,S] u8 (group of sphere s for a vertex
    whose dominant bone is j; :data:`IGNORED` = left out); vertex_bone [V] i32 (dominant bone);
    bone_parent [J] i32 (each bone's nearest ancestor with skin, itself where none: the bend
    feature's reference).
    """

    vertices: np.ndarray
    normals: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    vertex_bone: np.ndarray
    sphere_bone: np.ndarray
    sphere_center: np.ndarray
    sphere_radius: np.ndarray
    sphere_group: np.ndarray
    bone_parent: np.ndarray

    FIELDS = ("vertices", "normals", "joints", "weights", "vertex_bone", "sphere_bone",
              "sphere_center", "sphere_radius", "sphere_group", "bone_parent")
    DTYPES = (np.float32, np.float32, np.int32, np.float32, np.int32, np.int32, np.float32,
              np.float32, np.uint8, np.int32)

    @classmethod
    def of(cls, character, vertices_per_sphere: int = 150, radius_scale: float = 0.9,
           random_state: int = 0) -> "ProxyRig":
        """Spheres fitted to ``character``'s rest-pose skin (see the module docstring)."""
        v = np.asarray(character.vertices, np.float64)
        w = np.asarray(character.weights, np.float64)
        names, parents = list(character.skeleton.names), list(character.skeleton.parents)
        dom = w.argmax(1)
        bone, centre, radius = [], [], []
        for b in np.unique(dom):
            pts = v[dom == b]
            n = max(1, int(round(len(pts) / vertices_per_sphere)))
            lab = KMeans(n, n_init=4, random_state=random_state).fit(pts).labels_ if n > 1 \
                else np.zeros(len(pts), int)
            for k in range(n):
                q = pts[lab == k]
                c = q.mean(0)
                bone.append(b)
                centre.append(c)
                radius.append(radius_scale * np.sqrt(((q - c) ** 2).sum(1).mean()))
        bone = np.array(bone)
        group_of_bone = [_group_of_region(r) for r in np.asarray(list(BODY_REGIONS))[bone_regions(character)]]
        part = np.array([group_of_bone[b] for b in bone])
        has_skin = np.isin(np.arange(len(names)), dom)

        def skinned_parent(j):
            p = parents[j]
            while p >= 0 and not has_skin[p]:
                p = parents[p]
            return p
        adjacent = np.eye(len(names), dtype=bool)
        for j in range(len(names)):
            if (p := skinned_parent(j)) >= 0:
                adjacent[j, p] = adjacent[p, j] = True
        group = np.tile(part[None], (len(names), 1)).astype(np.uint8)
        group[adjacent[:, bone]] = GROUPS.index("adjacent")
        group[np.arange(len(names))[:, None] == bone[None]] = IGNORED
        joints, top = top_influences(w, 4)
        pad = 4 - joints.shape[1]
        joints = np.pad(joints, ((0, 0), (0, pad)))
        top = np.pad(top / top.sum(1, keepdims=True), ((0, 0), (0, pad)))
        normals = vertex_normals(v[None].astype(np.float32), character.faces)[0]
        parent = np.array([p if (p := skinned_parent(j)) >= 0 else j for j in range(len(names))], np.int32)
        return cls(v.astype(np.float32), normals.astype(np.float32), joints.astype(np.int32),
                   top.astype(np.float32), dom.astype(np.int32), bone.astype(np.int32),
                   np.array(centre, np.float32), np.array(radius, np.float32), group, parent)

    def arrays(self) -> dict:
        """{field: array} for model files."""
        return {f: getattr(self, f) for f in self.FIELDS}

    @classmethod
    def from_arrays(cls, arrays: dict, where="model") -> "ProxyRig":
        """Inverse of :meth:`arrays`; AomitsubaError naming ``where`` on a wrong dtype or shape."""
        a = {}
        for f, dt in zip(cls.FIELDS, cls.DTYPES):
            x = np.asarray(arrays[f])
            if x.dtype != dt:
                raise AomitsubaError(f"{where}: proxy {f} has dtype {x.dtype}, expected {np.dtype(dt)}")
            a[f] = x
        v, s, j = len(a["vertices"]), len(a["sphere_bone"]), len(a["sphere_group"])
        want = {"vertices": (v, 3), "normals": (v, 3), "joints": (v, 4), "weights": (v, 4),
                "vertex_bone": (v,), "sphere_center": (s, 3), "sphere_radius": (s,),
                "sphere_group": (j, s), "bone_parent": (j,)}
        for f, shape in want.items():
            if a[f].shape != shape:
                raise AomitsubaError(f"{where}: proxy {f} has shape {a[f].shape}, expected {shape}")
        if s == 0 or j == 0 or (a["sphere_group"] > IGNORED).any() \
                or not (0 <= a["joints"]).all() or (a["joints"] >= j).any() \
                or not ((0 <= a["vertex_bone"]) & (a["vertex_bone"] < j)).all() \
                or not ((0 <= a["sphere_bone"]) & (a["sphere_bone"] < j)).all() \
                or not ((0 <= a["bone_parent"]) & (a["bone_parent"] < j)).all() \
                or not all(np.isfinite(a[f]).all() for f in ("vertices", "normals", "weights",
                                                              "sphere_center", "sphere_radius")) \
                or not (a["sphere_radius"] > 0).all():
            raise AomitsubaError(f"{where}: inconsistent proxy spheres (indices, radii or NaN)")
        return cls(**a)

    @property
    def n_joints(self) -> int:
        return len(self.sphere_group)

    def listed(self) -> np.ndarray:
        """[V] i64: how many spheres each vertex's list holds (its bone's table row, not
        :data:`IGNORED`)."""
        return (self.sphere_group[self.vertex_bone] != IGNORED).sum(1)

    def summary(self) -> str:
        """"95 spheres, 28 per vertex": the spheres and the mean per-vertex list."""
        return f"{len(self.sphere_bone)} spheres, {self.listed().mean():.0f} per vertex"

    def sphere_centres(self, inputs: np.ndarray) -> np.ndarray:
        """[F,S,3] posed sphere centres from :func:`skin_inputs` rows [F,12J]."""
        m = _matrices(inputs, self.n_joints)[:, self.sphere_bone]      # [F,S,3,4]
        return np.einsum("fsrc,sc->fsr", m[..., :3], self.sphere_center) + m[..., 3]


def _matrices(inputs, n_joints: int) -> np.ndarray:
    x = np.asarray(inputs, np.float32)
    if x.ndim != 2 or x.shape[1] != 12 * n_joints:
        raise AomitsubaError(f"proxy model inputs have shape {x.shape}, expected [F,{12 * n_joints}] "
                             "(skinning matrices: aomitsuba.model.proxy.skin_inputs)")
    return x.reshape(len(x), n_joints, 3, 4)


def skin_inputs(character, motions) -> np.ndarray:
    """[F,12J] f32: each frame's skinning matrices ``A_root^-1 A_j`` (rows 0-2 of each 4x4,
    row-major), concatenated over ``motions`` (a Motion or a list, each retargeted with its own
    rest directions). Relative to the root bone, so a rigid move of the whole body changes
    nothing (as it changes no AO)."""
    skel = character.skeleton
    root = int(np.flatnonzero(np.asarray(skel.parents) < 0)[0])
    out = []
    for m in [motions] if isinstance(motions, Motion) else motions:
        rot, _, moved = retarget.pose(character, m)
        a = skinning_matrices(skel, forward_kinematics(skel, rot, None, moved))
        a = np.linalg.inv(a[:, root:root + 1]) @ a
        out.append(a[:, :, :3, :].reshape(len(a), -1).astype(np.float32))
    return np.concatenate(out) if out else np.zeros((0, 12 * len(skel)), np.float32)


def sphere_occlusion(cos: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Cosine-weighted hemisphere share covered by a sphere (numpy reference).

    Args:
        cos: cosine between the normal and the direction to the centre; s: ``sin^2`` of the
            sphere's angular radius (``r^2/d^2``, clamped to 0.999). Same shapes.
    """
    s = np.minimum(s, 0.999)
    sin_t = np.sqrt(np.maximum(1.0 - cos * cos, 1e-12))
    x = np.sqrt(1.0 / s - 1.0)
    y = np.clip(-x * cos / sin_t, -1.0, 1.0)
    st = sin_t * np.sqrt(1.0 - y * y)
    straddling = ((cos * np.arccos(y) - x * st) * s + np.arctan(st / x)) / np.pi
    return np.where(cos * cos > s, s * np.maximum(cos, 0.0), np.maximum(straddling, 0.0))


def features(rig: ProxyRig, inputs, backend: str = "drjit") -> np.ndarray:
    """[F,V,19] f32: per vertex the :data:`FEATURES` (group sums, penetration sums, bend) for
    skin inputs [F,12J]; ``backend`` "drjit" (the kernel) or "numpy" (the reference)."""
    a = _matrices(inputs, rig.n_joints)
    if backend == "numpy":
        return np.concatenate([_features_numpy(rig, a[i:i + 8]) for i in range(0, len(a), 8)]) \
            if len(a) else np.zeros((0, len(rig.vertices), len(FEATURES)), np.float32)
    if backend != "drjit":
        raise AomitsubaError(f"unknown backend {backend!r} (choose numpy or drjit)")
    return sphere_kernel.evaluate(rig, a, None, len(GROUPS), IGNORED)


def clamped_ao(rig: ProxyRig, inputs, coef: np.ndarray) -> np.ndarray:
    """[F,V] f32: ``clamp(coef[v] . design(features), 0, 1)`` for coefficients ``coef``
    [V,21], by the Dr.Jit kernel in one pass (the features never leave it)."""
    return sphere_kernel.evaluate(rig, _matrices(inputs, rig.n_joints), coef, len(GROUPS), IGNORED)


def design(feats: np.ndarray) -> np.ndarray:
    """[...,19] :data:`FEATURES` -> [...,21] regressors ``[1, g_0..g_6, (g_0+..+g_5)^2,
    h_in, h_near, h_adj, bend_00..bend_22]``."""
    f = np.asarray(feats, np.float32)
    n = len(GROUPS)
    total = f[..., :n - 1].sum(-1, keepdims=True)
    return np.concatenate([np.ones_like(total), f[..., :n], total * total, f[..., n:]], -1)


def posed_vertices(rig: ProxyRig, inputs) -> np.ndarray:
    """[F,V,3] f64: the skin posed by skin inputs [F,12J] (the 4 largest weights, as evaluated)."""
    return posed_skin(rig, _matrices(inputs, rig.n_joints))[0]


def posed_skin(rig: ProxyRig, a: np.ndarray) -> tuple:
    """(positions [F,V,3], unit normals [F,V,3], sphere centres [F,S,3]), float64: the rig's
    skin linearly blended by its 4 weights per vertex and its spheres carried by their
    bones, for skinning matrices ``a`` [F,J,3,4] (any float dtype; computed in float64). This is
    the pose every numpy path of the proxy model evaluates (:func:`posed_vertices`,
    :func:`pair_occlusion`); the Dr.Jit kernel poses the same way in float32."""
    a = a.astype(np.float64)
    m = np.einsum("vk,fvkrc->fvrc", rig.weights.astype(np.float64), a[:, rig.joints])
    p = np.einsum("fvrc,vc->fvr", m[..., :3], rig.vertices) + m[..., 3]
    n = np.einsum("fvrc,vc->fvr", m[..., :3], rig.normals)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    ab = a[:, rig.sphere_bone]
    return p, n, np.einsum("fsrc,sc->fsr", ab[..., :3], rig.sphere_center) + ab[..., 3]


def pair_occlusion(rig: ProxyRig, a: np.ndarray) -> np.ndarray:
    """[F,V,S] f64: each sphere's occlusion of each vertex (numpy, every pair, seen or not)
    for skinning matrices ``a`` [F,J,3,4]."""
    return _pairs(rig, a)[0]


def _pairs(rig: ProxyRig, a: np.ndarray):
    """(occlusion, q = |c - p|^2 / r^2) [F,V,S] f64 of every (vertex, sphere) pair."""
    p, n, c = posed_skin(rig, a)
    d = c[:, None] - p[:, :, None]                                       # [F,V,S,3]
    dd = np.maximum((d * d).sum(-1), 1e-12)
    r2 = rig.sphere_radius.astype(np.float64) ** 2
    return sphere_occlusion((d * n[:, :, None]).sum(-1) / np.sqrt(dd), r2 / dd), dd / r2


def bend(rig: ProxyRig, a: np.ndarray) -> np.ndarray:
    """[F,V,9] f32: ``R_p^T R_b - I`` (row-major) for each vertex's dominant bone b and its
    ``bone_parent`` p, R the rotation part of the skinning matrices ``a`` [F,J,3,4]
    (:func:`~.sphere_kernel.bone_bend` per bone, which the kernel gathers)."""
    return sphere_kernel.bone_bend(rig, a)[:, rig.vertex_bone]


def _features_numpy(rig: ProxyRig, a: np.ndarray) -> np.ndarray:
    o, q = _pairs(rig, a)
    g = rig.sphere_group[rig.vertex_bone]                                # [V,S]
    out = np.zeros(a.shape[:1] + (len(rig.vertices), len(FEATURES)), np.float32)
    for k in range(len(GROUPS)):
        out[..., k] = np.where(g == k, o, 0.0).sum(-1)
    adj = GROUPS.index("adjacent")
    part = g < adj
    n = len(GROUPS)
    out[..., n] = np.where(part, np.maximum(0.0, 1.0 - q), 0.0).sum(-1)
    out[..., n + 1] = np.where(part, np.maximum(0.0, 1.0 - 0.25 * q), 0.0).sum(-1)
    out[..., n + 2] = np.where(g == adj, np.maximum(0.0, 1.0 - q), 0.0).sum(-1)
    out[..., n + 3:] = bend(rig, a)
    return out


def sphere_relevance(rig: ProxyRig, inputs, backend: str = "drjit") -> np.ndarray:
    """[J,S] f64: per dominant bone j and sphere s, the standard deviation over the frames of
    ``inputs`` (:func:`skin_inputs` rows) of s's occlusion, summed over j's vertices; 0 where s
    is not seen from j. The spread, not the mean: a sphere whose occlusion of a vertex does not
    change is absorbed by the intercept (and, through the squared total, by the group
    coefficients), so leaving it out loses only what it varies. ``backend`` "drjit": the
    moments from :func:`~.sphere_kernel.occlusion_moments` (float32 occlusion, float64 sums);
    "numpy": from :func:`pair_occlusion` (float64)."""
    a = _matrices(inputs, rig.n_joints)
    if backend == "drjit":
        s1, s2 = sphere_kernel.occlusion_moments(rig, a)
    elif backend == "numpy":
        s1 = np.zeros((len(rig.vertices), len(rig.sphere_bone)))
        s2 = np.zeros_like(s1)
        for i in range(0, len(a), 4):
            o = pair_occlusion(rig, a[i:i + 4])
            s1 += o.sum(0)
            s2 += (o * o).sum(0)
    else:
        raise AomitsubaError(f"unknown backend {backend!r} (choose numpy or drjit)")
    n = max(len(a), 1)
    spread = np.sqrt(np.maximum(s2 / n - (s1 / n) ** 2, 0.0))
    onehot = np.zeros((rig.n_joints, len(rig.vertices)))
    onehot[rig.vertex_bone, np.arange(len(rig.vertices))] = 1.0
    return np.where(rig.sphere_group == IGNORED, 0.0, onehot @ spread)


def restrict(rig: ProxyRig, sums: np.ndarray, share: float) -> ProxyRig:
    """``rig`` with each bone's sphere list cut to the fewest spheres that carry at least
    ``share`` of that bone's total ``sums`` [J,S] (:func:`sphere_relevance`; largest first,
    ties by index); the others become :data:`IGNORED` for that bone. ``share`` 1 keeps
    every sphere a bone sees, ``share`` in (0,1) at least one per bone that sees any."""
    if not 0.0 < share <= 1.0:
        raise AomitsubaError(f"sphere share must be in (0, 1], got {share!r}")
    if share == 1.0:
        return rig
    g = rig.sphere_group.copy()
    for j, row in enumerate(np.asarray(sums, np.float64)):
        total = row.sum()
        if total <= 0:
            continue
        order = np.argsort(-row, kind="stable")
        keep = int(np.searchsorted(np.cumsum(row[order]) / total, share * (1 - 1e-12))) + 1
        g[j, order[keep:]] = IGNORED
    return replace(rig, sphere_group=g)
