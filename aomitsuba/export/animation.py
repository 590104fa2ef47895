"""A motion as a glTF animation of the exported skin (:mod:`.gltf`), plus per-frame AO data.

:func:`character_animation` turns a posed skeleton (the character stage's
:func:`~aomitsuba.character.kinematics.forward_kinematics` of rig-local rotations and the root
translation, F frames) into the glTF node transforms of the bones :func:`.gltf.glb_bytes`
writes: glTF is Y up, so each bone's world matrix is ``W_j = C G_j`` (``C``: ``(x,y,z) ->
(x,z,-y)``, as for the rest mesh), its node's local transform ``W_parent^-1 W_j``. The
channels are every bone's ``rotation``, the roots' ``translation`` and, for a motion whose
joints translate (a glTF character's own animations, ``local_translations``), the
``translation`` of every bone that moves off its rest offset (the others keep the rest
offset :func:`.gltf.glb_bytes` writes); keyframe i at ``i / fps`` seconds, ``LINEAR`` (spherical for the
rotations): any glTF viewer plays the motion, and at the keyframes it gives exactly the
posed skin (``joint_matrices`` reads it back the way a viewer does).

Per-frame AO data (``frame_data``: name -> [F, ...] float32/int32, e.g. the clustered
model's ``ao_cluster``/``ao_weight``/``ao_y`` uniforms or the proxy model's sphere centres)
go into ``animations[0].extras["aomitsuba"]["frames"]``, each ``{"bufferView", "dtype",
"shape"}`` like the model arrays of :mod:`.gltf`: the uniforms of keyframe i are row i, so
the same file carries what a shader needs to play its AO with the motion.

:meth:`Animation.write` is the hook :func:`.gltf.glb_bytes` calls (``animation=``); without
one the ``.glb`` is byte-for-byte what it was.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pygltflib as g

from ..character.gltf_file import Z_UP_TO_Y_UP
from ..character.kinematics import forward_kinematics
from ..character.kinematics import quat_matrix as rotation_matrices  # [...,4] (x, y, z, w) -> [...,3,3]
from ..character.skinning import top_influences
from ..errors import AomitsubaError
from ..motion.rotation import matrix_quaternion

FLOAT = 5126


def _c4() -> np.ndarray:
    c4 = np.eye(4)
    c4[:3, :3] = Z_UP_TO_Y_UP
    return c4


def quaternions(r: np.ndarray) -> np.ndarray:
    """[...,4] unit quaternions (x, y, z, w), glTF's order, of rotation matrices [...,3,3]."""
    return matrix_quaternion(r)


@dataclass
class Animation:
    """One glTF animation of the skeleton's J bone nodes (nodes 0..J-1 of :func:`.gltf.glb_bytes`).

    Attributes:
        fps: keyframes per second (keyframe i at ``i / fps``).
        rotations: [F,J,4] f32 local rotation (x, y, z, w) of every bone node, sign-continuous.
        translations: {root bone: [F,3] f32 local translation}.
        frame_data: name -> [F,...] per-keyframe arrays for ``extras`` (see the module docstring).
        info: JSON fields written next to them (e.g. the model kind, what each array is).
    """

    fps: float
    rotations: np.ndarray
    translations: dict[int, np.ndarray]
    frame_data: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    name: str = "motion"

    @property
    def n_frames(self) -> int:
        return len(self.rotations)

    def times(self) -> np.ndarray:
        return (np.arange(self.n_frames) / self.fps).astype(np.float32)

    def write(self, gl, blob) -> None:
        """Append the animation (samplers, channels, its accessors and the per-frame extras) to
        ``gl`` / ``blob`` (:class:`.gltf.Blob`); called by :func:`.gltf.glb_bytes`."""
        t = self.times()
        inp = blob.accessor(t[:, None], FLOAT, "SCALAR", None, minmax=True)
        samplers, channels = [], []
        outputs = [(j, "rotation", self.rotations[:, j], "VEC4") for j in range(self.rotations.shape[1])]
        outputs += [(j, "translation", tr, "VEC3") for j, tr in sorted(self.translations.items())]
        for node, path, values, kind in outputs:
            out = blob.accessor(np.ascontiguousarray(values, np.float32), FLOAT, kind, None)
            samplers.append(g.AnimationSampler(input=inp, output=out, interpolation="LINEAR"))
            channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                               target=g.AnimationChannelTarget(node=node, path=path)))
        described = {n: {"bufferView": blob.view(np.ascontiguousarray(a)), "dtype": str(a.dtype),
                         "shape": list(a.shape)} for n, a in self.frame_data.items()}
        extras = {"aomitsuba": {"fps": float(self.fps), "frames": described, **self.info}} \
            if self.frame_data or self.info else None
        gl.animations.append(g.Animation(name=self.name, samplers=samplers, channels=channels, extras=extras))


def world_matrices(character, local_rotations: np.ndarray, root_translation: np.ndarray,
                   local_translations: np.ndarray | None = None) -> np.ndarray:
    """[F,J,4,4] glTF (Y up) world matrices ``C G_j`` of the posed bones."""
    g = forward_kinematics(character.skeleton, local_rotations, root_translation, local_translations)
    return _c4() @ g


def character_animation(character, local_rotations: np.ndarray, root_translation: np.ndarray, fps: float,
                        frame_data: dict | None = None, info: dict | None = None,
                        local_translations: np.ndarray | None = None) -> Animation:
    """The glTF animation posing ``character`` with rig-local rotations [F,J,3,3], root
    translation [F,3] and optional bone head offsets [F,J,3] (Z up, metres; what
    :func:`aomitsuba.motion.retarget.pose` gives), keyframes at ``fps``."""
    if not fps > 0:
        raise AomitsubaError(f"animation frame rate must be positive, got {fps}")
    parents = np.asarray(character.skeleton.parents)
    w = world_matrices(character, local_rotations, root_translation, local_translations)
    local = w.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            local[:, j] = np.linalg.solve(w[:, p], w[:, j])
    q = quaternions(local[:, :, :3, :3])
    for f in range(1, len(q)):                     # shortest arcs between keyframes
        flip = (q[f] * q[f - 1]).sum(-1) < 0
        q[f, flip] *= -1
    moving = set(np.flatnonzero(parents < 0).tolist())
    if local_translations is not None:
        moving |= set(np.flatnonzero(np.abs(np.asarray(local_translations)).max((0, 2)) > 0).tolist())
    trans = {int(j): local[:, j, :3, 3].astype(np.float32) for j in sorted(moving)}
    return Animation(float(fps), q.astype(np.float32), trans, dict(frame_data or {}), dict(info or {}))


def joint_matrices(character, anim: Animation) -> np.ndarray:
    """[F,J,4,4] the bones' world matrices at the keyframes as a glTF viewer computes them
    from the file: the rest nodes of :func:`.gltf.glb_bytes` with the animated rotations and
    translations (bones without a translation channel keep their rest offset)."""
    sk = character.skeleton
    rest = _c4() @ sk.rest_matrices
    F, J = anim.n_frames, len(sk)
    out = np.empty((F, J, 4, 4))
    for j, p in enumerate(sk.parents):
        local = np.zeros((F, 4, 4))
        local[:, :3, :3] = rotation_matrices(anim.rotations[:, j])
        local[:, 3, 3] = 1
        local[:, :3, 3] = anim.translations[j] if j in anim.translations else \
            np.linalg.solve(rest[p], rest[j])[:3, 3]
        out[:, j] = local if p < 0 else out[:, p] @ local
    return out


def skin_keyframes(character, anim: Animation) -> np.ndarray:
    """[F,V,3] f32 the skinned mesh (glTF Y-up frame) at the keyframes, the way glTF skinning
    does it: ``JOINTS_0``/``WEIGHTS_0`` (the 4 largest weights, renormalized, f32) and the
    joint matrices times the inverse bind matrices."""
    joints, weights = top_influences(character.weights, 4)
    weights = (weights / weights.sum(1, keepdims=True)).astype(np.float32).astype(np.float64)
    rest = _c4() @ character.skeleton.rest_matrices
    a = joint_matrices(character, anim) @ np.linalg.inv(rest)                 # [F,J,4,4]
    pos = np.asarray(character.vertices, np.float64) @ Z_UP_TO_Y_UP.T
    blend = np.einsum("vk,fvkrc->fvrc", weights, a[:, joints])                 # [F,V,4,4]
    return (np.einsum("fvrc,vc->fvr", blend[..., :3, :3], pos) + blend[..., :3, 3]).astype(np.float32)
