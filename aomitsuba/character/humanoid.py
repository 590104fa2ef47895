"""Rig recognition: which bone of a character plays which canonical joint, and its rest pose.

The canonical joints are the 31 bones of MakeHuman's ``cmu_mb`` rig (CMU MotionBuilder names,
:data:`.rig_names.CMU_JOINTS`, composed down :data:`.rig_names.CMU_PARENTS`); canonical motions (the CMU library, BVH
files, the synthetic library) name them, and the body parts of the models (:mod:`.regions`) are
groups of them. :func:`recognise` maps a skeleton's bones onto them with no hand-written map:

1. **Names** (:mod:`.rig_names`): exact canonical names, Character Creator's table, else a
   token matcher for Mixamo, Unreal, VRM and Blender-style namings. Trunk names (spine, chest,
   neck) only say "trunk": which canonical spine joint a bone plays comes from the chain (step 3).
2. **Topology**, where names leave a required joint (:data:`REQUIRED`) without a bone: from the
   skinned bones' rest positions, the two lowest chain ends are the feet (their common ancestor
   the hips), the two most lateral other ends the hands (their common ancestor the chest), the
   highest the head; on each limb chain the two consecutive longest segments are the upper and
   lower limb. Sides come from the rest positions and the feet's forward direction.
3. **Chains.** The hips are the common ancestor of the thighs; the bones between hips and chest
   (the common ancestor of both arm chains and the neck) become LowerBack, Spine, Spine1 from
   the top down (chest = Spine1), those between chest and head Neck, Neck1.

What maps to no canonical joint is listed with why (:data:`.rig_names.IGNORE_WHY`: fingers, twist and share
helpers, end bones, face, IK and control bones, the root): it follows its parent. A mapped
bone whose nearest mapped ancestor is not the bone of its canonical parent's chain (the robot's
feet, IK targets under the root) is a *problem*: canonical motions cannot drive it, its own
animations still can. :func:`rest_tpose` turns an A-pose (or any limb more than
:data:`TPOSE_TOLERANCE_DEG` off the T-pose) into the T-pose canonical motions start from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import AomitsubaError
from .rig_names import CMU_JOINTS, CMU_PARENTS, REQUIRED, by_name, sided
from .skeleton import axis_angle_matrix

TPOSE_TOLERANCE_DEG = 10.0


@dataclass(frozen=True)
class Humanoid:
    """What :func:`recognise` found.

    naming: "cmu", "character-creator", "mixamo", "unreal", "vrm", "blender", "names",
        "topology", "joint_map" (a user's map) or "none"; joint_map: {bone: canonical joint};
    ignored: {bone: why} (:data:`IGNORE_WHY` reasons, "no side", "unrecognised");
    missing: :data:`REQUIRED` joints with no bone; problems: bones canonical motions cannot
    drive (one sentence each); rest: "T-pose", "A-pose" or "unknown"; arm_angle: the upper
    arms' mean angle below the horizontal at rest (degrees), None without arms.
    """

    naming: str
    joint_map: dict
    ignored: dict = field(default_factory=dict)
    missing: tuple = ()
    problems: tuple = ()
    rest: str = "unknown"
    arm_angle: float | None = None

    @property
    def recognised(self) -> bool:
        return not self.missing

    @property
    def drivable(self) -> bool:
        """Whether canonical motions can drive the rig (:meth:`require` passes)."""
        return not (self.missing or self.problems)

    def bone(self, canonical: str) -> str | None:
        """The rig bone that plays ``canonical``, or None."""
        return next((b for b, c in self.joint_map.items() if c == canonical), None)

    def require(self, where: str) -> None:
        """AomitsubaError (one line naming ``where``) unless canonical motions can drive the rig."""
        if self.missing:
            raise AomitsubaError(f"{where}: not a recognised humanoid rig (no bone for "
                                 f"{', '.join(self.missing)}; naming {self.naming}); give a character "
                                 "TOML with a [joint_map], or use the file's own animations")
        if self.problems:
            raise AomitsubaError(f"{where}: canonical motions cannot drive this rig: {self.problems[0]} "
                                 "(use the file's own animations, or a [joint_map])")


def recognise(skeleton, weights=None, joint_map: dict | None = None) -> Humanoid:
    """The humanoid mapping of ``skeleton`` (see the module docstring).

    Args:
        skeleton: a :class:`~aomitsuba.character.skeleton.Skeleton` (rest pose, Z up).
        weights: optional [V,J] skin weights (bones without skin and without skinned
            descendants are end bones to the topology step).
        joint_map: a user's {bone: canonical joint} (a character TOML's ``[joint_map]``): taken
            as it is, naming "joint_map".
    """
    names = list(skeleton.names)
    parents = np.asarray(skeleton.parents)
    if joint_map:
        bad = sorted(set(joint_map.values()) - set(CMU_JOINTS))
        if bad:
            raise AomitsubaError(f"joint_map names {bad[0]!r}, which is not a canonical (CMU) joint")
        mapping, why, naming = dict(joint_map), {}, "joint_map"
    else:
        mapping, why, naming = by_name(names)
        mapping = _resolve_chains(skeleton, mapping)
        if any(r not in mapping.values() for r in REQUIRED):
            topo = _by_topology(skeleton, weights)
            if topo is not None and all(r in topo.values() for r in REQUIRED):
                mapping, naming = topo, "topology"
                why = {}
    for b, c, _, _ in list(_off_chain(names, parents, mapping)):   # a thumb off the hand: let it follow
        if c in _OPTIONAL:
            mapping.pop(b)
            why[b] = "off the chain"
    why = {n: w for n, w in why.items() if n not in mapping}
    for n in names:
        if n not in mapping and n not in why:
            why[n] = "unmapped"
    missing = tuple(r for r in REQUIRED if r not in mapping.values())
    if len(missing) == len(REQUIRED):
        naming = "none"
    problems = tuple(_chain_problems(names, parents, mapping))
    rest, angle = _rest_kind(skeleton, mapping)
    return Humanoid(naming, mapping, {n: why[n] for n in names if n in why}, missing, problems, rest, angle)


def _ancestors(parents, j):
    out = []
    while (j := parents[j]) >= 0:
        out.append(j)
    return out


def _lca(parents, a, b):
    pa = [a] + _ancestors(parents, a)
    pb = set([b] + _ancestors(parents, b))
    return next((x for x in pa if x in pb), -1)


def _path(parents, top, bottom):
    """Bones strictly below ``top`` down to ``bottom`` (inclusive), top first; None if not below."""
    chain = [bottom] + _ancestors(parents, bottom)
    if top not in chain:
        return None
    return list(reversed(chain[:chain.index(top)]))


def _resolve_chains(skeleton, mapping: dict) -> dict:
    """Hips as the thighs' common ancestor; trunk and neck bones relabelled along the chain."""
    names = list(skeleton.names)
    parents = np.asarray(skeleton.parents)
    idx = {n: i for i, n in enumerate(names)}
    inv = {}
    for b, c in mapping.items():
        inv.setdefault(c, []).append(idx[b])
    out = {b: c for b, c in mapping.items() if c not in ("trunk", "neck", "Hips")}
    for c, bones in list(inv.items()):   # several bones claim one joint: the shallowest, first
        if c in ("trunk", "neck", "Hips") or len(bones) == 1:
            continue
        keep = min(bones, key=lambda j: (len(_ancestors(parents, j)), j))
        for j in bones:
            if j != keep:
                out.pop(names[j], None)
    legs = [idx[b] for b, c in out.items() if c in ("LeftUpLeg", "RightUpLeg")]
    arms = [idx[b] for b, c in out.items() if c in ("LeftArm", "RightArm", "LeftShoulder", "RightShoulder")]
    heads = [idx[b] for b, c in mapping.items() if c == "Head"]
    ends = arms + heads[:1]
    chest = -1
    if len(ends) >= 2:
        chest = ends[0]
        for e in ends[1:]:
            chest = _lca(parents, chest, e)
    hips = inv.get("Hips", [])
    if len(legs) == 2:   # the hips: where legs and trunk part (a pelvis bone above the thighs only follows)
        hip = _lca(parents, *legs)
        if chest >= 0 and hip >= 0:
            hip = _lca(parents, hip, chest)
    else:
        hip = min(hips, key=lambda j: len(_ancestors(parents, j))) if hips else -1
    if hip < 0:
        return out
    out[names[hip]] = "Hips"
    if chest >= 0 and (chain := _path(parents, hip, chest)) is not None and chain:
        for b, c in zip(reversed(chain), ("Spine1", "Spine", "LowerBack")):
            out[names[b]] = c
        if len(chain) > 3:   # keep the lowest as LowerBack, the chest as Spine1
            for b in chain[:-2]:
                out.pop(names[b], None)
            out[names[chain[0]]] = "LowerBack"
    if chest >= 0 and heads and (chain := _path(parents, chest, heads[0])) is not None:
        for b in chain:
            out.pop(names[b], None)
        out[names[chain[-1]]] = "Head"
        for b, c in zip(chain[:-1], ("Neck", "Neck1")):
            out[names[b]] = c
    return out


def _by_topology(skeleton, weights) -> dict | None:
    """{bone: canonical joint} from the skeleton's shape at rest (module docstring, step 2)."""
    names = list(skeleton.names)
    parents = np.asarray(skeleton.parents)
    n = len(names)
    heads = np.asarray(skeleton.heads, np.float64)
    skinned = np.ones(n, bool) if weights is None else np.asarray(weights).max(0) > 0
    keep = skinned.copy()
    for j in range(n - 1, -1, -1):
        if keep[j] and parents[j] >= 0:
            keep[parents[j]] = True
    kids = [[k for k in range(n) if parents[k] == j and keep[k]] for j in range(n)]
    leaves = [j for j in range(n) if keep[j] and not kids[j]]
    if len(leaves) < 5:
        return None
    low = sorted(leaves, key=lambda j: heads[j, 2])
    feet = None
    for a in low[:4]:
        for b in low[:4]:
            if a < b and np.sign(heads[a, 0]) != np.sign(heads[b, 0]):
                feet = (a, b)
                break
        if feet:
            break
    if feet is None:
        return None
    hip = _lca(parents, *feet)
    if hip < 0:
        return None
    leg_roots = {(_path(parents, hip, f) or [f])[0] for f in feet}
    rest = [j for j in leaves if j not in feet and not any(r == j or r in _ancestors(parents, j) for r in leg_roots)]
    if len(rest) < 3:
        return None
    hands = (max(rest, key=lambda j: heads[j, 0]), min(rest, key=lambda j: heads[j, 0]))
    chest = _lca(parents, *hands)
    others = [j for j in rest if j not in hands and chest in _ancestors(parents, j)
              and not any(h == j for h in hands)]
    arm_roots = {(_path(parents, chest, h) or [h])[0] for h in hands}
    others = [j for j in others if not any(r == j or r in _ancestors(parents, j) for r in arm_roots)]
    out = {}
    # forward: the feet's toes; left = up x forward
    fwd = np.zeros(3)
    for f in feet:
        chain = _path(parents, hip, f) or []
        if len(chain) >= 2:
            fwd += heads[chain[-1]] - heads[chain[-2]]
    fwd[2] = 0.0
    fwd = fwd / np.linalg.norm(fwd) if np.linalg.norm(fwd) > 1e-9 else np.array([0.0, -1.0, 0.0])
    left = np.cross([0.0, 0.0, 1.0], fwd)

    def side(j):
        return "L" if (heads[j] - heads[hip]) @ left > 0 else "R"

    def limb(top, end, stems, before):
        chain = _path(parents, top, end)
        if not chain or len(chain) < 3:
            return
        seg = [np.linalg.norm(heads[chain[i + 1]] - heads[chain[i]]) for i in range(len(chain) - 1)]
        i = int(np.argmax([seg[k] + seg[k + 1] for k in range(len(seg) - 1)])) if len(seg) > 1 else 0
        s = side(end)
        for k, stem in enumerate(stems):
            if i + k < len(chain):
                out[names[chain[i + k]]] = sided(s, stem)
        if i >= 1:
            out[names[chain[i - 1]]] = sided(s, before)

    for f in feet:
        limb(hip, f, ("UpLeg", "Leg", "Foot", "ToeBase"), "HipJoint")
    for h in hands:
        limb(chest, h, ("Arm", "ForeArm", "Hand"), "Shoulder")
    out[names[hip]] = "Hips"
    if chest != hip and (chain := _path(parents, hip, chest)):
        for b, c in zip(reversed(chain), ("Spine1", "Spine", "LowerBack")):
            out[names[b]] = c
        if len(chain) > 3:
            out[names[chain[0]]] = "LowerBack"
            for b in chain[1:-2]:
                out.pop(names[b], None)
    if others:
        top = max(others, key=lambda j: heads[j, 2])
        chain = _path(parents, chest, top) or []
        if chain:
            out[names[chain[-1]]] = "Head"
            for b, c in zip(chain[:-1], ("Neck", "Neck1")):
                out[names[b]] = c
    if len(set(out.values())) != len(out):
        return None
    return out


#: joints whose bone is dropped (left to follow its parent) when it hangs off the chain
_OPTIONAL = {"LThumb", "RThumb", "LeftFingerBase", "RightFingerBase", "LeftHandFinger1",
             "RightHandFinger1", "LeftToeBase", "RightToeBase", "LHipJoint", "RHipJoint"}


def _chain_problems(names, parents, mapping: dict):
    """One sentence per mapped bone not hanging below the bone of its canonical chain."""
    for b, c, got, want in _off_chain(names, parents, mapping):
        where = f"below {got!r}" if got else "at the root"
        yield (f"bone {b!r} ({c}) hangs {where}, not below {want!r}" if want
               else f"bone {b!r} ({c}) hangs below {got!r}, above every other mapped bone")


def _off_chain(names, parents, mapping: dict):
    """(bone, canonical, its nearest mapped ancestor, the bone it should hang below) per bone
    whose nearest mapped ancestor is not the bone of its nearest mapped canonical ancestor."""
    idx = {n: i for i, n in enumerate(names)}
    of_canon = {c: b for b, c in mapping.items()}
    for b, c in mapping.items():
        j = idx[b]
        k = CMU_PARENTS[CMU_JOINTS.index(c)]
        while k >= 0 and CMU_JOINTS[k] not in of_canon:
            k = CMU_PARENTS[k]
        want = None if k < 0 else of_canon[CMU_JOINTS[k]]
        p = parents[j]
        while p >= 0 and names[p] not in mapping:
            p = parents[p]
        got = None if p < 0 else names[p]
        if got != want:
            yield b, c, got, want


def _limb_dirs(skeleton, mapping):
    """{canonical limb joint: (bone index, child bone index, T-pose target direction)}."""
    idx = {n: i for i, n in enumerate(skeleton.names)}
    of = {c: idx[b] for b, c in mapping.items()}
    out = {}
    for s, lat in (("L", 1.0), ("R", -1.0)):
        for upper, lower, end, target in ((sided(s, "Arm"), sided(s, "ForeArm"), sided(s, "Hand"), (lat, 0.0, 0.0)),
                                          (sided(s, "UpLeg"), sided(s, "Leg"), sided(s, "Foot"), (0.0, 0.0, -1.0))):
            if upper in of and lower in of:
                out[upper] = (of[upper], of[lower], np.array(target))
                if end in of:
                    out[lower] = (of[lower], of[end], np.array(target))
    return out


def _rest_kind(skeleton, mapping):
    heads = np.asarray(skeleton.heads)
    dirs = _limb_dirs(skeleton, mapping)
    angles = []
    for s in ("Left", "Right"):
        if f"{s}Arm" in dirs:
            a, b, _ = dirs[f"{s}Arm"]
            d = heads[b] - heads[a]
            angles.append(np.degrees(np.arctan2(-d[2], np.linalg.norm(d[:2]))))
    if not angles:
        return "unknown", None
    angle = float(np.mean(angles))
    return ("T-pose" if abs(angle) <= TPOSE_TOLERANCE_DEG else "A-pose"), round(angle, 1)


def _turn(a, b) -> np.ndarray:
    """[3,3] the smallest rotation taking direction ``a`` onto ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        return np.eye(3)
    return axis_angle_matrix(axis / s, np.arctan2(s, c))


def rest_tpose(skeleton, humanoid: Humanoid) -> np.ndarray:
    """[J,3,3] local rotations (``Character.tpose``) taking the rest pose to the T-pose: each
    upper arm or thigh more than :data:`TPOSE_TOLERANCE_DEG` off its T-pose direction (arms
    along the side's lateral axis, legs straight down) turned onto it by the smallest rotation,
    and then its forearm or shin onto the same direction (a straight limb); everything else as at
    rest. Identity for a rig already in a T-pose, or not recognised."""
    j = len(skeleton.names)
    out = np.tile(np.eye(3), (j, 1, 1))
    dirs = _limb_dirs(skeleton, humanoid.joint_map)
    heads = np.asarray(skeleton.heads, np.float64)
    rest = np.asarray(skeleton.rest_rotations, np.float64)
    for upper in [k for k in dirs if "Arm" in k and "Fore" not in k] + [k for k in dirs if "UpLeg" in k]:
        a, b, target = dirs[upper]
        d = heads[b] - heads[a]
        if np.degrees(np.arccos(np.clip(d @ target / np.linalg.norm(d), -1, 1))) <= TPOSE_TOLERANCE_DEG:
            continue
        q = _turn(d, target)
        out[a] = rest[a].T @ q @ rest[a]
        lower = upper.replace("UpLeg", "Leg").replace("Arm", "ForeArm")
        if lower in dirs:
            c, e, _ = dirs[lower]
            d2 = q @ (heads[e] - heads[c])
            q2 = _turn(d2, target)
            # the lower bone's world rest frame after the upper turn is q @ rest[c]
            out[c] = (q @ rest[c]).T @ q2 @ (q @ rest[c])
    return out
