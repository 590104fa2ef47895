"""A user's skinned glTF 2.0 character (``.glb`` or ``.gltf``): the file's skins merged and welded
into one :class:`~aomitsuba.character.Character` (the file itself is read by :mod:`.gltf_file`).

``load_gltf("model.glb")`` (``"model.glb#SCENE"``: a scene by index or name, needed when the file
has more than one) gives a :class:`~aomitsuba.character.Character`:

- Every triangle primitive of every mesh node of the scene is merged into one skin surface, in
  world space at the file's rest pose (the nodes' own TRS), metres, converted from glTF's Y up to
  the project's Z up, ``(x, y, z)_gltf -> (x, -z, y)`` (glTF's front +Z becomes -Y).
- Skinned primitives: ``v = sum_j w_j M_j IBM_j v_local`` (``M_j`` the joint node's world matrix,
  ``IBM_j`` the skin's inverse bind matrix; the mesh node's own transform is ignored, as the spec
  says). Meshes without a skin that hang under a joint node are skinned rigidly (weight 1) to
  their nearest joint ancestor; meshes under no joint are left out (and the loader says so).
- Weights (``JOINTS_n``/``WEIGHTS_n``) are normalized to sum 1 per vertex, as three.js does;
  the loader says so once when some did not. Negative weights are refused (glTF forbids them),
  and so is a joint that vertices are weighted to whose inverse bind matrix is singular or not
  affine (:func:`bad_inverse_bind`; non-finite matrices are refused as every non-finite float
  accessor is). Such a matrix on a joint no vertex is weighted to changes nothing and is let be.
- Vertices that coincide (within ``1e-6`` of the rest bounding-box diagonal) and carry the same
  weights are welded, so UV and normal seams, and primitives that meet, do not leak light;
  faces that collapse are dropped. ``source_indices[v]`` is the welded vertex's first source
  vertex in the merged order (:func:`read_gltf`'s :class:`Layout` gives every source vertex's
  welded index).
- Skeleton: the skins' joints (union, by node), each joint's parent its nearest joint ancestor.
  Rest frame ``Rest_j``: the rotation of its world matrix at rest (scale divided out; a
  non-uniform scale is refused) and its origin as the head; the tail lies along the frame's +Y
  (glTF exporters point bones along +Y) at the distance of the farthest child joint along it.
  ``tpose`` (:func:`load_gltf`): identity for a rig at rest in a T-pose, else the A-pose's
  limbs turned onto the T-pose (:func:`~aomitsuba.character.humanoid.rest_tpose`); canonical
  motions start from it, the file's own animations from the rest pose.

Morph targets are not applied (AO is baked on the base mesh). Animations are sampled by
:mod:`.gltf_anim` (used by :mod:`aomitsuba.motion.gltf` and a character TOML's ``tpose``).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AomitsubaError, Note, file_error
from . import Character
from .gltf_anim import tpose_from_frame
from .gltf_file import Y_UP_TO_Z_UP, Y_UP_TO_Z_UP4, GltfFile, split_spec, world_matrices
from .humanoid import rest_tpose
from .rig_names import CMU_JOINTS
from .skeleton import Skeleton

WELD_TOL = 1e-6      # of the rest bounding-box diagonal
WEIGHT_TOL = 1e-4    # welded vertices must agree on every weight to this
SINGULAR_TOL = 1e-6  # an inverse bind matrix whose 3x3 part has s_min <= this * s_max is singular
AFFINE_TOL = 1e-3    # its bottom row must be (0, 0, 0, 1) to this (exporters leave ~1e-7 of noise)


@dataclass
class Layout:
    """Where the merged skin came from: per primitive ``(node, mesh, primitive, count)`` in merged
    order, and ``welded`` [N] (N = all source vertices) each source vertex's welded index."""

    primitives: list
    welded: np.ndarray
    joints: list        # joint node indices, in skeleton order


def rigid_frame(m: np.ndarray, where: str) -> np.ndarray:
    """[4,4] rigid part of a similarity transform [4,4] (uniform scale divided out)."""
    lin = m[:3, :3]
    scale = np.linalg.norm(lin, axis=0)
    if not np.allclose(scale, scale.mean(), rtol=1e-3):
        raise AomitsubaError(f"{where} has a non-uniform scale {np.round(scale, 6).tolist()}; "
                             "aomitsuba skins rigid bone frames only")
    u, _, vt = np.linalg.svd(lin / scale.mean())
    out = np.eye(4)
    out[:3, :3] = u @ vt if np.linalg.det(u @ vt) > 0 else lin / scale.mean()
    out[:3, 3] = m[:3, 3]
    return out


def _skeleton(f: GltfFile, roots, world: dict) -> tuple[Skeleton, list[int]]:
    """The skins' joints (used by the scene's mesh nodes) as a Skeleton in Z-up, and their nodes."""
    parents = f.parents()
    used = [n for n in world if f.doc.nodes[n].mesh is not None and f.doc.nodes[n].skin is not None]
    joint_set = {j for n in used for j in f.doc.skins[f.doc.nodes[n].skin].joints}
    order = []  # depth-first from the roots: every parent before its children
    stack = list(reversed(roots))
    while stack:
        n = stack.pop()
        if n in joint_set:
            order.append(n)
        stack.extend(reversed(f.doc.nodes[n].children or []))
    missing = joint_set - set(order)
    if missing:
        raise file_error(f.path, f"joint node {sorted(missing)[0]} is not in the scene")
    index = {n: i for i, n in enumerate(order)}

    def joint_parent(n):
        p = parents.get(n)
        while p is not None and p not in index:
            p = parents.get(p)
        return -1 if p is None else index[p]

    par = np.array([joint_parent(n) for n in order], np.int64)
    names = [f.doc.nodes[n].name or f"joint{n}" for n in order]
    dup = {x for x in names if names.count(x) > 1}
    names = [f"{x}#{n}" if x in dup else x for x, n in zip(names, order)]
    rest = np.stack([Y_UP_TO_Z_UP4 @ rigid_frame(world[n], f"{f.path}: joint {names[i]!r}")
                     for i, n in enumerate(order)])
    heads = rest[:, :3, 3]
    length = np.zeros(len(order))
    for j in range(len(order)):
        kids = np.flatnonzero(par == j)
        along = (heads[kids] - heads[j]) @ rest[j, :3, 1] if len(kids) else np.zeros(0)
        length[j] = along.max() if len(along) and along.max() > 0 else 0.0
    for j in range(len(order)):  # leaves: half the parent's length (or 1 cm)
        if length[j] <= 0:
            length[j] = 0.5 * length[par[j]] if par[j] >= 0 and length[par[j]] > 0 else 0.01
    tails = heads + rest[:, :3, 1] * length[:, None]
    return Skeleton(tuple(names), par, heads, tails, rest[:, :3, :3]), order


def bad_inverse_bind(ibm: np.ndarray) -> list:
    """Per inverse bind matrix [Js,4,4]: why it is invalid (glTF 2.0: the inverse of an affine
    bind transform), or None: a bottom row other than (0, 0, 0, 1), or a singular 3x3 part
    (a joint that would collapse its vertices to a plane, a line or a point)."""
    row = np.abs(ibm[:, 3, :] - [0, 0, 0, 1]).max(1)
    s = np.linalg.svd(ibm[:, :3, :3], compute_uv=False)
    return [f"is not affine (bottom row {np.round(m[3], 6).tolist()})" if r > AFFINE_TOL else
            "is singular (it cannot invert a bind transform)" if not sv[-1] > SINGULAR_TOL * sv[0] else None
            for m, r, sv in zip(ibm, row, s)]


def _primitives(f: GltfFile, world: dict, joint_index: dict):
    """Per triangle primitive of the scene: (node, mesh, prim, positions [n,3] world Y-up,
    weights [n,J], faces [t,3] local). Also the nodes left out."""
    parents = f.parents()
    J = len(joint_index)
    out, skipped = [], []
    for node in world:
        nd = f.doc.nodes[node]
        if nd.mesh is None:
            continue
        owner = None
        if nd.skin is None:
            p = parents.get(node)
            while p is not None and p not in joint_index:
                p = parents.get(p)
            if p is None:
                skipped.append(nd.name or str(node))
                continue
            owner = joint_index[p]
        for k, prim in enumerate(f.doc.meshes[nd.mesh].primitives):
            if prim.mode not in (None, 4):
                skipped.append(f"{nd.name or node} primitive {k} (mode {prim.mode}, not triangles)")
                continue
            pos = f.accessor(prim.attributes.POSITION)
            n = len(pos)
            faces = (np.arange(n) if prim.indices is None else f.accessor(prim.indices).ravel()).reshape(-1, 3)
            w = np.zeros((n, J))
            if owner is not None:
                w[:, owner] = 1.0
                v = pos @ world[node][:3, :3].T + world[node][:3, 3]
            else:
                skin = f.doc.skins[nd.skin]
                nodes = np.array([joint_index[j] for j in skin.joints])
                ibm = (f.accessor(skin.inverseBindMatrices) if skin.inverseBindMatrices is not None
                       else np.tile(np.eye(4), (len(nodes), 1, 1)))
                s, used = 0, np.zeros(len(nodes), bool)
                while getattr(prim.attributes, f"JOINTS_{s}", None) is not None:
                    jj = f.accessor(getattr(prim.attributes, f"JOINTS_{s}"))
                    ww = f.accessor(getattr(prim.attributes, f"WEIGHTS_{s}"))
                    if jj.max(initial=0) >= len(nodes):
                        raise file_error(f.path, f"mesh {nd.mesh} JOINTS_{s} names joint {jj.max()} "
                                                 f"of a skin with {len(nodes)}")
                    if (ww < 0).any():   # glTF 2.0: ACCESSOR_WEIGHTS_NEGATIVE, an error
                        raise file_error(f.path, f"mesh {nd.mesh} primitive {k} WEIGHTS_{s} holds "
                                                 f"{int((ww < 0).sum())} negative weights (down to "
                                                 f"{ww.min():.3g}); glTF requires weights >= 0")
                    np.add.at(w, (np.arange(n)[:, None], nodes[jj]), ww)
                    used[np.unique(jj[ww > 0])] = True
                    s += 1
                if s == 0:
                    raise file_error(f.path, f"mesh {nd.mesh} of skinned node {nd.name or node!r} "
                                             "has no JOINTS_0/WEIGHTS_0")
                total = w.sum(1, keepdims=True)
                if (total <= 0).any():
                    raise file_error(f.path, f"mesh {nd.mesh}: {int((total <= 0).sum())} vertices "
                                             "have no skin weight")
                for i, why in enumerate(bad_inverse_bind(ibm)):   # unused joints' matrices do nothing
                    if why and used[i]:
                        raise file_error(f.path, f"skin {nd.skin}: the inverse bind matrix of joint {i} "
                                                 f"({f.doc.nodes[skin.joints[i]].name or skin.joints[i]!r}) "
                                                 f"{why}; mesh {nd.mesh} is weighted to it")
                mats = np.stack([world[j] for j in skin.joints]) @ ibm       # [Js,4,4]
                full = np.zeros((J, 4, 4))
                full[nodes] = mats
                blend = np.einsum("vj,jab->vab", w / total, full)
                v = np.einsum("vab,vb->va", blend[:, :3, :3], pos) + blend[:, :3, 3]
            out.append((node, nd.mesh, k, v, w, faces))
    return out, skipped


def weld(vertices: np.ndarray, weights: np.ndarray, tol: float) -> np.ndarray:
    """[N] welded index of each vertex: vertices within ``tol`` (grid-rounded) whose weights agree
    to :data:`WEIGHT_TOL` share one index; indices in order of first appearance."""
    key = np.round(vertices / tol).astype(np.int64)
    wkey = np.round(weights / WEIGHT_TOL).astype(np.int64)
    _, first, inverse = np.unique(np.concatenate([key, wkey], 1), axis=0, return_index=True,
                                  return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(first)            # renumber by first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse]


def read_gltf(spec) -> tuple[Character, Layout]:
    """The character of a glTF file (see the module docstring) and where its vertices came from."""
    path, scene = split_spec(spec)
    f = GltfFile(path)
    roots = f.scene_roots(scene)
    world = world_matrices(f, roots)
    if not any(f.doc.nodes[n].skin is not None and f.doc.nodes[n].mesh is not None for n in world):
        raise file_error(path, "has no skinned mesh (no node with both a mesh and a skin)")
    skel, order = _skeleton(f, roots, world)
    prims, skipped = _primitives(f, world, {n: i for i, n in enumerate(order)})
    if skipped:
        warnings.warn(f"{path}: left out (not skinned, under no joint, or not triangles): "
                      f"{', '.join(skipped)}", Note, stacklevel=2)
    verts = np.concatenate([p[3] for p in prims]) @ Y_UP_TO_Z_UP.T
    weights = np.concatenate([p[4] for p in prims])
    sums = weights.sum(1)
    if np.abs(sums - 1).max() > 1e-3:
        warnings.warn(f"{path}: skin weights of {int((np.abs(sums - 1) > 1e-3).sum())} vertices sum to "
                      f"{sums.min():.3g}..{sums.max():.3g}; normalized to 1", Note, stacklevel=2)
    weights = weights / sums[:, None]
    offsets = np.cumsum([0] + [len(p[3]) for p in prims])
    faces = np.concatenate([p[5] + o for p, o in zip(prims, offsets)])
    if faces.size and (faces.max() >= len(verts) or faces.min() < 0):
        raise file_error(path, "a primitive's indices point past its vertices")
    diag = float(np.linalg.norm(verts.max(0) - verts.min(0)))
    welded = weld(verts, weights, WELD_TOL * max(diag, 1e-12))
    n = int(welded.max()) + 1
    first = np.full(n, len(welded))
    np.minimum.at(first, welded, np.arange(len(welded)))
    faces = welded[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    name = str(spec)
    ch = Character(name, verts[first], faces.astype(np.int32), skel, weights[first].astype(np.float32),
                   np.tile(np.eye(3), (len(skel), 1, 1)), first.astype(np.int64))
    layout = Layout([(p[0], p[1], p[2], len(p[3])) for p in prims], welded, order)
    return ch, layout


def load_gltf(spec) -> Character:
    """:func:`read_gltf`'s character, its ``tpose`` the T-pose of its recognised rig
    (:func:`~aomitsuba.character.humanoid.rest_tpose`: an A-pose's limbs brought onto the T-pose)."""
    ch = read_gltf(spec)[0]
    return dataclasses.replace(ch, tpose=rest_tpose(ch.skeleton, ch.humanoid))


def load_gltf_file(toml_path, spec: dict) -> Character:
    """A glTF character described by a character TOML file (``--character robot.toml``):
    ``gltf`` (path relative to the TOML file, ``#SCENE`` allowed), optional ``tpose``
    (``"ANIMATION:KEY"``: the pose at that animation's KEY-th keyframe is the T-pose that
    canonical motions start from; default the rest pose) and ``[joint_map]`` (bone ->
    canonical CMU joint, for canonical motions). Named after the TOML path."""
    toml_path = Path(toml_path)
    unknown = set(spec) - {"gltf", "tpose", "joint_map"}
    if unknown:
        raise file_error(toml_path, f"unknown key {sorted(unknown)[0]!r} (a glTF character takes "
                                    "gltf, tpose, joint_map)")
    if not isinstance(spec["gltf"], str):
        raise file_error(toml_path, "gltf must be a path string")
    gpath, scene = split_spec(spec["gltf"])
    source = str(toml_path.parent / gpath) + (f"#{scene}" if scene is not None else "")
    ch, layout = read_gltf(source)
    jm = spec.get("joint_map")
    if jm is not None:
        if not isinstance(jm, dict) or not all(isinstance(v, str) for v in jm.values()):
            raise file_error(toml_path, "joint_map must be a table of bone = \"CanonicalJoint\"")
        bad = [k for k in jm if k not in ch.skeleton.names]
        if bad:
            raise file_error(toml_path, f"joint_map: {bad[0]!r} is not a bone of {gpath}")
        bad = sorted(set(jm.values()) - set(CMU_JOINTS))
        if bad:
            raise file_error(toml_path, f"joint_map names {bad[0]!r}, which is not a canonical (CMU) joint")
    ch = dataclasses.replace(ch, joint_map=dict(jm) if jm else None)
    tpose = rest_tpose(ch.skeleton, ch.humanoid)
    if "tpose" in spec:
        anim, _, key = str(spec["tpose"]).rpartition(":")
        if not anim or not key.isdigit():
            raise file_error(toml_path, f"tpose must be \"ANIMATION:KEY\", got {spec['tpose']!r}")
        f = GltfFile(split_spec(source)[0])
        tpose = tpose_from_frame(f, f.scene_roots(scene), ch.skeleton, layout.joints, anim, int(key))
    return dataclasses.replace(ch, name=str(toml_path), tpose=tpose)
