"""The per-frame host step of an aomitsuba AO model: from the skeleton's bone matrices to the
shader's uniforms. A reference to port (C, C++, C#, HLSL/GLSL compute), one frame at a time.

This file imports nothing but numpy and uses only array indexing, elementwise arithmetic,
``sqrt``, ``atan2``/``sin``/``cos`` and 3x3 / 4x4 matrix products (``@``), so each line has a
direct equivalent in another language. ``aomitsuba export --format glsl`` writes it next to the
shader as ``NAME_host.py`` with ``NAME.host.npz`` (the layout: plain ``.npy`` arrays in a zip);
the viewer's ``aomitsuba-step.js`` is the same step in JavaScript.

Input, every frame (:func:`proxy_step`, :func:`clustered_step`):

- ``bones`` [J,4,4] float: the world matrix of each bone of the glTF skin, **in the skin's
  ``joints`` order** (``layout["bone_names"]``), in the glTF file's scene frame (Y up, the
  file's units; aomitsuba's own files are in metres), the matrix the skinning uses before the
  inverse bind matrix. Column vectors: ``p_world = M @ [p_local, 1]``, translation in column 3
  (three.js ``bone.matrixWorld.elements`` is column-major: ``M = reshape(e, 4, 4).T``; for a
  row-vector engine transpose yours). Bones move rigidly (a uniform scale is divided out).

Output:

- proxy model (``layout["kind"] == "proxy"``): ``skin_inputs`` [12 J] (the 3x4 skinning matrices
  relative to the root bone in the rig's Z-up frame, row-major: what ``ProxyAO.predict`` takes
  and ``ao_proxy_vertex.glsl``'s ``ao_bones`` [3J] vec4 rows hold) and ``ao_spheres`` [S,4]
  (each proxy sphere's posed centre in that frame, radius^2).
- clustered and regional models: ``features`` [P] (the pose features, ``ClusteredAO.predict``'s
  input) and ``ao_cluster`` [R m] int, ``ao_weight`` [R m], ``ao_y`` [R m D] (``ao_vertex.glsl``'s
  uniforms: per region r its m blended clusters, their weights and reduced coordinates).

Layout (a dict of arrays, ``NAME.host.npz``):

- every kind: ``kind`` ("proxy" | "clustered"), ``bone_names`` [J], ``to_rig`` [3,3] (glTF
  Y-up coordinates to aomitsuba's Z-up: ``(x, y, z) -> (x, -z, y)``).
- proxy: ``inverse_bind`` [J,4,4] (the skin's inverse bind matrices, column-vector form),
  ``root`` (the bone the inputs are relative to), ``sphere_bone`` [S], ``sphere_center`` [S,3]
  (rest pose, Z up), ``sphere_radius`` [S].
- clustered: ``frames`` [J,3,3] (per bone E_b: bone b's frame turned into the feature's frame,
  so that ``H_b = U_b @ E_b`` is the bone's turn from the pose the features are zero in; U_b
  the rotation of ``bones[b]``), ``blocks`` [B,5] int (kind, bone, parent bone, first feature
  column, width), ``block_vec`` [B,3], ``block_scale`` [B], ``constant`` [P] and the model:
  ``feature_mean`` / ``feature_scale`` [R,P], ``centers`` [R,K,P], ``cluster_scale`` [R,K],
  ``pca_mean`` [R,K,P], ``pca_components`` [R,K,D,P], ``y_lo`` / ``y_hi`` [R,K,D], ``n_blend``.
  Block kinds (:data:`ROTATION` ...): a joint's rotation from its parent's, 6 numbers (the
  first two columns of ``H_parent^T H_bone``; parent -1: of ``to_rig H_bone``); the root's tilt
  (``to_rig H_bone`` with its turn about the vertical removed), 6; a joint's head offset
  ``(H_parent^T (p_bone - p_parent) - block_vec) * block_scale``, 3; the root's height
  ``(p_bone.y - block_vec[0]) * block_scale``, 1; constant (``constant[column:column+width]``:
  a feature no bone of the rig shows), ``width`` numbers.
"""

from __future__ import annotations

import numpy as np

ROTATION, ROOT_TILT, OFFSET, HEIGHT, CONSTANT = 0, 1, 2, 3, 4


def load_layout(path) -> dict:
    """The layout arrays of ``NAME.host.npz`` (``kind`` as a str)."""
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    out["kind"] = str(out["kind"])
    return out


def rigid(m):
    """(R [3,3] with the uniform scale divided out, t [3]) of a 4x4 bone matrix."""
    r = m[:3, :3]
    s = np.sqrt(r[0, 0] * r[0, 0] + r[1, 0] * r[1, 0] + r[2, 0] * r[2, 0])
    return r / s, m[:3, 3]


def proxy_step(layout: dict, bones) -> dict:
    """The proxy model's per-frame inputs (module docstring) from ``bones`` [J,4,4]."""
    bones = np.asarray(bones, np.float64)
    ibm = layout["inverse_bind"]
    to_rig = layout["to_rig"]
    root = int(layout["root"])
    J = len(bones)
    a = [bones[j] @ ibm[j] for j in range(J)]             # skinning matrices, glTF frame
    rr, tr = a[root][:3, :3], a[root][:3, 3]
    inv_r = rr.T / (rr[0] @ rr[0])                        # inverse of the (rigid) root matrix
    rows = np.zeros((J, 3, 4))
    for j in range(J):
        r = inv_r @ a[j][:3, :3]                          # A_root^-1 A_j ...
        t = inv_r @ (a[j][:3, 3] - tr)
        rows[j, :, :3] = to_rig @ r @ to_rig.T            # ... in the rig's Z-up frame
        rows[j, :, 3] = to_rig @ t
    S = len(layout["sphere_bone"])
    spheres = np.zeros((S, 4))
    for s in range(S):
        m = rows[int(layout["sphere_bone"][s])]
        spheres[s, :3] = m[:, :3] @ layout["sphere_center"][s] + m[:, 3]
        spheres[s, 3] = layout["sphere_radius"][s] * layout["sphere_radius"][s]
    return {"skin_inputs": rows.reshape(-1).astype(np.float32), "ao_bones": rows.reshape(3 * J, 4).astype(np.float32),
            "ao_spheres": spheres.astype(np.float32)}


def without_heading(g):
    """``R_z(-yaw) @ g``: a rotation [3,3] with its twist about +Z removed (swing-twist; the
    quaternion (w, z) parts from the trace and diagonal, the larger one taken positive)."""
    w2 = max(0.0, 1.0 + g[0, 0] + g[1, 1] + g[2, 2]) / 4.0
    z2 = max(0.0, 1.0 - g[0, 0] - g[1, 1] + g[2, 2]) / 4.0
    wz = (g[1, 0] - g[0, 1]) / 4.0
    if w2 >= z2:
        w = np.sqrt(w2)
        z = wz / np.sqrt(max(w2, 1e-300))
    else:
        z = np.sqrt(z2)
        w = wz / np.sqrt(max(z2, 1e-300))
    yaw = 2.0 * np.arctan2(z, w)
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])    # R_z(-yaw)
    return rz @ g


def pose_features(layout: dict, bones) -> np.ndarray:
    """[P] float32: the model's pose features of ``bones`` [J,4,4] (module docstring's blocks)."""
    bones = np.asarray(bones, np.float64)
    frames, to_rig = layout["frames"], layout["to_rig"]
    h, p = [], []
    for j in range(len(bones)):
        u, t = rigid(bones[j])
        h.append(u @ frames[j])
        p.append(t)
    x = np.array(layout["constant"], np.float64)
    for (kind, b, a, col, width), vec, scale in zip(layout["blocks"], layout["block_vec"], layout["block_scale"]):
        if kind == ROTATION or kind == ROOT_TILT:
            if kind == ROOT_TILT:
                r = without_heading(to_rig @ h[b])
            elif a < 0:
                r = to_rig @ h[b]
            else:
                r = h[a].T @ h[b]
            x[col:col + 6] = [r[0, 0], r[1, 0], r[2, 0], r[0, 1], r[1, 1], r[2, 1]]
        elif kind == OFFSET:
            x[col:col + 3] = (h[a].T @ (p[b] - p[a]) - vec) * scale
        elif kind == HEIGHT:
            x[col] = (p[b][1] - vec[0]) * scale
    return x.astype(np.float32)


def blend(layout: dict, x) -> dict:
    """The clustered model's uniforms for pose features ``x`` [P] (aomitsuba.model.blending):
    per region, the standardized pose's distances to the K clusters (in cluster radii), the m
    nearest (ties: lower index first), their weights ``phi((d_k - d_1) / b)`` normalized, and
    the reduced coordinates clipped to the training range."""
    R, K, P = layout["centers"].shape
    D = layout["pca_components"].shape[2]
    m = min(int(layout["n_blend"]), K)
    x = np.asarray(x, np.float64)
    idx = np.zeros(R * m, np.int32)
    wts = np.zeros(R * m, np.float32)
    ys = np.zeros(R * m * D, np.float32)
    for r in range(R):
        z = (x - layout["feature_mean"][r]) / layout["feature_scale"][r]
        d = np.zeros(K)
        for k in range(K):
            e = z - layout["centers"][r, k]
            d[k] = np.sqrt(e @ e) / layout["cluster_scale"][r, k]
        order = []                                  # the m + 1 nearest, stable
        for _ in range(min(m + 1, K)):
            best = -1
            for k in range(K):
                if k not in order and (best < 0 or d[k] < d[best]):
                    best = k
            order.append(best)
        nxt = d[order[m]] if K > m else np.inf
        b = max(min(nxt - d[order[0]], 1.0), 1e-12)
        phi = np.zeros(m)
        for i in range(m):
            q = (d[order[i]] - d[order[0]]) / b
            phi[i] = (1.0 - q * q) ** 2 if q < 1.0 else 0.0
        for i in range(m):
            k = order[i]
            idx[r * m + i] = k
            wts[r * m + i] = phi[i] / phi.sum()
            y = layout["pca_components"][r, k] @ (z - layout["pca_mean"][r, k])
            y = np.minimum(np.maximum(y, layout["y_lo"][r, k]), layout["y_hi"][r, k])
            ys[(r * m + i) * D:(r * m + i + 1) * D] = y
    return {"ao_cluster": idx, "ao_weight": wts, "ao_y": ys}


def clustered_step(layout: dict, bones) -> dict:
    """The clustered model's per-frame inputs: ``features`` and the uniforms of :func:`blend`."""
    x = pose_features(layout, bones)
    return {"features": x, **blend(layout, x)}


def step(layout: dict, bones) -> dict:
    """:func:`proxy_step` or :func:`clustered_step`, by ``layout["kind"]``."""
    return proxy_step(layout, bones) if layout["kind"] == "proxy" else clustered_step(layout, bones)
