"""Test helpers for the motion stage: a CMU MotionBuilder-style BVH and a rig built from it.

The offsets are typical of the CMU MotionBuilder conversions (Y up, facing +Z, the actor's
left at +X, units of about 5.5 cm; the zero pose is a T-pose with the legs splayed ~20 deg).
"""

from __future__ import annotations

import numpy as np

from aomitsuba.character import Character
from aomitsuba.character.skeleton import Skeleton
from aomitsuba.motion.bvh import Y_UP_TO_Z_UP, Bvh
from aomitsuba.motion.rotation import axis_rotation

ZYX = ("Zrotation", "Yrotation", "Xrotation")
# name, parent, offset, end site offset (or None)
CMU = (
    ("Hips", None, (0, 0, 0), None),
    ("LHipJoint", "Hips", (0, 0, 0), None),
    ("LeftUpLeg", "LHipJoint", (1.36306, -1.79463, 0.83929), None),
    ("LeftLeg", "LeftUpLeg", (2.44811, -6.72613, 0.0), None),
    ("LeftFoot", "LeftLeg", (2.5622, -7.03959, 0.0), None),
    ("LeftToeBase", "LeftFoot", (0.15764, -0.43311, 2.32255), (0.0, -0.0, 1.18966)),
    ("RHipJoint", "Hips", (0, 0, 0), None),
    ("RightUpLeg", "RHipJoint", (-1.30552, -1.79463, 0.83929), None),
    ("RightLeg", "RightUpLeg", (-2.54253, -6.98555, 0.0), None),
    ("RightFoot", "RightLeg", (-2.56826, -7.05623, 0.0), None),
    ("RightToeBase", "RightFoot", (-0.16473, -0.45259, 2.36315), (0.0, -0.0, 1.21082)),
    ("LowerBack", "Hips", (0, 0, 0), None),
    ("Spine", "LowerBack", (0.02827, 2.03559, -0.19338), None),
    ("Spine1", "Spine", (0.05672, 2.04885, -0.04275), None),
    ("Neck", "Spine1", (0, 0, 0), None),
    ("Neck1", "Neck", (-0.05417, 1.74624, 0.17202), None),
    ("Head", "Neck1", (0.10407, 1.76136, -0.12397), (0.0, 1.2, 0.1)),
    ("LeftShoulder", "Spine1", (0, 0, 0), None),
    ("LeftArm", "LeftShoulder", (3.36241, 1.20089, -0.31121), None),
    ("LeftForeArm", "LeftArm", (4.983, -0.0, -0.0), None),
    ("LeftHand", "LeftForeArm", (3.48356, -0.0, 0.0), None),
    ("LeftFingerBase", "LeftHand", (0, 0, 0), None),
    ("LeftHandIndex1", "LeftFingerBase", (0.71526, -0.0, 0.0), (0.57666, -0.0, 0.0)),
    ("LThumb", "LeftHand", (0, 0, 0), (0.40773, -0.0, 0.40773)),
    ("RightShoulder", "Spine1", (0, 0, 0), None),
    ("RightArm", "RightShoulder", (-3.1366, 1.37405, -0.40465), None),
    ("RightForeArm", "RightArm", (-5.24187, -0.0, 0.0), None),
    ("RightHand", "RightForeArm", (-3.44567, -0.0, 0.0), None),
    ("RightFingerBase", "RightHand", (0, 0, 0), None),
    ("RightHandIndex1", "RightFingerBase", (-0.73405, -0.0, 0.0), (-0.59181, -0.0, 0.0)),
    ("RThumb", "RightHand", (0, 0, 0), (-0.41843, -0.0, 0.41843)),
)
UNIT = 0.056  # metres per CMU unit


def cmu_bvh(frames=None, n_frames: int = 1) -> Bvh:
    """The CMU-style BVH; ``frames`` [F,96] channel values (default: all zero, the T-pose)."""
    names = [c[0] for c in CMU]
    parents = [-1 if p is None else names.index(p) for _, p, _, _ in CMU]
    channels = [("Xposition", "Yposition", "Zposition") + ZYX if p is None else ZYX
                for _, p, _, _ in CMU]
    ends = {j: np.array(e, float) for j, (_, _, _, e) in enumerate(CMU) if e is not None}
    n_ch = sum(len(c) for c in channels)
    frames = np.zeros((n_frames, n_ch)) if frames is None else np.asarray(frames, float)
    return Bvh(names, parents, [c[2] for c in CMU], channels, frames, 1 / 120, ends, "cmu.bvh")


def rig_name(bvh_name: str) -> str:
    return bvh_name.replace("HandIndex1", "HandFinger1")


def character_from_bvh(bvh: Bvh, unit: float = UNIT, a_pose: bool = True, seed: int = 0) -> Character:
    """A rig whose T-pose is the BVH's zero pose (metres, Z up, feet at z = 0).

    Bone heads are the BVH joints; a bone's tail is its first child (or end site) away from
    the head. Rolls are random so the rest frames are generic. With ``a_pose`` the bind pose
    has the arms lowered by 40 deg and the thighs turned, and ``tpose`` brings them back, so
    the rest frames differ from the T-pose frames. One vertex per joint, weighted to it.
    """
    rng = np.random.default_rng(seed)
    c = Y_UP_TO_Z_UP
    pts = bvh.rest_points()
    lift = pts[:, 1].min()
    heads = (pts[: len(bvh.names)] - [0, lift, 0]) @ c.T * unit
    ends = {j: (pts[j] + e - [0, lift, 0]) @ c.T * unit for j, e in bvh.end_sites.items()}
    tails = np.empty_like(heads)
    for j in range(len(bvh.names)):
        cands = [heads[k] for k, p in enumerate(bvh.parents) if p == j] + ([ends[j]] if j in ends else [])
        cands = [t for t in cands if np.linalg.norm(t - heads[j]) > 1e-6]
        tails[j] = cands[0] if cands else heads[j] + np.array([0, 0, 0.05])
    names = [rig_name(n) for n in bvh.names]
    rolls = rng.uniform(-np.pi, np.pi, len(names))
    tpose_skel = Skeleton.from_head_tail_roll(names, bvh.parents, heads, tails, rolls)
    tpose = np.tile(np.eye(3), (len(names), 1, 1))
    if not a_pose:
        skel = tpose_skel
    else:
        # World rotations about each limb's head that take the T-pose to the bind pose.
        turn = {"LeftArm": axis_rotation("Y", np.radians(40)),
                "RightArm": axis_rotation("Y", np.radians(-40)),
                "LeftUpLeg": axis_rotation("Z", np.radians(15)),
                "RightLeg": axis_rotation("X", np.radians(30))}
        heads_b, tails_b, rest_b = heads.copy(), tails.copy(), tpose_skel.rest_rotations.copy()
        for name, q in turn.items():
            j = names.index(name)
            for k in tpose_skel.descendants(j):
                heads_b[k] = heads[j] + q @ (heads_b[k] - heads[j])
                tails_b[k] = heads[j] + q @ (tails_b[k] - heads[j])
                rest_b[k] = q @ rest_b[k]
            # matrix_basis that undoes the turn with the parent at rest: Rest_j^-1 q^-1 Rest_j.
            tpose[j] = rest_b[j].T @ q.T @ rest_b[j]
        skel = Skeleton(tuple(names), np.asarray(bvh.parents), heads_b, tails_b, rest_b)
    j = len(names)
    return Character("test-cmu", skel.heads.copy(), np.zeros((0, 3), np.int32), skel,
                     np.eye(j, dtype=np.float32), tpose, np.arange(j))


def bvh_from_character(character, unit: float = UNIT) -> Bvh:
    """A BVH (CMU names, Y up, ``unit`` metres per file unit) whose zero pose is ``character``'s
    T-pose: offsets are the T-pose joint positions, leaf bones end in an End Site at their tail."""
    from aomitsuba.character.kinematics import forward_kinematics
    skel = character.skeleton
    g = forward_kinematics(skel, character.tpose[None])[0]
    heads = g[:, :3, 3] @ Y_UP_TO_Z_UP / unit  # Z up -> Y up is C^T
    lengths = np.linalg.norm(skel.tails - skel.heads, axis=1)
    tails = (g[:, :3, 3] + g[:, :3, 1] * lengths[:, None]) @ Y_UP_TO_Z_UP / unit
    parents = np.asarray(skel.parents)
    offsets = np.array([heads[j] - (heads[p] if p >= 0 else heads[j]) for j, p in enumerate(parents)])
    leaves = {j: tails[j] - heads[j] for j in range(len(parents)) if j not in set(parents)}
    names = [n.replace("HandFinger1", "HandIndex1") for n in skel.names]
    channels = [("Xposition", "Yposition", "Zposition") + ZYX if p < 0 else ZYX for p in parents]
    frames = np.zeros((1, sum(len(c) for c in channels)))
    return Bvh(names, parents, offsets, channels, frames, 1 / 120, leaves, f"{character.name}.bvh")


def standing_frame(bvh: Bvh) -> np.ndarray:
    """[C] channel values of a CMU-style ``bvh``'s zero pose with both legs turned (about the
    BVH's Z axis, at the thigh) to hang straight down, and the Hips at standing height."""
    frame = np.zeros(bvh.n_channels)
    cols = dict(zip(bvh.names, bvh.channel_columns()))
    frame[1] = -bvh.rest_points()[:, 1].min()
    for side in ("Left", "Right"):
        x, y, _ = bvh.offsets[bvh.names.index(f"{side}Leg")]
        frame[cols[f"{side}UpLeg"].start + ZYX.index("Zrotation")] = -np.degrees(np.arctan2(x, -y))
    return frame
