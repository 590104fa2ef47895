"""The synthetic library's degrees of freedom: the joint-angle table and its rotations.

Poses are authored as joint angles (degrees) on the degrees of freedom of :data:`JOINT_LIMITS`
and turned into canonical local deltas in world T-pose axes (Z up, facing -Y, left at +X):
each joint's rotation is the product of its DOF rotations in table order (outermost first),
``R = R_a1(s1 q1) @ R_a2(s2 q2) @ R_a3(s3 q3)``. Rows are written for the left side; a right
joint uses the same anatomical angles mirrored through the X = 0 plane (rotations about X keep
their sign, about Y and Z flip it), so both sides share one table. :func:`compose` clips the
angles to the limits (the generators of :mod:`aomitsuba.motion.synth.generators` stay inside
them by construction; the clip is a guard); :func:`joint_angles` inverts it for one joint.
"""

from __future__ import annotations

import numpy as np

from ..jointmap import CMU_JOINTS
from ..rotation import axis_rotation

# (joint, dof, axis, sign, min_deg, max_deg): factors multiply in this order per joint.
# Signs make the positive angle the anatomical one named (flexion forward, lowering, ...).
JOINT_LIMITS = (
    ("Hips", "turn", "Z", +1, -30, 30),          # pelvis yaw relative to the heading
    ("Hips", "tilt", "X", +1, -20, 60),          # forward pitch
    ("Hips", "roll", "Y", +1, -20, 20),
    ("LeftUpLeg", "flex", "X", -1, -20, 120),    # thigh forward
    ("LeftUpLeg", "abduct", "Y", -1, -15, 45),   # thigh outward
    ("LeftUpLeg", "twist", "Z", +1, -30, 30),
    ("LeftLeg", "flex", "X", +1, 0, 150),        # knee: shin backward
    ("LeftFoot", "plantar", "X", +1, -25, 50),   # toes down (negative: dorsiflexion)
    ("LeftToeBase", "extend", "X", -1, -10, 50),  # toes up
    ("LowerBack", "flex", "X", +1, -20, 40),     # bend forward
    ("LowerBack", "bend", "Y", +1, -20, 20),     # bend to the left
    ("LowerBack", "twist", "Z", +1, -30, 30),
    ("Spine", "flex", "X", +1, -20, 40),
    ("Spine", "bend", "Y", +1, -20, 20),
    ("Spine", "twist", "Z", +1, -30, 30),
    ("Spine1", "flex", "X", +1, -20, 40),
    ("Spine1", "bend", "Y", +1, -20, 20),
    ("Spine1", "twist", "Z", +1, -30, 30),
    ("Neck", "flex", "X", +1, -30, 40),
    ("Neck", "twist", "Z", +1, -40, 40),
    ("Neck1", "flex", "X", +1, -30, 40),
    ("Head", "flex", "X", +1, -30, 40),
    ("Head", "bend", "Y", +1, -30, 30),
    ("Head", "twist", "Z", +1, -60, 60),
    ("LeftShoulder", "elevate", "Y", -1, -10, 30),   # clavicle up
    ("LeftShoulder", "protract", "Z", -1, -15, 25),  # clavicle forward
    ("LeftArm", "horiz", "Z", -1, -30, 120),     # swing the lowered/raised arm forward about Z
    ("LeftArm", "flex", "X", -1, -60, 80),       # sagittal swing of the lowered arm
    ("LeftArm", "down", "Y", +1, -90, 95),       # lower from the T-pose (90: at the side)
    ("LeftForeArm", "flex", "Z", -1, 0, 150),    # elbow
    ("LeftForeArm", "twist", "X", +1, -80, 80),
    ("LeftHand", "flex", "Y", +1, -70, 70),
    ("LeftHand", "deviate", "Z", -1, -20, 30),
    ("LeftFingerBase", "curl", "Y", +1, 0, 90),
    ("LeftHandFinger1", "curl", "Y", +1, 0, 90),
    ("LThumb", "curl", "Z", -1, 0, 60),
)
_MIRROR = {"Left": "Right", "LHip": "RHip", "LThumb": "RThumb"}
_MIRROR_SIGN = {"X": 1, "Y": -1, "Z": -1}


def _mirror(joint: str) -> str | None:
    for a, b in _MIRROR.items():
        if joint.startswith(a):
            return b + joint[len(a):]
    return None


def limits_table() -> list[tuple[str, str, str, int, float, float]]:
    """All DOF rows, both sides: (joint, dof, axis, sign, min_deg, max_deg); right rows carry
    the mirrored sign."""
    rows = []
    for joint, dof, axis, sign, lo, hi in JOINT_LIMITS:
        rows.append((joint, dof, axis, sign, lo, hi))
        other = _mirror(joint)
        if other is not None:
            rows.append((other, dof, axis, sign * _MIRROR_SIGN[axis], lo, hi))
    return rows


def compose(angles: dict[tuple[str, str], np.ndarray], n: int) -> np.ndarray:
    """[n,31,3,3] canonical local rotations from DOF angles {(joint, dof): [n] degrees}
    (missing DOFs are 0). Joint keys name either side; see :func:`limits_table`."""
    out = np.broadcast_to(np.eye(3), (n, len(CMU_JOINTS), 3, 3)).copy()
    for joint, dof, axis, sign, lo, hi in limits_table():
        q = angles.get((joint, dof))
        if q is None:
            continue
        q = np.clip(np.broadcast_to(q, (n,)), lo, hi)
        k = CMU_JOINTS.index(joint)
        out[:, k] = out[:, k] @ axis_rotation(axis, np.radians(sign * q))
    return out


def joint_angles(rotations: np.ndarray, joint: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Invert :func:`compose` for one joint: ({dof: [F] degrees}, [F] residual degrees).

    ``rotations`` are [F,3,3] local deltas of ``joint``. The joint's DOF axes are completed
    to a Tait-Bryan triple (the middle angle of every table row lies within +-90 degrees),
    decomposed, and the residual is the angle about the axis without a DOF (0 if the
    rotation is one the table can express).
    """
    rows = [r for r in limits_table() if r[0] == joint]
    axes = [r[2] for r in rows]
    full = axes + [a for a in "XYZ" if a not in axes]
    # With fewer than 3 DOFs the spare axes go last; try the orders that keep the table order.
    i, j, k = ("XYZ".index(a) for a in full)
    eps = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    r = np.asarray(rotations, np.float64)
    b = np.arcsin(np.clip(eps * r[:, i, k], -1.0, 1.0))
    a = np.arctan2(-eps * r[:, j, k], r[:, k, k])
    c = np.arctan2(-eps * r[:, i, j], r[:, i, i])
    angles = np.degrees(np.stack([a, b, c]))
    out = {row[1]: angles[n] * row[3] for n, row in enumerate(rows)}
    residual = np.abs(angles[len(rows):]).max(axis=0) if len(rows) < 3 else np.zeros(len(r))
    return out, residual
