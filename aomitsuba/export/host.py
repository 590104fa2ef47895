"""The layout of the per-frame host step (:mod:`.host_step`): what a model and its character
fix, so that a frame needs only the bones' matrices.

:func:`layout` builds it for any fitted model (proxy, clustered, regional and the baselines);
:func:`save_layout` writes ``NAME.host.npz`` (``export --format glsl``) and
:func:`gltf_arrays` the arrays the ``.glb`` carries for ``aomitsuba-step.js``. The step itself
is :mod:`.host_step` (dependency free, written beside the shader as ``NAME_host.py``).

Clustered models: the pose features are the ones the model was fitted on
(:func:`aomitsuba.motion.features.pose_features`), read off the rig's bones by inverting the
retargeting (:mod:`aomitsuba.motion.retarget`):

- canonical motions (CMU-named, the library's): bone b plays canonical joint k with world turn
  ``G_k = W_b T_b^T O_b^T`` (T_b its T-pose rotation, O_b the rest correction of the reference
  motion's ``rest_directions``: identity without one), so ``E_b = T_b^T O_b^T`` and the joint's
  local rotation is ``G_a^T G_k`` with a the bone of k's nearest canonical ancestor that has one.
  A canonical joint no bone plays (the procedural character's fingers) is invisible in the pose:
  its 6 features are held at the training mean (``feature_mean_`` of region 0), and a joint
  below it reads its rotation from the nearest ancestor with a bone.
- native motions (a glTF character's own joints): ``E_b = Rest_b^T``, each non-root joint's
  rotation from its parent's and its head offset ``G_p^T (h_b - h_p) - (rest_b - rest_p)`` in
  leg lengths (the motion's ``leg_length``; without one, :mod:`aomitsuba.motion.gltf`'s: half
  the rest skeleton's height).
- with a ground (P says so): the root's tilt (heading removed) and its height over the rest
  pose in leg lengths.

Which of these a model's P is, is read from the reference motion when given, else from P.
"""

from __future__ import annotations

import io
from importlib import resources

import numpy as np

from ..errors import AomitsubaError
from ..model import state as st
from ..motion import retarget
from ..motion.jointmap import CMU_JOINTS, CMU_PARENTS
from . import family
from . import host_step as hs
from .animation import joint_matrices
from .aoz import write_atomic
from .glsl import n_active

#: glTF (Y up) to aomitsuba (Z up): (x, y, z) -> (x, -z, y)
TO_RIG = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64)
#: the layout arrays the .glb carries for a clustered model (its cluster arrays are there already)
GLTF_ARRAYS = ("frames", "blocks", "block_vec", "block_scale", "constant")
#: the layout arrays the .glb carries for a proxy model (its spheres are in the model's arrays)
PROXY_GLTF_ARRAYS = ("inverse_bind", "root")


def layout(model, character, motion=None, rest_world=None) -> dict:
    """The host step's layout for ``model`` on ``character`` (module docstring); ``motion``:
    the reference motion (its kind, rest directions and leg length), optional. ``rest_world``
    [J,4,4] (proxy models): each bone's world matrix at rest in the glTF file the engine plays,
    scale included (a user's file: its joint nodes', e.g. centimetres under a 0.01 armature);
    default the rest frames :mod:`.gltf` writes, ``C @ Rest_j`` (metres, no scale). Its inverse
    is the layout's ``inverse_bind``: the skinning matrices are the bones' turns from rest."""
    base = {"bone_names": np.array(character.skeleton.names), "to_rig": TO_RIG.copy()}
    return {**base, **family.of(model).host_layout(model, character, motion, rest_world)}


def rest_frames(character) -> np.ndarray:
    """[J,4,4] the bones' rest world matrices in a glTF file's Y-up frame, as :mod:`.gltf`
    writes them (``C @ Rest_j``, C the Z-up to Y-up turn)."""
    c4 = np.eye(4)
    c4[:3, :3] = TO_RIG.T
    return c4 @ character.skeleton.rest_matrices


def proxy_layout(model, character, motion=None, rest_world=None) -> dict:
    """The proxy family's part of :func:`layout` (``motion``: unused; poses need no reference)."""
    rig, skel = model.rig_, character.skeleton
    if rig.n_joints != len(skel):
        raise AomitsubaError(f"the proxy model has {rig.n_joints} bones, character {character.name!r} {len(skel)}")
    rest = rest_frames(character) if rest_world is None else np.asarray(rest_world, np.float64)
    if rest.shape != (len(skel), 4, 4):
        raise AomitsubaError(f"rest_world must be [{len(skel)},4,4], got {list(rest.shape)}")
    return {"kind": "proxy", "inverse_bind": np.linalg.inv(rest),
            "root": np.int32(np.flatnonzero(np.asarray(skel.parents) < 0)[0]),
            "sphere_bone": rig.sphere_bone.astype(np.int32), "sphere_center": rig.sphere_center.astype(np.float64),
            "sphere_radius": rig.sphere_radius.astype(np.float64)}


def feature_kind(character, n_features: int, motion=None) -> tuple[bool, bool]:
    """(native, with_root) of a model taking ``n_features`` pose features on ``character``:
    the reference motion's kind when given, else the one whose size is ``n_features`` (both:
    canonical, unless canonical motions cannot drive the rig)."""
    skel = character.skeleton
    canon = list(motion.joints) if motion is not None and not motion.native else list(CMU_JOINTS)
    plain = 6 * (len(canon) - ("Hips" in canon))
    roots = int((np.asarray(skel.parents if motion is None or not motion.native else motion.parents) < 0).sum())
    n = (len(skel) if motion is None or not motion.native else len(motion.joints)) - roots
    per = [9, 6] if motion is None else [9 if motion.translations is not None else 6]   # with head offsets or not
    native = {**{q * n: False for q in per}, **{q * n + 7: True for q in per}}
    canonical = {plain: False, 6 * len(canon) + 1: True}
    if motion is not None:
        table = native if motion.native else canonical
        if n_features not in table:
            raise AomitsubaError(f"the model takes {n_features} pose features, the motion gives "
                                 f"{' or '.join(map(str, table))}")
        return bool(motion.native), table[n_features]
    if n_features in canonical and (n_features not in native or character.humanoid.recognised):
        return False, canonical[n_features]
    if n_features in native:
        return True, native[n_features]
    raise AomitsubaError(f"the model's {n_features} pose features are neither canonical "
                         f"({' or '.join(map(str, canonical))}) nor {character.name!r}'s own joints' "
                         f"({' or '.join(map(str, native))})")


def clustered_layout(model, character, motion=None, rest_world=None) -> dict:
    """The clustered family's part of :func:`layout`: the feature blocks of the model's pose
    features on ``character`` (``rest_world``: unused)."""
    state = st.model_state(model)
    P = int(state["feature_mean_"].shape[1])
    native, with_root = feature_kind(character, P, motion)
    skel = character.skeleton
    names = list(skel.names)
    blocks, vecs, scales = [], [], []

    def add(kind, bone, parent, col, width, vec=(0.0, 0.0, 0.0), scale=1.0):
        blocks.append((kind, bone, parent, col, width))
        vecs.append(vec)
        scales.append(scale)
        return col + width

    col = 0
    root_bone = int(np.flatnonzero(np.asarray(skel.parents) < 0)[0])
    if native:
        joints = list(motion.joints) if motion is not None else names
        parents = list(motion.parents) if motion is not None else [int(p) for p in skel.parents]
        bone = [names.index(j) if j in names else -1 for j in joints]
        frames = np.swapaxes(skel.rest_rotations, -1, -2)
        roots = [k for k, p in enumerate(parents) if p < 0]
        keep = [k for k in range(len(joints)) if k not in roots]
        leg = float(motion.leg_length) if motion is not None else (float(np.ptp(skel.heads[:, 2])) / 2 or 1.0)
        if with_root:
            col = add(hs.ROOT_TILT, bone[roots[0]], -1, col, 6) if bone[roots[0]] >= 0 else add(hs.CONSTANT, -1, -1, col, 6)
        for k in keep:
            ok = bone[k] >= 0 and bone[parents[k]] >= 0
            col = add(hs.ROTATION, bone[k], bone[parents[k]], col, 6) if ok else add(hs.CONSTANT, -1, -1, col, 6)
        if P - col - (1 if with_root else 0) == 3 * len(keep):
            for k in keep:
                b, a = bone[k], bone[parents[k]]
                if b >= 0 and a >= 0:
                    col = add(hs.OFFSET, b, a, col, 3, tuple(skel.heads[b] - skel.heads[a]), 1.0 / leg)
                else:
                    col = add(hs.CONSTANT, -1, -1, col, 3)
    else:
        retarget.check_drivable(character)                 # a rig canonical motions cannot pose: no features
        joints = list(motion.joints) if motion is not None else list(CMU_JOINTS)
        frames = np.swapaxes(retarget.tpose_rotations(character), -1, -2)
        if motion is not None:
            frames = frames @ np.swapaxes(retarget.rest_corrections(character, motion), -1, -2)
        played = {}
        for b, n in enumerate(names):
            c = retarget.canonical_name(character, n)
            if c is not None and c not in played:
                played[c] = b

        def ancestor_bone(name):
            p = CMU_PARENTS[CMU_JOINTS.index(name)]
            while p >= 0 and CMU_JOINTS[p] not in played:
                p = CMU_PARENTS[p]
            return played[CMU_JOINTS[p]] if p >= 0 else -1

        leg = retarget.leg_length(character) if with_root else 1.0
        for name in joints:
            if name == "Hips" and not with_root:
                continue
            if name not in played:
                col = add(hs.CONSTANT, -1, -1, col, 6)
            elif name == "Hips":
                col = add(hs.ROOT_TILT, played[name], -1, col, 6)
            else:
                col = add(hs.ROTATION, played[name], ancestor_bone(name), col, 6)
    if with_root:
        col = add(hs.HEIGHT, root_bone, -1, col, 1, (float(skel.heads[root_bone][2]), 0.0, 0.0), 1.0 / leg)
    if col != P:
        raise AomitsubaError(f"the host layout gives {col} pose features, the model takes {P}")
    return {"kind": "clustered", "frames": np.asarray(frames, np.float64),
            "blocks": np.array(blocks, np.int32).reshape(-1, 5), "block_vec": np.array(vecs, np.float64).reshape(-1, 3),
            "block_scale": np.array(scales, np.float64), "constant": state["feature_mean_"][0].astype(np.float64),
            "native": np.bool_(native), "with_root": np.bool_(with_root),
            "feature_mean": state["feature_mean_"], "feature_scale": state["feature_scale_"],
            "centers": state["centers_"], "cluster_scale": state["cluster_scale_"], "pca_mean": state["pca_mean_"],
            "pca_components": state["pca_components_"], "y_lo": state["y_lo_"], "y_hi": state["y_hi_"],
            "n_blend": np.int32(n_active(model))}


def save_layout(lay: dict, path) -> bytes:
    """The layout as ``.npz`` bytes (plain ``.npy`` arrays; :func:`.host_step.load_layout` reads it)."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in lay.items()})
    data = buf.getvalue()
    if path is not None:
        write_atomic(path, data)
    return data


def gltf_arrays(lay: dict) -> dict:
    """The layout's arrays a ``.glb`` carries for ``aomitsuba-step.js``: a clustered layout's
    :data:`GLTF_ARRAYS` (its cluster arrays are the model's, there already), a proxy layout's
    :data:`PROXY_GLTF_ARRAYS` (``inverse_bind`` [J,4,4] row-major, column-vector form; the
    spheres are the model's); float32 / int32."""
    names = PROXY_GLTF_ARRAYS if lay["kind"] == "proxy" else GLTF_ARRAYS
    return {n: np.ascontiguousarray(lay[n], np.int32 if n in ("blocks", "root") else np.float32) for n in names}


def host_source() -> bytes:
    """The reference step's source (:mod:`.host_step`), written beside the shader."""
    return resources.files(__package__).joinpath("host_step.py").read_bytes()


def bone_matrices(character, anim) -> np.ndarray:
    """[F,J,4,4] the bones' world matrices (glTF frame) at the keyframes of ``anim``
    (:class:`.animation.Animation`), what a glTF engine's skeleton holds there: the step's input."""
    return joint_matrices(character, anim)
