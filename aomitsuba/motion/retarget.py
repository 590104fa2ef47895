"""Retargeting: canonical motions onto a character's rig (Blender ``matrix_basis`` rotations).

A motion gives each canonical joint's global rotation relative to its zero pose,
``G_j = G_parent @ rotations[:, j]`` composed down :data:`~aomitsuba.motion.jointmap.CMU_PARENTS`
(joints absent from the motion contribute identity). Rig bone j is posed so its world
orientation is ``W_j = G_j @ O_j @ T_j``, with ``T_j`` its world rest-frame rotation in the
character's T-pose and ``O_j`` a fixed correction for a zero pose that differs from the
rig's T-pose: for the limb bones (:data:`~aomitsuba.motion.jointmap.LIMB_BONES`: thighs,
shins, upper arms, forearms), the minimal rotation taking the rig bone's T-pose direction
(head -> tail) onto the motion's ``rest_directions[j]``; identity elsewhere, and where the
direction is NaN or absent (synthetic motions). So every bone turns in world exactly as its
mocap joint does, and each limb also points exactly along its mocap bone (``W_j`` y axis =
``G_j @ rest_directions[j]``); the twist about the bone comes from the T-pose frame. Rig
bones without a canonical name follow their parent (``G_j = G_parent @ O_parent``).

Only limbs are matched because elsewhere the zero-pose directions differ by skeleton design,
not posture: on MakeHuman with a standing CMU frame, also matching the hip joints (56 deg),
fingers (30 deg) or thumbs (52 deg) stretches skin edges up to 1.5-2.3x (99.9th percentile,
against the T-pose mesh) where limbs alone give 1.34x.

Native motions (``motion.native``: a character's own joints, e.g. a glTF file's animations)
compose down ``motion.parents`` and match rig bones by their own names; ``O_j`` is identity,
their root translation is not rescaled, and their joint head offsets ``translations`` become
the rig's ``local_translations`` ``t_j = W_p^T G_p d_j``. Canonical motions find a rig bone's
canonical joint through ``character.joint_map`` (rig name -> canonical name; identity where
absent), so a glTF humanoid with its own bone names is driven by CMU-named motions.
"""

from __future__ import annotations

import numpy as np

from ..character.kinematics import forward_kinematics
from ..character.skinning import skin_local
from ..errors import AomitsubaError
from . import Motion
from .jointmap import CMU_JOINTS, CMU_PARENTS, LIMB_BONES
from .rotation import minimal_rotation


def _deltas(motion: Motion) -> tuple[tuple[str, ...], np.ndarray]:
    """(joint names, [F,J,3,3] global rotations ``G``): the motion's own joints composed down
    its ``parents`` for a native motion, else :func:`global_deltas`."""
    if not motion.native:
        return CMU_JOINTS, global_deltas(motion)
    local = np.asarray(motion.rotations, np.float64)
    out = np.empty_like(local)
    for k, p in enumerate(motion.parents):
        out[:, k] = local[:, k] if p < 0 else out[:, p] @ local[:, k]
    return motion.joints, out


def canonical_name(character, bone: str) -> str | None:
    """The canonical joint a rig bone plays (``character.humanoid``: recognised, or the
    character's ``joint_map``), None for a bone that plays none (it follows its parent)."""
    return character.humanoid.joint_map.get(bone)


def global_deltas(motion: Motion) -> np.ndarray:
    """[F,31,3,3] float64 canonical global rotations ``G`` of all CMU joints (:data:`CMU_JOINTS`)."""
    unknown = [n for n in motion.joints if n not in CMU_JOINTS]
    if unknown:
        raise AomitsubaError(f"motion {motion.source!r}: joints {', '.join(unknown)} are not "
                             "canonical (CMU MotionBuilder) joints")
    f = motion.n_frames
    local = np.broadcast_to(np.eye(3), (f, len(CMU_JOINTS), 3, 3)).copy()
    local[:, [CMU_JOINTS.index(n) for n in motion.joints]] = motion.rotations
    out = np.empty_like(local)
    for k, p in enumerate(CMU_PARENTS):
        out[:, k] = local[:, k] if p < 0 else out[:, p] @ local[:, k]
    return out


def tpose_rotations(character) -> np.ndarray:
    """[J,3,3] world rotation of each rig bone's frame in the character's T-pose."""
    return forward_kinematics(character.skeleton, character.tpose[None])[0, :, :3, :3]


def check_drivable(character) -> None:
    """AomitsubaError (one line) unless canonical motions can drive ``character``'s legs and
    arms: every :data:`~aomitsuba.character.rig_names.REQUIRED` joint has a bone, on its chain."""
    character.humanoid.require(f"character {character.name!r}")


def rest_corrections(character, motion: Motion) -> np.ndarray:
    """[J,3,3] float64 ``O_j``: per limb bone (:data:`~aomitsuba.motion.jointmap.LIMB_BONES`),
    the minimal rotation taking its T-pose direction onto the motion's rest direction of the
    same joint; identity for other bones and where either direction is undefined (no rest
    direction, bone not in the motion, zero-length bone)."""
    skel = character.skeleton
    out = np.tile(np.eye(3), (len(skel), 1, 1))
    if motion.rest_directions is None or motion.native:
        return out
    rest = dict(zip(motion.joints, np.asarray(motion.rest_directions, np.float64)))
    tpose = tpose_rotations(character)
    for b, name in enumerate(skel.names):
        name = canonical_name(character, name)
        d = rest.get(name) if name in LIMB_BONES else None
        if d is None or not np.isfinite(d).all():
            continue
        if np.linalg.norm(skel.tails[b] - skel.heads[b]) <= 0:
            continue
        out[b] = minimal_rotation(tpose[b][:, 1], d / np.linalg.norm(d))
    return out


def local_rotations(character, motion: Motion) -> np.ndarray:
    """Rig-local rotations that pose ``character`` as ``motion`` does.

    Args:
        character: a :class:`~aomitsuba.character.Character` with J bones.
        motion: F frames.
    Returns:
        [F,J,3,3] float64 ``matrix_basis`` rotations for
        :func:`~aomitsuba.character.kinematics.forward_kinematics`:
        ``R_j = (Rest_p^-1 Rest_j)^-1 @ W_p^-1 @ W_j`` (root: ``Rest_j^-1 @ W_j``).
    """
    return _pose(character, motion)[0]


def _pose(character, motion: Motion):
    """(local rotations [F,J,3,3], world rotations W [F,J,3,3], deltas G [F,J,3,3]) of the rig."""
    skel = character.skeleton
    names, g_all = _deltas(motion)
    index = {n: k for k, n in enumerate(names)}
    if motion.native:   # deltas from the rest pose, whatever T-pose canonical motions use
        tpose = np.asarray(skel.rest_rotations, np.float64)
    else:
        check_drivable(character)
        tpose = tpose_rotations(character)
    offset = rest_corrections(character, motion)
    rest = skel.rest_rotations
    f, j = motion.n_frames, len(skel)
    world = np.empty((f, j, 3, 3))
    deltas = np.empty((f, j, 3, 3))
    out = np.empty((f, j, 3, 3))
    for b, p in enumerate(skel.parents):
        name = skel.names[b] if motion.native else canonical_name(character, skel.names[b])
        if name in index:
            g = g_all[:, index[name]] @ offset[b]
        else:  # not a joint of the motion: keep its T-pose offset from the parent
            g = world[:, p] @ tpose[p].T if p >= 0 else np.broadcast_to(np.eye(3), (f, 3, 3))
        deltas[:, b] = g
        world[:, b] = g @ tpose[b]
        if p < 0:
            out[:, b] = rest[b].T @ world[:, b]
        else:
            out[:, b] = (rest[b].T @ rest[p]) @ np.swapaxes(world[:, p], -1, -2) @ world[:, b]
    return out, world, deltas


def local_translations(character, motion: Motion, world=None, deltas=None) -> np.ndarray | None:
    """[F,J,3] float64 rig head offsets ``t_j = W_p^T G_p d_j`` of a native motion with
    ``translations`` (None otherwise): bone j's head at ``head_p + G_p (rest offset + d_j)``."""
    if motion.translations is None:
        return None
    if world is None:
        _, world, deltas = _pose(character, motion)
    skel = character.skeleton
    index = {n: k for k, n in enumerate(motion.joints)}
    d = np.asarray(motion.translations, np.float64)
    out = np.zeros((motion.n_frames, len(skel), 3))
    for b, p in enumerate(skel.parents):
        k = index.get(skel.names[b])
        if k is None:
            continue
        if p < 0:  # world axes, beyond root_translation
            out[:, b] = d[:, k]
            continue
        out[:, b] = np.einsum("fji,fjk,fk->fi", world[:, p], deltas[:, p], d[:, k])
    return out


def pose(character, motion: Motion):
    """(local rotations [F,J,3,3], root translation [F,3], local translations [F,J,3] or None):
    what :func:`~aomitsuba.character.kinematics.forward_kinematics` needs to pose the rig."""
    rot, world, deltas = _pose(character, motion)
    return rot, root_translation(character, motion), local_translations(character, motion, world, deltas)


def leg_length(character) -> float:
    """Hip-to-ankle length (m) along the bones: LeftUpLeg head -> LeftLeg head -> LeftFoot head
    (the shin's tail where no bone plays the foot; the right side where the left is missing;
    bones by their canonical joints, ``character.humanoid``)."""
    skel = character.skeleton
    bone = {c: b for b, c in character.humanoid.joint_map.items()}   # canonical -> rig bone
    for side in ("Left", "Right"):
        chain = [f"{side}UpLeg", f"{side}Leg"]
        if all(n in bone for n in chain):
            heads = skel.heads[[skel.index(bone[n]) for n in chain]]
            foot = bone.get(f"{side}Foot")
            end = skel.heads[skel.index(foot)] if foot else skel.tails[skel.index(bone[chain[1]])]
            heads = np.vstack([heads, end])
            return float(np.linalg.norm(np.diff(heads, axis=0), axis=1).sum())
    raise AomitsubaError(f"character {character.name!r} has no UpLeg/Leg/Foot bones to measure "
                         "its leg length")


def root_translation(character, motion: Motion) -> np.ndarray:
    """[F,3] float64 offset of the rig's root head, ``motion.root_translation`` scaled by
    ``leg_length(character) / motion.leg_length`` (a native motion's as it is)."""
    if not motion.leg_length > 0:
        raise AomitsubaError(f"motion {motion.source!r}: leg length must be positive, "
                             f"got {motion.leg_length}")
    if motion.native:  # metres of the character itself
        return np.asarray(motion.root_translation, np.float64)
    scale = leg_length(character) / motion.leg_length
    return np.asarray(motion.root_translation, np.float64) * scale


def skin(character, motion, frames=None, backend: str = "drjit") -> tuple[np.ndarray, np.ndarray]:
    """Pose a character with a canonical motion (retargeted by :mod:`aomitsuba.motion.retarget`).

    Args:
        character: the character.
        motion: :class:`~aomitsuba.motion.Motion`.
        frames: indices, slice or mask of the frames to pose (default all).
        backend: "drjit" or "numpy".
    Returns:
        vertices [F,V,3] float32, unit normals [F,V,3] float32.
    """
    if frames is not None:
        motion = motion.subset(frames)
    rot, root, moved = pose(character, motion)
    return skin_local(character, rot, root, backend, moved)
