"""A glTF character's own animations as native motions (:attr:`aomitsuba.motion.Motion.native`).

``gltf_motion("model.glb", animations=None, fps=30)``: every animation of the file (or the named
ones), each sampled at ``fps`` from t = 0 to its last key (``floor(duration * fps) + 1`` frames),
one sequence per animation, every frame labelled with the animation's name. Samplers: LINEAR
(quaternions slerped), STEP and CUBICSPLINE (Hermite, tangents scaled by the key interval), as
the glTF spec defines them. The pose of each frame is the whole node graph evaluated (animated
nodes' TRS over their rest TRS), so a non-joint ancestor that moves counts too. Per joint j of
the character :func:`aomitsuba.character.gltf.read_gltf` builds (same order, names, rest frames):

- ``W_j`` the rotation of the joint's world frame (scale divided out), ``h_j`` its origin, in
  Z up; ``G_j = W_j Rest_j^T`` the turn from the rest pose; ``rotations[:, j] = G_p^T G_j``
  (root: ``G_j``), so ``G_j = G_p @ rotations[:, j]`` down ``parents``.
- ``translations[:, j] = G_p^T (h_j - h_p) - (rest_j - rest_p)`` (the head's offset off its rest
  place, see :mod:`aomitsuba.motion`); roots: ``root_translation`` = the first root's
  ``h - rest``, other roots their offset beyond it.

Morph target weights (``weights`` channels) are not applied, and joint scale channels are
dropped (bones stay rigid); the importer says so when a file has them.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..character.gltf import _C4, GltfFile, node_trs, read_gltf, split_spec, trs_matrix, world_matrices
from ..errors import Note, file_error
from . import Motion

DEFAULT_FPS = 30.0


def _slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """[n,4] spherical interpolation of unit quaternions a, b [n,4] at u [n]."""
    dot = np.sum(a * b, -1)
    b = np.where(dot[:, None] < 0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1, 1))
    s = np.sin(theta)
    small = s < 1e-8
    wa = np.where(small, 1 - u, np.sin((1 - u) * theta) / np.where(small, 1, s))
    wb = np.where(small, u, np.sin(u * theta) / np.where(small, 1, s))
    q = wa[:, None] * a + wb[:, None] * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def sample(times: np.ndarray, keys: np.ndarray, values: np.ndarray, interpolation: str,
           rotation: bool, where: str) -> np.ndarray:
    """A channel at ``times`` [F]: keys [K], values [K,n] (CUBICSPLINE: [3K,n] in, value, out)."""
    keys = np.asarray(keys, np.float64).ravel()
    if len(keys) == 0 or np.any(np.diff(keys) < 0):
        raise ValueError(f"{where}: keyframe times must be non-empty and increasing")
    if interpolation == "CUBICSPLINE":
        v = values.reshape(len(keys), 3, -1)
        vin, val, vout = v[:, 0], v[:, 1], v[:, 2]
    else:
        val = values
    i = np.clip(np.searchsorted(keys, times, side="right") - 1, 0, len(keys) - 1)
    j = np.minimum(i + 1, len(keys) - 1)
    dt = keys[j] - keys[i]
    u = np.where(dt > 0, (np.clip(times, keys[0], keys[-1]) - keys[i]) / np.where(dt > 0, dt, 1), 0.0)
    if interpolation == "STEP":
        out = val[i]
    elif interpolation == "CUBICSPLINE":
        u2, u3 = u * u, u * u * u
        out = ((2 * u3 - 3 * u2 + 1)[:, None] * val[i] + (u3 - 2 * u2 + u)[:, None] * dt[:, None] * vout[i]
               + (-2 * u3 + 3 * u2)[:, None] * val[j] + (u3 - u2)[:, None] * dt[:, None] * vin[j])
    elif rotation:
        out = _slerp(val[i], val[j], u)
    else:
        out = (1 - u)[:, None] * val[i] + u[:, None] * val[j]
    if rotation:
        out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return out


def animation_names(path) -> list[str]:
    f = GltfFile(split_spec(path)[0])
    return [a.name or f"animation{i}" for i, a in enumerate(f.doc.animations or [])]


def _batched_rigid(m: np.ndarray) -> np.ndarray:
    """[F,3,3] rotations of similarity matrices [F,3,3] (nearest rotation, scale divided out)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    flip = np.linalg.det(r) < 0
    r[flip] = m[flip] / np.cbrt(np.linalg.det(m[flip]))[:, None, None]
    return r


def gltf_motion(spec, animations=None, fps: float = DEFAULT_FPS) -> Motion:
    """The file's animations (all, or those named in ``animations``) as one native Motion."""
    path, scene = split_spec(spec)
    character, layout = read_gltf(spec)
    f = GltfFile(path)
    anims = list(f.doc.animations or [])
    names = [a.name or f"animation{i}" for i, a in enumerate(anims)]
    if not anims:
        raise file_error(path, "has no animations")
    wanted = names if animations is None else list(animations)
    unknown = [a for a in wanted if a not in names]
    if unknown:
        raise file_error(path, f"no animation {unknown[0]!r} (it has {', '.join(names)})")
    if not fps > 0:
        raise file_error(path, f"fps must be positive, got {fps}")
    roots = f.scene_roots(scene)
    skel = character.skeleton
    order = layout.joints
    par = np.asarray(skel.parents)
    rest_h = skel.heads
    parts, dropped = [], set()
    for seq, name in enumerate(wanted):
        anim = anims[names.index(name)]
        where = f"{path}: animation {name!r}"
        try:
            channels = []
            for c in anim.channels:
                s = anim.samplers[c.sampler]
                channels.append((c.target.node, c.target.path, f.accessor(s.input).ravel(),
                                 f.accessor(s.output), s.interpolation or "LINEAR"))
        except IndexError:
            raise file_error(path, f"animation {name!r} names a sampler it lacks") from None
        duration = max(float(ch[2].max()) for ch in channels)
        n = int(np.floor(duration * fps + 1e-6)) + 1
        times = np.arange(n) / fps
        trs = {}
        for node, kind, keys, values, interp in channels:
            if kind == "weights" or node is None:
                dropped.add("morph target weights")
                continue
            if kind not in ("translation", "rotation", "scale"):
                continue
            if node not in trs:
                rest = node_trs(f.doc.nodes[node])
                if isinstance(rest, np.ndarray):
                    raise file_error(path, f"animation {name!r} animates node {node}, which has a matrix")
                trs[node] = [np.tile(a, (n, 1)) for a in rest]
            try:
                v = sample(times, keys, values, interp, kind == "rotation", where)
            except ValueError as e:
                raise file_error(path, str(e)) from None
            k = ("translation", "rotation", "scale").index(kind)
            if kind == "scale" and node in order:
                if not np.allclose(v, trs[node][2], rtol=1e-4):
                    dropped.add("joint scale channels")
                continue
            trs[node][k] = v
        world = world_matrices(f, roots, {nd: trs_matrix(*t) for nd, t in trs.items()}, n)
        mats = np.stack([world[j] for j in order], 1)                   # [F,J,4,4] Y up
        mats = _C4 @ mats
        heads = mats[..., :3, 3]
        w = _batched_rigid(mats[..., :3, :3].reshape(-1, 3, 3)).reshape(n, len(order), 3, 3)
        g = w @ np.swapaxes(skel.rest_rotations, -1, -2)[None]
        rot = np.empty_like(g)
        moved = np.zeros((n, len(order), 3))
        roots_j = np.flatnonzero(par < 0)
        root_t = heads[:, roots_j[0]] - rest_h[roots_j[0]]
        for j, p in enumerate(par):
            if p < 0:
                rot[:, j] = g[:, j]
                moved[:, j] = heads[:, j] - rest_h[j] - root_t
            else:
                rot[:, j] = np.swapaxes(g[:, p], -1, -2) @ g[:, j]
                moved[:, j] = (np.einsum("fki,fk->fi", g[:, p], heads[:, j] - heads[:, p])
                               - (rest_h[j] - rest_h[p]))
        parts.append((rot, root_t, moved, np.full(n, name), np.full(n, seq), np.arange(n)))
    if dropped:
        warnings.warn(f"{path}: not applied: {', '.join(sorted(dropped))}", Note, stacklevel=2)
    cat = [np.concatenate([p[k] for p in parts]) for k in range(6)]
    height = float(np.ptp(rest_h[:, 2])) / 2 or 1.0   # scales the ground feature only
    return Motion(skel.names, cat[0], cat[1], float(fps), cat[3], cat[4], cat[5], str(spec),
                  height, None, tuple(int(p) for p in par), cat[2])

