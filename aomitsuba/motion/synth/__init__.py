"""Synthetic motion library: seeded, parametric walking, running, skipping, reaching, crouching,
and on request a range-of-motion class (``rom``) that sweeps every DOF over its limits.

Poses are joint angles on the DOF table of :mod:`.dofs` (``JOINT_LIMITS``, ``compose``,
``joint_angles``), made per class by the generators of :mod:`.generators`; this module
assembles them into the library. Each sequence (2-4 s at 30 fps) runs a few cycles of one
class, with a random heading (turning slowly while the class moves). The root height keeps the
lower ankle on the ground (a smooth maximum over the legs, nominal thigh/shin lengths) plus a
flight/hop term; the root moves along the heading.
"""

from __future__ import annotations

import numpy as np

from ...errors import AomitsubaError
from .. import Motion
from ..jointmap import CMU_JOINTS, CMU_PARENTS
from ..rotation import axis_rotation
from .dofs import compose
from .generators import FPS, GENERATORS, SHIN, THIGH

CLASSES = ("walk", "run", "skip", "reach", "crouch")  # the default library (the paper's kinds)
EXTRA_CLASSES = ("rom",)  # range of motion: on request, to widen the library's coverage
SEQUENCE_SECONDS = (2.0, 4.0)


def _softmax(a, b, tau=0.01):
    m = np.maximum(a, b)
    return m + tau * np.log(np.exp((a - m) / tau) + np.exp((b - m) / tau))


def _lengths(rng, total: int) -> list[int]:
    """Split ``total`` frames into sequences of about 2-4 s."""
    lo, hi = (int(s * FPS) for s in SEQUENCE_SECONDS)
    count = max(1, int(round(total / ((lo + hi) / 2))))
    w = rng.uniform(lo, hi, count)
    sizes = np.floor(w / w.sum() * total).astype(int)
    sizes[: total - sizes.sum()] += 1
    return [int(s) for s in sizes if s > 0]


def _root(rotations, heading, speed, lift):
    """[n,3] root translation: lower ankle on the ground, forward along the heading."""
    g = np.empty_like(rotations)
    for k, p in enumerate(CMU_PARENTS):
        g[:, k] = rotations[:, k] if p < 0 else g[:, p] @ rotations[:, k]
    heights = []
    for side in ("Left", "Right"):
        thigh = g[:, CMU_JOINTS.index(f"{side}UpLeg"), 2, 2]  # z of G @ (0,0,1) = cos of tilt
        shin = g[:, CMU_JOINTS.index(f"{side}Leg"), 2, 2]
        heights.append(THIGH * thigh + SHIN * shin)
    z = _softmax(*heights) - (THIGH + SHIN) + lift
    forward = np.stack([np.sin(heading), -np.cos(heading)], -1)  # R_z(heading) @ (0,-1)
    xy = np.cumsum(forward * speed[:, None] / FPS, axis=0)
    xy -= xy[0]
    return np.concatenate([xy, z[:, None]], -1)


MAX_FRAMES = 1_000_000


def synthesize(frames: int = 4130, seed: int = 0, classes=CLASSES) -> Motion:
    """A seeded synthetic motion library.

    Args:
        frames: total frames, split as evenly as possible over ``classes``.
        seed: the same seed gives the same motion.
        classes: any of :data:`CLASSES` and :data:`EXTRA_CLASSES`, in the order they appear
            in the output.
    Returns:
        A Motion at 30 fps over all 31 canonical joints; each class comes as several
        sequences of about 2-4 s, labelled with the class and a sequence id.
    """
    classes = tuple(classes)
    unknown = [c for c in classes if c not in GENERATORS]
    if unknown or not classes:
        raise AomitsubaError(f"unknown motion class(es) {', '.join(unknown) or '(none given)'}; "
                             f"choose from {', '.join(CLASSES + EXTRA_CLASSES)}")
    if len(set(classes)) != len(classes):
        raise AomitsubaError(f"motion classes listed twice: {', '.join(classes)}")
    if frames < len(classes):
        raise AomitsubaError(f"{frames} frames cannot cover {len(classes)} classes")
    if frames > MAX_FRAMES:   # rotations alone are 1.1 kB a frame
        raise AomitsubaError(f"{frames} frames is more than a motion library needs (at most "
                             f"{MAX_FRAMES:,}, about {MAX_FRAMES * 1116 / 1e9:.0f} GB of rotations)")
    rng = np.random.default_rng(seed)
    per_class = [frames // len(classes) + (i < frames % len(classes)) for i in range(len(classes))]
    rots, roots, labels, seqs, index = [], [], [], [], []
    seq_id = 0
    for cls, total in zip(classes, per_class):
        for n in _lengths(rng, total):
            angles, speed, lift = GENERATORS[cls](rng, n)
            heading_rate = rng.uniform(-0.25, 0.25) if speed.any() else 0.0
            heading = rng.uniform(-np.pi, np.pi) + heading_rate * np.arange(n) / FPS
            r = compose(angles, n)
            r[:, 0] = axis_rotation("Z", heading) @ r[:, 0]  # heading is free, not a joint limit
            rots.append(r)
            roots.append(_root(r, heading, speed, lift))
            labels += [cls] * n
            seqs.append(np.full(n, seq_id))
            index.append(np.arange(n))
            seq_id += 1
    return Motion(CMU_JOINTS, np.concatenate(rots), np.concatenate(roots), FPS, np.array(labels),
                  np.concatenate(seqs), np.concatenate(index),
                  f"synth seed={seed} classes={','.join(classes)}", THIGH + SHIN)
