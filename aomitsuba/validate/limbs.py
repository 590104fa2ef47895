"""Does the posed skin turn as the mocap bones do? The import check a user can trust.

For each limb segment, the rotation that carries its skin from the character's T-pose to a
posed frame (a weighted Kabsch fit over the vertices bound to that bone) is compared with
the rotation of the mocap joint from the T-pose reference to the same frame, both relative to
the head (so the whole-body turn, which the AO ignores, drops out). A wrong joint map, a
wrong reference pose, an axis mix-up or a retargeting bug shows up as a large angle; linear
blend skinning near the joints shows up as a small one.
"""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from ..motion.bvh import Y_UP_TO_Z_UP, Bvh, read_bvh
from ..motion.jointmap import CMU_JOINTS
from ..motion.retarget import global_deltas, rest_corrections, skin, tpose_rotations
from ..motion.rotation import rotation_angle
from ..motion.transfer import bvh_to_motion, leading_tpose_frames, reference_pose, resolve_mapping, resolve_tpose

LIMBS = tuple(f"{side}{bone}" for side in ("Left", "Right")
              for bone in ("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand"))
REFERENCE = "Head"
# The skin of a hand is shared by the hand, finger-base and finger bones (MakeHuman's palm has
# no vertex bound to the hand bone alone); the fingers of the CMU clips barely move relative
# to the hand, so their skin is fitted together. The thumb, which does move, is left out.
# Bones whose direction is checked too (no limb correction: they point as the rig's T-pose
# says), towards this child joint.
POINTS_TO = {f"{side}{bone}": f"{side}{child}" for side in ("Left", "Right")
             for bone, child in (("Hand", "HandFinger1"), ("Foot", "ToeBase"))}
SKIN_OF = {f"{side}Hand": (f"{side}Hand", f"{side}FingerBase")
           for side in ("Left", "Right")}


def kabsch(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """[F,3,3] rotations R minimizing sum_i w_i |R (a_i - a0) - (b_fi - b0_f)|^2 for points
    a [N,3], b [F,N,3], weights w [N] (a0, b0: weighted centroids)."""
    w = np.asarray(w, np.float64) / np.sum(w)
    a = np.asarray(a, np.float64) - w @ a
    b = np.asarray(b, np.float64)
    b = b - np.einsum("n,fnk->fk", w, b)[:, None]
    h = np.einsum("n,ni,fnj->fij", w, a, b)  # [F,3,3] cross-covariance a^T W b
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    fix = np.broadcast_to(np.eye(3), h.shape).copy()
    fix[:, 2, 2] = d
    return np.swapaxes(vt, -1, -2) @ fix @ np.swapaxes(u, -1, -2)


def skin_turns(character, motion: Motion, bones=LIMBS + (REFERENCE,),
               min_weight: float = 0.9) -> dict[str, np.ndarray]:
    """{bone: [F,3,3]} rotation of each bone's skin from the character posed by the identity
    motion (its T-pose, with the same limb corrections) to each frame of ``motion``: Kabsch
    over the vertices with weight >= ``min_weight`` on the bone (on its bones, for the
    groups of :data:`SKIN_OF`; the 50 heaviest if fewer than 20 are)."""
    rest = Motion(motion.joints, np.broadcast_to(np.eye(3), (1, len(motion.joints), 3, 3)),
                  np.zeros((1, 3)), motion.fps, ["tpose"], [0], [0], "identity",
                  motion.leg_length, motion.rest_directions)
    p0 = skin(character, rest, backend="numpy")[0][0]
    p = skin(character, motion, backend="numpy")[0]
    out = {}
    rig = character.humanoid
    for name in bones:   # canonical joints, played by the rig's bones
        group = [rig.bone(b) for b in SKIN_OF.get(name, (name,)) if rig.bone(b) is not None]
        if not group:
            continue
        wcol = character.weights[:, [character.skeleton.index(b) for b in group]].sum(axis=1)
        idx = np.flatnonzero(wcol >= min_weight)
        if len(idx) < 20:
            idx = np.argsort(wcol)[-50:]
        out[name] = kabsch(p0[idx], p[:, idx], wcol[idx])
    return out


def motion_turns(motion: Motion, bones=LIMBS + (REFERENCE,)) -> dict[str, np.ndarray]:
    """{bone: [F,3,3]} canonical world turns from the T-pose (``global_deltas``)."""
    g = global_deltas(motion)
    return {name: g[:, CMU_JOINTS.index(name)] for name in bones}


def bvh_turns(bvh: Bvh, reference: np.ndarray, mapping: dict[str, str], frames=None,
              bones=LIMBS + (REFERENCE,)) -> dict[str, np.ndarray]:
    """{canonical bone: [F,3,3]} world turn of each mapped BVH joint from the reference pose,
    straight from the file: ``C B_j(f) B_j(ref)^T C^T`` (Z up). ``reference`` [J,3,3]: world
    rotations of ``bvh``'s joints in the reference pose (identity for the zero pose)."""
    g_rot, _ = bvh.global_transforms()
    if frames is not None:
        g_rot = g_rot[frames]
    src = {dst: bvh.names.index(s) for s, dst in mapping.items()}
    c = Y_UP_TO_Z_UP
    return {name: c @ g_rot[:, src[name]] @ reference[src[name]].T @ c.T
            for name in bones if name in src}


def turn_errors(skin: dict[str, np.ndarray], mocap: dict[str, np.ndarray],
                reference: str = REFERENCE) -> dict[str, np.ndarray]:
    """{limb: [F] degrees}: angle between the skin's and the mocap's turn of each limb, both
    relative to ``reference`` (``(R_ref^T R_limb)`` of each)."""
    t = lambda r, n: np.swapaxes(r[reference], -1, -2) @ r[n]  # noqa: E731
    return {n: np.degrees(rotation_angle(np.swapaxes(t(skin, n), -1, -2) @ t(mocap, n)))
            for n in skin if n != reference and n in mocap}


def direction_errors(character, motion: Motion, skin: dict[str, np.ndarray], bvh: Bvh,
                     mapping: dict[str, str], frames, mocap: dict[str, np.ndarray],
                     reference: str = REFERENCE) -> dict[str, np.ndarray]:
    """{bone: [F] degrees} for the bones of :data:`POINTS_TO` (hands, feet: no limb
    correction): angle between the posed skin's bone direction (its skin turn applied to the
    rig's T-pose bone axis) and the mocap bone (joint -> child joint positions), both relative
    to the head's turn. What remains with the right reference is the skeletons' own T-pose
    difference (a constant); a wrong reference pose shows as tens of degrees."""
    tpose = tpose_rotations(character)
    fix = rest_corrections(character, motion)
    inverse = {dst: src for src, dst in mapping.items()}
    _, pos = bvh.global_transforms()
    pos = pos[frames]
    out = {}
    for name, child in POINTS_TO.items():
        if name not in skin or name not in inverse or child not in inverse \
                or character.humanoid.bone(name) is None:
            continue
        b = character.skeleton.index(character.humanoid.bone(name))
        d_skin = np.einsum("fij,j->fi", skin[name], (fix[b] @ tpose[b])[:, 1])
        d_skin = np.einsum("fji,fj->fi", skin[reference], d_skin)
        d_mocap = (pos[:, bvh.names.index(inverse[child])] - pos[:, bvh.names.index(inverse[name])]) \
            @ Y_UP_TO_Z_UP.T
        d_mocap = np.einsum("fji,fj->fi", mocap[reference],
                            d_mocap / np.linalg.norm(d_mocap, axis=1, keepdims=True))
        out[name] = np.degrees(np.arccos(np.clip(np.sum(d_skin * d_mocap, axis=1), -1.0, 1.0)))
    return out


def summarize(errors: dict[str, np.ndarray]) -> dict:
    """{median, max, worst_limb, per_limb {limb: {median, max}}} in degrees."""
    allv = np.concatenate(list(errors.values()))
    per = {n: {"median": float(np.median(e)), "max": float(e.max())} for n, e in errors.items()}
    return {"median": float(np.median(allv)), "max": float(allv.max()),
            "worst_limb": max(per, key=lambda n: per[n]["max"]), "per_limb": per}


def check_bvh(character, path, n_frames: int = 24, tpose="auto") -> dict:
    """The limb check of one BVH file imported as ``motion import`` does: ``n_frames`` frames
    spread over the clip (leading T-pose frames skipped), skin turns against the file's own
    joint turns. Returns :func:`summarize`'s dict of the turn errors plus ``frames`` (the
    frame numbers) and ``direction`` (:func:`summarize` of :func:`direction_errors`)."""
    bvh = read_bvh(path)
    mapping, _ = resolve_mapping(bvh)
    tpose = resolve_tpose(bvh, tpose)
    motion = bvh_to_motion(bvh, tpose=tpose)
    skip = leading_tpose_frames(motion)
    frames = np.unique(np.linspace(skip, motion.n_frames - 1, n_frames).round().astype(int))
    ref = np.tile(np.eye(3), (len(bvh.names), 1, 1)) if tpose is None else reference_pose(bvh, tpose)[0]
    posed = motion.subset(frames)
    checked = Bvh(bvh.names, bvh.parents, bvh.offsets, bvh.channels, bvh.frames[frames],
                  bvh.frame_time, bvh.end_sites, bvh.path)   # forward kinematics of these frames only
    skin_t, mocap_t = skin_turns(character, posed), bvh_turns(checked, ref, mapping)
    directions = direction_errors(character, posed, skin_t, checked, mapping, slice(None), mocap_t)
    return {**summarize(turn_errors(skin_t, mocap_t)), "frames": frames.tolist(),
            "direction": summarize(directions)}

