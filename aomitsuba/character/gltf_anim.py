"""Sampling a glTF file's animations: the node graph's world matrices at given times.

Samplers as the glTF 2.0 spec defines them: LINEAR (quaternions slerped), STEP and CUBICSPLINE
(Hermite, tangents scaled by the key interval). Animated nodes' TRS replace their rest TRS channel
by channel; every other node keeps its own. Shared by the motion importer
(:mod:`aomitsuba.motion.gltf`) and the loader's T-pose from a named frame (:mod:`.gltf`).
"""

from __future__ import annotations

import numpy as np

from ..errors import file_error
from .gltf_file import Y_UP_TO_Z_UP4, GltfFile, node_trs, trs_matrix, world_matrices

PATHS = ("translation", "rotation", "scale")
WIDTHS = {"translation": 3, "rotation": 4, "scale": 3}
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
MAX_KEY_TIME = 3600.0  # seconds: an animation longer than an hour is a broken file, not a clip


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


def find_animation(f: GltfFile, name: str):
    """The animation called ``name`` (one-line error listing the file's animations)."""
    names = [a.name or f"animation{i}" for i, a in enumerate(f.doc.animations or [])]
    if not names:
        raise file_error(f.path, "has no animations")
    if name not in names:
        raise file_error(f.path, f"no animation {name!r} (it has {', '.join(names)})")
    return f.doc.animations[names.index(name)]


def channels(f: GltfFile, anim) -> list:
    """(node, path, key times [K], values, interpolation) of each of an animation's channels.

    Checked (one-line AomitsubaError naming the file): the sampler and node exist, key times
    are finite, in [0, ``MAX_KEY_TIME``] and non-decreasing, the interpolation is glTF's,
    values are finite and there are as many as the keys need (three per key for CUBICSPLINE)."""
    out = []
    n_nodes = len(f.doc.nodes or [])
    for c in anim.channels or []:
        where = f"animation {anim.name!r}"
        if not isinstance(c.sampler, int) or not 0 <= c.sampler < len(anim.samplers or []):
            raise file_error(f.path, f"{where} names a sampler it lacks ({c.sampler!r})")
        s = anim.samplers[c.sampler]
        node, kind, interp = c.target.node, c.target.path, s.interpolation or "LINEAR"
        if node is not None and (not isinstance(node, int) or not 0 <= node < n_nodes):
            raise file_error(f.path, f"{where} animates node {node!r}, not a node of the {n_nodes}")
        if interp not in INTERPOLATIONS:
            raise file_error(f.path, f"{where}: unknown interpolation {interp!r}")
        keys, values = f.accessor(s.input).ravel(), f.accessor(s.output)
        if keys.dtype.kind != "f" or not np.isfinite(keys).all() or (len(keys) and not (
                0 <= keys.min() and keys.max() <= MAX_KEY_TIME)) or np.any(np.diff(keys) < 0):
            raise file_error(f.path, f"{where}: keyframe times must be finite, increasing seconds in "
                                     f"[0, {MAX_KEY_TIME:g}]")
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            raise file_error(f.path, f"{where}: a {kind} channel holds NaN or infinite values")
        per_key = 3 if interp == "CUBICSPLINE" else 1
        if kind in PATHS and (values.shape[-1] != WIDTHS[kind] or len(values) != per_key * len(keys)):
            raise file_error(f.path, f"{where}: a {kind} channel has {len(values)} values of width "
                                     f"{values.shape[-1]} for {len(keys)} keys ({interp})")
        rot = values.reshape(len(keys), 3, -1)[:, 1] if interp == "CUBICSPLINE" else values
        if kind == "rotation" and len(rot) and np.linalg.norm(rot, axis=-1).min() < 1e-6:
            raise file_error(f.path, f"{where}: a rotation key is a zero quaternion")
        out.append((node, kind, keys, values, interp))
    return out


def animated_world(f: GltfFile, roots, anim, times: np.ndarray, frozen_scale=()) -> tuple[dict, set]:
    """({node: world matrix [F,4,4]} (Y up) at ``times`` [F], what was not applied).

    ``weights`` channels (morph targets) are not applied; scale channels of nodes in
    ``frozen_scale`` (joints: aomitsuba keeps bones rigid) are dropped where they change the scale.
    """
    n = len(times)
    trs, dropped = {}, set()
    for node, kind, keys, values, interp in channels(f, anim):
        if kind == "weights" or node is None:
            dropped.add("morph target weights")
            continue
        if kind not in PATHS:
            continue
        if node not in trs:
            rest = node_trs(f.doc.nodes[node])
            if isinstance(rest, np.ndarray):
                raise file_error(f.path, f"animation {anim.name!r} animates node {node}, which has a matrix")
            trs[node] = [np.tile(a, (n, 1)) for a in rest]
        try:
            v = sample(times, keys, values, interp, kind == "rotation", f"animation {anim.name!r}")
        except ValueError as e:
            raise file_error(f.path, str(e)) from None
        if kind == "scale" and node in frozen_scale:
            if not np.allclose(v, trs[node][2], rtol=1e-4):
                dropped.add("joint scale channels")
            continue
        trs[node][PATHS.index(kind)] = v
    return world_matrices(f, roots, {nd: trs_matrix(*t) for nd, t in trs.items()}, n), dropped


def rigid_rotations(m: np.ndarray) -> np.ndarray:
    """[F,3,3] rotations of similarity matrices [F,3,3] (nearest rotation, scale divided out)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    flip = np.linalg.det(r) < 0
    r[flip] = m[flip] / np.cbrt(np.linalg.det(m[flip]))[:, None, None]
    return r


def tpose_from_frame(f: GltfFile, roots, skeleton, joints, anim_name: str, key: int) -> np.ndarray:
    """[J,3,3] rig-local rotations (:mod:`.kinematics` convention) that turn every bone as the
    animation ``anim_name`` does at its ``key``-th keyframe time (its channels' earliest keys):
    ``R_j = Rest_j^T Rest_p W_p^T W_j`` (root: ``Rest_j^T W_j``), ``W`` the posed world rotations
    in Z up. Translations are not part of a T-pose."""
    anim = find_animation(f, anim_name)
    keys = np.unique(np.concatenate([c[2] for c in channels(f, anim)]))
    if not 0 <= key < len(keys):
        raise file_error(f.path, f"animation {anim_name!r} has {len(keys)} keyframes, no key {key}")
    world, _ = animated_world(f, roots, anim, keys[key:key + 1], set(joints))
    w = rigid_rotations((Y_UP_TO_Z_UP4 @ np.stack([world[j][0] for j in joints]))[:, :3, :3])
    rest = skeleton.rest_rotations
    out = np.empty_like(w)
    for j, p in enumerate(skeleton.parents):
        out[j] = rest[j].T @ w[j] if p < 0 else rest[j].T @ rest[p] @ w[p].T @ w[j]
    return out
