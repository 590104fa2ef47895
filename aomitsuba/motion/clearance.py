"""Arm clearance: the smallest extra arm abduction that keeps a character's arms out of its body.

Retargeting copies the actor's joint rotations; on a character wider at the hips or chest than
the actor, hanging arms then pass into the thighs and the torso (``reports/penetration_cmu.md``:
125 arm and hand vertices per held-out frame). Such frames are not poses the character can
play, and their ambient occlusion is not what an animator would see after fixing the pose.

:func:`clear_arms` edits a canonical motion for one character: each upper arm (CMU ``LeftArm``,
``RightArm``) is turned outwards about the chest's forward axis (``Spine1``'s ``-Y``) through
the shoulder joint, by the smallest angle on a grid of ``step`` degrees up to ``max_angle`` that
leaves none of that arm's forearm and hand vertices inside the torso or a thigh (:data:`SIDES`). Inside
means the inside test of :mod:`aomitsuba.character.inside` (ray parity on the posed skin), and
the part entered is the nearest vertex's of another part (as ``reports/penetration_cmu``
counts). Where no angle clears the arm, the smallest angle with the fewest inside vertices.

Angles are searched on every ``stride``-th frame of each sequence (and its last), interpolated
to every frame, then widened and smoothed over ``smooth`` seconds (a running maximum, then a
running mean of the same half-width, so every searched frame keeps at least its angle and the
arm moves without pops). The result is an ordinary canonical motion: datasets baked from it
replay it, and a model fitted on it is fitted on poses the character can take.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d
from scipy.spatial import cKDTree

from ..character.inside import NUDGE, entered_part, inside_skin
from ..character.regions import BODY_REGIONS, body_regions
from ..errors import AomitsubaError
from . import Motion
from .jointmap import CMU_JOINTS, CMU_PARENTS
from .retarget import global_deltas, skin
from .rotation import axis_angle

#: side -> (the upper arm's canonical joint, the parts that must clear the body, abduction sign
#: about -Y). The upper arm is not among them: its inside vertices sit at the armpit, where
#: skinning folds the skin whatever the angle (procedural character: 3 with the arm 30 deg out)
SIDES = {"left": ("LeftArm", ("left forearm", "left hand"), 1.0),
         "right": ("RightArm", ("right forearm", "right hand"), -1.0)}
#: the parts an arm must stay out of
BODY = ("torso", "left thigh", "right thigh")
CHEST = "Spine1"
BATCH = 64   # frames posed at once during the search
REACH = 0.2   # m: an arm vertex farther than this from every torso and thigh vertex is outside them
MARGIN = 0.01  # m: in front of the nearest torso/thigh vertex's tangent plane by more is outside


def abduct(motion: Motion, angles: np.ndarray) -> Motion:
    """The canonical ``motion`` with each upper arm turned outwards by ``angles`` [F,2]
    (radians; columns left, right) about the chest's forward axis through the shoulder.

    The upper arm's global rotation becomes ``R @ G_arm`` (``R`` about ``G_chest @ -Y``), so
    forearm and hand follow rigidly; every other joint is unchanged. A positive angle moves a
    hanging hand away from the body's midline.
    """
    if motion.native:
        raise AomitsubaError(f"motion {motion.source!r}: arm clearance needs a canonical (CMU) motion")
    angles = np.asarray(angles, np.float64)
    if angles.shape != (motion.n_frames, 2):
        raise AomitsubaError(f"arm clearance: angles have shape {angles.shape}, expected ({motion.n_frames}, 2)")
    g = global_deltas(motion)
    forward = g[:, CMU_JOINTS.index(CHEST)] @ np.array([0.0, -1.0, 0.0])
    rotations = np.asarray(motion.rotations, np.float64).copy()
    for col, (joint, _, sign) in enumerate(SIDES.values()):
        if joint not in motion.joints or not angles[:, col].any():
            continue
        j = CMU_JOINTS.index(joint)
        gp = g[:, CMU_PARENTS[j]]
        r = axis_angle(forward, sign * angles[:, col])
        k = motion.joints.index(joint)
        rotations[:, k] = np.swapaxes(gp, -1, -2) @ r @ gp @ rotations[:, k]
    return Motion(motion.joints, rotations, motion.root_translation, motion.fps, motion.labels,
                  motion.sequence, motion.frame_index, motion.source, motion.leg_length,
                  motion.rest_directions)


class _Parts:
    """Vertex sets of a character for the search: each arm's parts, the body parts."""

    def __init__(self, character):
        self.regions = body_regions(character)
        names = list(BODY_REGIONS)
        self.arm_parts = [[names.index(p) for p in parts] for _, parts, _ in SIDES.values()]
        self.body = np.array([names.index(b) for b in BODY])
        self.body_vertices = np.flatnonzero(np.isin(self.regions, self.body))
        self.arm_vertices = np.flatnonzero(np.isin(self.regions, sum(self.arm_parts, [])))
        self.faces = character.faces

    def candidates(self, vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """The arm vertices within :data:`REACH` of a torso or thigh vertex and at most
        :data:`MARGIN` in front of its tangent plane: the only ones the inside test can find
        inside those parts (a hand in a thigh lies behind the nearest thigh vertex's plane)."""
        arm, body = self.arm_vertices, self.body_vertices
        d, i = cKDTree(vertices[body]).query(vertices[arm], distance_upper_bound=REACH)
        near = np.isfinite(d)
        q = body[i[near]]
        ahead = np.einsum("nk,nk->n", vertices[arm[near]] - vertices[q], normals[q])
        return arm[near][ahead < MARGIN]

    def counts(self, vertices: np.ndarray, normals: np.ndarray, prefilter: bool = True) -> np.ndarray:
        """[2] forearm and hand vertices (left, right) inside the torso or a thigh of one posed
        frame; ``prefilter`` tests only :meth:`candidates` (else every arm vertex)."""
        idx = self.candidates(vertices, normals) if prefilter else self.arm_vertices
        out = np.zeros(2, np.int64)
        if not len(idx):
            return out
        inside = idx[inside_skin(vertices, normals, self.faces, idx)]
        for col, parts in enumerate(self.arm_parts):
            for p in parts:
                sel = inside[self.regions[inside] == p]
                if len(sel):
                    into = entered_part(vertices, self.regions, vertices[sel] + NUDGE * normals[sel], p)
                    out[col] += int(np.isin(into, self.body).sum())
        return out


def arm_penetration(character, motion: Motion, frames=None) -> np.ndarray:
    """[F,2] forearm and hand vertices (left, right) inside the torso or a thigh, per frame of ``motion``
    (or of ``frames``) posed on ``character``: the inside test on every arm vertex (the search
    prefilters, :meth:`_Parts.candidates`; this is the measurement)."""
    parts = _Parts(character)
    m = motion if frames is None else motion.subset(frames)
    out = np.zeros((m.n_frames, 2), np.int64)
    for s in range(0, m.n_frames, BATCH):
        verts, normals = skin(character, m.subset(slice(s, s + BATCH)))
        out[s:s + len(verts)] = [parts.counts(v, n, prefilter=False) for v, n in zip(verts, normals)]
    return out


def _search(character, motion: Motion, step: float, max_angle: float, log) -> np.ndarray:
    """[F,2] radians: per frame and arm, the smallest grid angle clearing the body (module doc)."""
    parts = _Parts(character)
    grid = np.arange(0.0, max_angle + 1e-9, step)
    out = np.zeros((motion.n_frames, 2))
    for s in range(0, motion.n_frames, BATCH):
        sub = motion.subset(slice(s, s + BATCH))
        n = sub.n_frames
        best_count = np.full((n, 2), np.iinfo(np.int64).max)
        best = np.zeros((n, 2))
        active = np.ones((n, 2), bool)
        for angle in grid:
            rows = np.flatnonzero(active.any(axis=1))
            if not len(rows):
                break
            trial = np.where(active, angle, best)[rows]
            verts, normals = skin(character, abduct(sub.subset(rows), np.radians(trial)))
            counts = np.array([parts.counts(v, nn) for v, nn in zip(verts, normals)])
            better = active[rows] & (counts < best_count[rows])
            best_count[rows] = np.where(better, counts, best_count[rows])
            best[rows] = np.where(better, angle, best[rows])
            active[rows] &= counts > 0
        out[s:s + n] = np.radians(best)
        log(f"arm clearance: searched {s + n} of {motion.n_frames} frames")
    return out


def _widen(values: np.ndarray, half: int) -> np.ndarray:
    """Running maximum then running mean, both of half-width ``half`` frames (edges repeated),
    along axis 0."""
    if half <= 0:
        return values
    size = 2 * half + 1
    peak = maximum_filter1d(values, size, axis=0, mode="nearest")
    return uniform_filter1d(peak, size, axis=0, mode="nearest")


def clearance_angles(character, motion: Motion, step: float = 2.0, max_angle: float = 30.0,
                     stride: int = 3, smooth: float = 0.2, log=lambda s: None) -> np.ndarray:
    """[F,2] radians: the abduction per frame and arm (left, right) that :func:`clear_arms`
    applies (module docstring). ``step``, ``max_angle`` in degrees, ``smooth`` in seconds."""
    if not (step > 0 and max_angle >= 0 and stride >= 1 and smooth >= 0):
        raise AomitsubaError("arm clearance: step and stride must be positive, max angle and smooth >= 0")
    seq = np.asarray(motion.sequence)
    starts = np.flatnonzero(np.r_[True, seq[1:] != seq[:-1]])
    ends = np.r_[starts[1:], len(seq)]
    searched = np.unique(np.concatenate([np.r_[np.arange(a, b, stride), b - 1] for a, b in zip(starts, ends)]))
    found = _search(character, motion.subset(searched), step, max_angle, log)
    out = np.zeros((motion.n_frames, 2))
    half = int(round(smooth * motion.fps))
    for a, b in zip(starts, ends):
        here = (searched >= a) & (searched < b)
        frames = np.arange(a, b)
        dense = np.stack([np.interp(frames, searched[here], found[here, c]) for c in range(2)], axis=1)
        out[a:b] = _widen(dense, half)
    return out


def clear_arms(character, motion: Motion, **options) -> tuple[Motion, np.ndarray]:
    """(the motion with its arms kept out of ``character``'s body, the angles [F,2] radians).

    ``options`` go to :func:`clearance_angles`. The new motion's ``source`` says what was done.
    """
    angles = clearance_angles(character, motion, **options)
    out = abduct(motion, angles)
    out.source = f"{motion.source} | arms cleared for {character.name}"
    return out, angles
