"""BVH to canonical :class:`~aomitsuba.motion.Motion`: joint maps, the T-pose reference, rest directions.

A BVH's rotations mean something only against a reference pose. CMU MotionBuilder-style
files are posed as a T-pose by their all-zero frame, so that is the reference by default.
Character Creator files (``CC_Base_*``) are not: their joint-local axes are not aligned with
the world, and in the all-zero pose every bone points along +Y. Their reference is a T-pose
*frame*, of the same file or of another file with the same skeleton (``--tpose
FILE.bvh:FRAME``); a built-in one ships for the CC skeleton of the CMU clips
(:data:`BUILTIN_TPOSES`, frame 0 of CMU ``007_03.bvh``), used when none is given.

Per frame, joint ``j``'s world rotation ``B_j = B_parent @ R_j`` is taken relative to the
reference, ``D_j = B_j @ B_j(ref)^T`` (identity in the reference; the zero-pose reference
has ``B_j(ref) = I``), to Z up, ``G_j = C @ D_j @ C^T`` with ``C: (x, y, z) -> (x, -z, y)``,
and stored as the delta from the nearest canonical ancestor present in the motion,
``G_anc^T @ G_j``: composing down the canonical hierarchy reproduces every mapped joint's
world turn exactly, whatever unmapped joints (helpers, an extra root) sit in between.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import file_error
from . import Motion
from .bvh import Y_UP_TO_Z_UP, Bvh, read_bvh
from .jointmap import (
    BONE_CHILD,
    CMU_JOINTS,
    CMU_PARENTS,
    ancestor_in,
    check_joint_map,
    default_joint_map,
    load_joint_map,
    naming_of,
)
from .rotation import rotation_angle

DATA = Path(__file__).parent / "data"
# naming scheme -> (shipped one-frame BVH, what it is). CMU MotionBuilder files need none.
BUILTIN_TPOSES = {"character-creator": (DATA / "cc_base_tpose.bvh",
                                        "frame 0 of CMU 007_03.bvh (built-in)")}


@dataclass(eq=False)
class Tpose:
    """A reference pose: frame ``frame`` of ``bvh``; ``label`` says where it came from."""

    bvh: Bvh
    frame: int
    label: str

    def global_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World rotations [J,3,3], joint positions [J,3] and all points (joints and end sites)
        [J+E,3] of the reference frame, in its file's axes and units."""
        one = Bvh(self.bvh.names, self.bvh.parents, self.bvh.offsets, self.bvh.channels,
                  self.bvh.frames[self.frame:self.frame + 1], self.bvh.frame_time,
                  self.bvh.end_sites, self.bvh.path)
        rot, pos = one.global_transforms()
        rot, pos = rot[0], pos[0]
        ends = [pos[j] + rot[j] @ off for j, off in self.bvh.end_sites.items()]
        return rot, pos, np.concatenate([pos, np.reshape(ends, (-1, 3))])


def parse_tpose(spec) -> Tpose:
    """A reference from ``"FILE.bvh[:FRAME]"`` (frame 0 when omitted); errors name the file."""
    text = str(spec)
    path, frame = text, 0
    head, sep, tail = text.rpartition(":")
    if sep and tail.strip().lstrip("-").isdigit():
        path, frame = head, int(tail)
    bvh = read_bvh(path)
    if not 0 <= frame < bvh.n_frames:
        raise file_error(path, f"T-pose frame {frame} is out of range (the file has "
                               f"{bvh.n_frames} frames)")
    return Tpose(bvh, frame, f"frame {frame} of {path}")


def builtin_tpose(naming: str) -> Tpose | None:
    """The shipped reference for a naming scheme (see :data:`BUILTIN_TPOSES`), or None."""
    if naming not in BUILTIN_TPOSES:
        return None
    path, label = BUILTIN_TPOSES[naming]
    return Tpose(read_bvh(path), 0, label)


def resolve_tpose(bvh: Bvh, tpose="auto") -> Tpose | None:
    """The reference of ``bvh`` from ``tpose``: "auto" (the built-in one of its naming scheme,
    else None), None (the zero pose), a :class:`Tpose`, or ``"FILE.bvh[:FRAME]"``."""
    if isinstance(tpose, str) and tpose == "auto":
        return builtin_tpose(naming_of(bvh.names))
    if tpose is None or isinstance(tpose, Tpose):
        return tpose
    return parse_tpose(tpose)


def check_same_skeleton(bvh: Bvh, tpose: Tpose, mapping: dict[str, str]) -> None:
    """Raise (naming the BVH) unless the reference has every mapped joint and the joints the
    two files share below the mapped root have the same OFFSETs (1e-3 of the largest)."""
    ref = tpose.bvh
    missing = [s for s in mapping if s not in ref.names]
    if missing:
        raise file_error(bvh.path, f"the T-pose reference ({tpose.label}) has no joint "
                                   f"{', '.join(map(repr, missing[:5]))}: another skeleton; "
                                   "pass --tpose FILE.bvh:FRAME with this skeleton")
    root = next((s for s, d in mapping.items() if d == "Hips"), None)
    tol = 1e-3 * max(float(np.abs(bvh.offsets).max(initial=0.0)), 1e-300)
    for j, name in enumerate(bvh.names):
        if name == root or name not in ref.names or bvh.parents[j] < 0:
            continue
        k = ref.names.index(name)
        if ref.parents[k] < 0:
            continue
        if np.abs(bvh.offsets[j] - ref.offsets[k]).max() > tol:
            raise file_error(bvh.path, f"joint {name!r} has OFFSET {bvh.offsets[j].round(4).tolist()}"
                                       f", the T-pose reference ({tpose.label}) "
                                       f"{ref.offsets[k].round(4).tolist()}: another skeleton; "
                                       "pass --tpose FILE.bvh:FRAME with this skeleton")


def resolve_mapping(bvh: Bvh, joint_map=None) -> tuple[dict[str, str], str]:
    """({bvh_name: canonical_name}, what it is) from None (the built-in map of the file's
    naming scheme), a dict, or a JSON/TOML joint map file."""
    if joint_map is None:
        mapping, what = default_joint_map(bvh.names), f"built-in {naming_of(bvh.names)} map"
    else:
        if isinstance(joint_map, dict):
            where, mapping = "joint map", check_joint_map(joint_map, "joint map")
        else:
            where, mapping = joint_map, load_joint_map(joint_map)
        what = f"joint map {where}"
        missing = [s for s in mapping if s not in bvh.names]
        if missing:
            raise file_error(where, f"joint{'s' if len(missing) > 1 else ''} "
                                    f"{', '.join(map(repr, missing))} not in {bvh.path}")
    if not mapping:
        raise file_error(bvh.path, "no joint maps onto the rig (wrong naming scheme? "
                                   "use a joint map)")
    return mapping, what


def bvh_leg_length(bvh: Bvh, joint_map: dict[str, str]) -> float:
    """Hip-to-ankle length in file units: the offsets along the chain from the joint mapped to
    LeftUpLeg down to the one mapped to LeftFoot (or the right side when the left is absent)."""
    inverse = {dst: src for src, dst in joint_map.items()}
    for side in ("Left", "Right"):
        top, foot = inverse.get(f"{side}UpLeg"), inverse.get(f"{side}Foot")
        if top is None or foot is None:
            continue
        j, t, length = bvh.names.index(foot), bvh.names.index(top), 0.0
        while j != t:
            if j < 0:
                raise file_error(bvh.path, f"{foot!r} is not below {top!r} in the hierarchy")
            length += float(np.linalg.norm(bvh.offsets[j]))
            j = int(bvh.parents[j])
        if length > 0:
            return length
    raise file_error(bvh.path, "cannot measure the leg (no LeftUpLeg/LeftFoot or RightUpLeg/"
                               "RightFoot joints); pass leg_length")


def bvh_rest_directions(bvh: Bvh, joint_map: dict[str, str],
                        rotations: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """{canonical name: [3] unit direction, Z up} of each mapped joint's bone in the reference.

    A joint's bone runs from it to one child, whose ``OFFSET`` turned by the joint's world
    rotation in the reference (``rotations`` [J,3,3] of ``bvh``'s joints; None: the zero
    pose, identity) gives the direction: the BVH child on the way to the joint mapped to the
    canonical :data:`~aomitsuba.motion.jointmap.BONE_CHILD` (Spine1 -> Neck, a hand -> its
    finger base, else the only canonical child); failing that, the joint's only child or
    End Site. Undefined (left out), so retargeting keeps the rig's T-pose direction: the
    root (its children diverge), joints with several children and no mapped chain child,
    and zero-length bones (CMU's Spine1 -> Neck, Hand -> FingerBase).
    """
    bvh_of = {dst: bvh.names.index(src) for src, dst in joint_map.items()}
    children = {j: [k for k, p in enumerate(bvh.parents) if p == j] for j in range(len(bvh.names))}
    scale = max(float(np.abs(bvh.offsets).max(initial=0.0)), 1e-300)
    out = {}
    for name, j in bvh_of.items():
        if bvh.parents[j] < 0 or CMU_PARENTS[CMU_JOINTS.index(name)] < 0:
            continue
        offset = None
        target = bvh_of.get(BONE_CHILD[name])
        while target is not None and target >= 0 and bvh.parents[target] != j:
            target = int(bvh.parents[target])
        if target is not None and target >= 0:
            offset = bvh.offsets[target]
        else:
            ends = [bvh.offsets[k] for k in children[j]] + (
                [bvh.end_sites[j]] if j in bvh.end_sites else [])
            if len(ends) == 1:
                offset = ends[0]
        if offset is None or np.linalg.norm(offset) <= 1e-6 * scale:
            continue
        if rotations is not None:
            offset = rotations[j] @ offset
        out[name] = Y_UP_TO_Z_UP @ (offset / np.linalg.norm(offset))
    return out


def reference_pose(bvh: Bvh, tpose: Tpose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference's world rotations [J,3,3] and positions [J,3] indexed by ``bvh``'s joints
    (identity / NaN for joints it lacks, e.g. an extra root) and all its points [J+E,3]."""
    rot, pos, points = tpose.global_pose()
    out_rot = np.tile(np.eye(3), (len(bvh.names), 1, 1))
    out_pos = np.full((len(bvh.names), 3), np.nan)
    for j, name in enumerate(bvh.names):
        if name in tpose.bvh.names:
            k = tpose.bvh.names.index(name)
            out_rot[j], out_pos[j] = rot[k], pos[k]
    return out_rot, out_pos, points


def bvh_to_motion(bvh: Bvh, joint_map=None, label: str = "mocap", source: str | None = None,
                  leg_length: float | None = None, tpose="auto") -> Motion:
    """Convert a BVH to a canonical :class:`Motion` (see the module docstring).

    Args:
        bvh: the file content.
        joint_map: None (the built-in map of the file's naming scheme: CMU MotionBuilder,
            ``LeftHandIndex1 -> LeftHandFinger1``, or Character Creator), a
            {bvh_name: canonical_name} dict, or the path of a JSON/TOML joint map file.
        label: the class of every frame.
        source: recorded in the motion (default: the BVH's path, the map and the reference).
        leg_length: override the measured hip-to-ankle length (file units).
        tpose: the reference pose: "auto" (the built-in one of the naming scheme, else the
            zero pose), None (the zero pose), a :class:`Tpose`, or ``"FILE.bvh[:FRAME]"``.
    Returns:
        A Motion with all 31 canonical joints (identity deltas for those the map does not
        reach: they turn with their parent, so pose features line up across sources and
        nothing changes in posing). ``rest_directions``: each
        joint's bone direction in the reference (:func:`bvh_rest_directions`, NaN where
        undefined). Root translation: the Hips position relative to the reference's, stood
        on the floor (its lowest joint or end site at height 0), file units, Z up. With a
        user's joint map or CMU names, warns once listing the BVH joints it leaves out
        (Character Creator helpers are left out silently; ``motion info FILE.bvh`` lists them).
    """
    if bvh.n_frames == 0:
        raise file_error(bvh.path, "no frames ('Frames: 0'): nothing to import")
    mapping, what = resolve_mapping(bvh, joint_map)
    unmapped = [n for n in bvh.names if n not in mapping]
    if unmapped and (joint_map is not None or naming_of(bvh.names) != "character-creator"):
        warnings.warn(f"{bvh.path}: {len(unmapped)} BVH joint(s) not mapped to the rig, their "
                      f"rotations pass to the mapped joints below them: {', '.join(unmapped)}",
                      stacklevel=2)
    tpose = resolve_tpose(bvh, tpose)
    if tpose is not None:
        check_same_skeleton(bvh, tpose, mapping)

    g_rot, g_pos = bvh.global_transforms()
    c = Y_UP_TO_Z_UP
    bvh_of = {dst: bvh.names.index(src) for src, dst in mapping.items()}
    if tpose is None:
        ref_rot, points = None, bvh.rest_points()
        ref_pos = points[:len(bvh.names)]
    else:
        ref_rot, ref_pos, points = reference_pose(bvh, tpose)
    present = [k for k, name in enumerate(CMU_JOINTS) if name in bvh_of]
    glob = {}
    for k in present:
        j = bvh_of[CMU_JOINTS[k]]
        glob[k] = c @ (g_rot[:, j] if ref_rot is None else g_rot[:, j] @ ref_rot[j].T) @ c.T
    rotations = np.empty((bvh.n_frames, len(present), 3, 3))
    for i, k in enumerate(present):
        anc = ancestor_in(CMU_PARENTS, k, lambda a: a in glob)
        rotations[:, i] = glob[k] if anc < 0 else np.swapaxes(glob[anc], -1, -2) @ glob[k]

    if "Hips" in bvh_of:
        h = bvh_of["Hips"]
        standing = ref_pos[h] - np.array([0.0, points[:, 1].min(), 0.0])
        root_translation = (g_pos[:, h] - standing) @ c.T
    else:
        root_translation = np.zeros((bvh.n_frames, 3))
    if leg_length is None:
        leg_length = bvh_leg_length(bvh, mapping)
    directions = bvh_rest_directions(bvh, mapping, ref_rot)
    rest = np.array([directions.get(name, np.full(3, np.nan)) for name in CMU_JOINTS])
    f = bvh.n_frames
    # Every canonical joint, so pose features line up whatever the source skeleton: a joint
    # the file lacks turns with its parent (identity delta), as retargeting assumes anyway.
    full = np.broadcast_to(np.eye(3), (f, len(CMU_JOINTS), 3, 3)).copy()
    full[:, present] = rotations
    if source is None:
        source = bvh.path if tpose is None and joint_map is None \
            else f"{bvh.path} ({what}; T-pose: {'zero pose' if tpose is None else tpose.label})"
    return Motion(CMU_JOINTS, full, root_translation,
                  1.0 / bvh.frame_time, np.full(f, label), np.zeros(f, np.int32),
                  np.arange(f, dtype=np.int32), source, float(leg_length), rest)


def leading_tpose_frames(motion: Motion, tol_deg: float = 2.0) -> int:
    """How many frames at the start of ``motion`` are the T-pose itself (every joint within
    ``tol_deg`` of it): a T-pose frame prepended to a clip is a reference, not motion."""
    keep = [i for i, n in enumerate(motion.joints) if n != "Hips"]  # the root may face anywhere
    angles = np.degrees(rotation_angle(np.asarray(motion.rotations[:, keep], np.float64)))
    still = angles.max(axis=1) <= tol_deg
    return int(np.argmin(still)) if not still.all() else len(still)
