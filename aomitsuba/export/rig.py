"""A character's skin and skeleton as a skinned glTF 2.0 file with no AO model: the character as
another tool would hand it over (renamed bones, another rest pose, centimetres under a scaled
armature), for checking that a user's file loads as the character it came from.

``rig_glb_bytes(character, names, pose, unit_scale, extra_bones, merge)``:

- ``pose`` [J,3,3] (rig-local rotations, e.g. ``character.tpose``) is baked in as the file's
  rest (bind) pose: the skin posed by it (linear blend skinning) is the mesh, the posed bone
  frames the joints' rest transforms;
- ``names`` {bone: new name} renames bones (unnamed ones keep theirs);
- ``unit_scale``: joints and vertices written in units of ``unit_scale`` metres under a root
  node ``Armature`` scaled by ``unit_scale`` (0.01: centimetres, as Mixamo's files are), so
  what loads is metres again;
- ``extra_bones`` [(name, parent name, offset [3] m in Z up)]: joints with no skin weight added
  below a bone (end bones, helpers), as many rigs carry them;
- ``merge`` (bone names): bones folded into their parent, as a rig with fewer bones has them (a
  hand with no palm bone): their skin weight goes to the nearest kept ancestor, their children
  hang from it, and the mesh is the same.

One primitive: POSITION, NORMAL, JOINTS_0/WEIGHTS_0 (the 4 largest influences, renormalized),
triangle indices; glTF is Y up, the file turned as :mod:`.gltf` turns it.
"""

from __future__ import annotations

import numpy as np
import pygltflib as g

from ..character.kinematics import forward_kinematics, skinning_matrices
from ..character.skinning import lbs_numpy, top_influences, vertex_normals
from ..errors import AomitsubaError
from ..motion.rotation import matrix_quaternion
from .gltf import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT, UBYTE, UINT, USHORT, Z_UP_TO_Y_UP, Blob


def rig_glb_bytes(character, names: dict | None = None, pose: np.ndarray | None = None,
                  unit_scale: float = 1.0, extra_bones=(), merge=()) -> bytes:
    """The ``.glb`` of ``character`` (see the module docstring)."""
    sk = character.skeleton
    J = len(sk)
    if not unit_scale > 0:
        raise AomitsubaError(f"unit_scale must be positive, got {unit_scale!r}")
    rot = np.tile(np.eye(3), (1, J, 1, 1)) if pose is None else np.asarray(pose, np.float64)[None]
    G = forward_kinematics(sk, rot)[0]                                         # [J,4,4] posed frames
    verts = lbs_numpy(character.vertices, character.weights, skinning_matrices(sk, G[None]))[0]
    names = dict(names or {})
    kept = _kept(sk, merge)                                    # [J] nearest kept ancestor-or-self
    weights_in = rig_weights(character, merge)
    order = [j for j in range(J) if kept[j] == j]
    new = {j: k for k, j in enumerate(order)}
    bone_names = [names.get(sk.names[j], sk.names[j]) for j in order]
    parents = [-1 if sk.parents[j] < 0 else new[kept[sk.parents[j]]] for j in order]
    worlds = [G[j] for j in order]
    weights_in = weights_in[:, order]
    for name, parent, offset in extra_bones:
        p = bone_names.index(names.get(parent, parent))
        m = worlds[p].copy()
        m[:3, 3] = m[:3, 3] + np.asarray(offset, np.float64)
        bone_names.append(name)
        parents.append(p)
        worlds.append(m)
    c4 = np.eye(4)
    c4[:3, :3] = Z_UP_TO_Y_UP
    world = np.stack([c4 @ m for m in worlds])                                  # Y up, metres
    arm = np.diag([unit_scale, unit_scale, unit_scale, 1.0])

    gl = g.GLTF2(asset=g.Asset(version="2.0", generator="aomitsuba rig"))
    blob = Blob(gl)
    pos = ((verts @ Z_UP_TO_Y_UP.T) / unit_scale).astype(np.float32)
    nrm = vertex_normals(verts[None].astype(np.float32), character.faces)[0].astype(np.float64)
    nrm[np.linalg.norm(nrm, axis=1) < 0.5] = (0, 0, 1)
    nrm = (nrm @ Z_UP_TO_Y_UP.T).astype(np.float32)
    joints, weights = top_influences(weights_in, 4)                            # at most 4 nonzero
    joints = np.pad(joints, ((0, 0), (0, 4 - joints.shape[1])))
    weights = np.pad(weights, ((0, 0), (0, 4 - weights.shape[1])))
    weights = (weights / weights.sum(1, keepdims=True)).astype(np.float32)
    n = len(bone_names)
    jtype, jdtype = (UBYTE, np.uint8) if n <= 256 else (USHORT, np.uint16)
    idx_dtype, idx_type = (np.uint16, USHORT) if len(pos) < 65535 else (np.uint32, UINT)
    attrs = g.Attributes(POSITION=blob.accessor(pos, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True),
                         NORMAL=blob.accessor(nrm, FLOAT, "VEC3", ARRAY_BUFFER),
                         JOINTS_0=blob.accessor(joints.astype(jdtype), jtype, "VEC4", ARRAY_BUFFER),
                         WEIGHTS_0=blob.accessor(weights, FLOAT, "VEC4", ARRAY_BUFFER))
    faces = np.asarray(character.faces).astype(idx_dtype).reshape(-1)
    prim = g.Primitive(attributes=attrs, mode=4,
                       indices=blob.accessor(faces, idx_type, "SCALAR", ELEMENT_ARRAY_BUFFER))
    gl.meshes.append(g.Mesh(name=character.name, primitives=[prim]))
    # nodes: 0 the armature, 1..n the joints, n+1 the skinned mesh
    children = [[k + 1 for k in range(n) if parents[k] == j] for j in range(n)]
    roots = [j + 1 for j in range(n) if parents[j] < 0]
    gl.nodes.append(g.Node(name="Armature", scale=[float(unit_scale)] * 3, children=roots))
    for j in range(n):
        # the armature's scale applies below it: joint j's world matrix is world[j] @ S
        local = world[j].copy() if parents[j] < 0 else np.linalg.solve(world[parents[j]], world[j])
        local[:3, 3] /= unit_scale
        gl.nodes.append(g.Node(name=bone_names[j], translation=[float(v) for v in local[:3, 3]],
                               rotation=[float(v) for v in matrix_quaternion(local[:3, :3])],
                               children=children[j] or None))
    ibm = np.stack([np.linalg.inv(w @ arm) @ arm for w in world])               # M_j IBM_j (v / s) = v
    ibm = ibm.transpose(0, 2, 1).astype(np.float32)                              # column-major
    gl.skins.append(g.Skin(name="skeleton", joints=list(range(1, n + 1)), skeleton=0,
                           inverseBindMatrices=blob.accessor(ibm, FLOAT, "MAT4", None)))
    gl.nodes.append(g.Node(name=character.name, mesh=0, skin=0))
    gl.scenes.append(g.Scene(nodes=[0, n + 1]))
    gl.scene = 0
    gl.buffers.append(g.Buffer(byteLength=len(blob.data)))
    gl.set_binary_blob(bytes(blob.data))
    return b"".join(gl.save_to_bytes())


def rig_weights(character, merge=()) -> np.ndarray:
    """[V,J] float64 the skin weights :func:`rig_glb_bytes` writes, in ``character``'s joint
    order: each ``merge`` bone's weight added to its nearest kept ancestor (its column zero),
    then the 4 largest per vertex, normalized to sum 1 (glTF's JOINTS_0/WEIGHTS_0). Posing
    ``character`` with these weights is what posing the written file gives."""
    w = np.array(character.weights, np.float64)
    kept = _kept(character.skeleton, merge)
    for j, k in enumerate(kept):
        if k != j:
            w[:, k] += w[:, j]
            w[:, j] = 0.0
    idx, top = top_influences(w, 4)
    out = np.zeros_like(w)
    np.add.at(out, (np.arange(len(w))[:, None], idx), top)
    return out / out.sum(1, keepdims=True)


def _kept(sk, merge) -> list[int]:
    """[J] each bone's nearest ancestor-or-self not in ``merge`` (-1: none, a merged root)."""
    merge = set(merge)
    unknown = merge - set(sk.names)
    if unknown:
        raise AomitsubaError(f"merge: no bones named {sorted(unknown)}")
    out = []
    for j, name in enumerate(sk.names):
        k = j
        while k >= 0 and sk.names[k] in merge:
            k = sk.parents[k]
        out.append(k)
    if any(k < 0 for k in out):
        raise AomitsubaError("merge: a root bone cannot be merged")
    return out
