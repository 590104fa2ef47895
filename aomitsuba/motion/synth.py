"""Synthetic motion library: seeded, parametric walking, running, skipping, reaching, crouching,
and on request a range-of-motion class (``rom``) that sweeps every DOF over its limits.

Poses are authored as joint angles (degrees) on the degrees of freedom of :data:`JOINT_LIMITS`
and turned into canonical local deltas in world T-pose axes (Z up, facing -Y, left at +X):
each joint's rotation is the product of its DOF rotations in table order (outermost first),
``R = R_a1(s1 q1) @ R_a2(s2 q2) @ R_a3(s3 q3)``. Rows are written for the left side; a right
joint uses the same anatomical angles mirrored through the X = 0 plane (rotations about X keep
their sign, about Y and Z flip it), so both sides share one table.

Each sequence (2-4 s at 30 fps) runs a few cycles of one class. Per cycle the generator draws
its parameters (cadence, stride, arm swing, elbow bend, reach target, crouch depth, ...);
between cycle boundaries they blend with a smoothstep in phase, so every angle is C1 in time.
Angles are clipped to the limits (the generators stay inside them by construction; the clip
is a guard). The root height keeps the lower ankle on the ground (a smooth maximum over the
legs, nominal thigh/shin lengths) plus a flight/hop term; the root moves along the heading.
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError
from . import Motion
from .jointmap import CMU_JOINTS, CMU_PARENTS
from .rotation import axis_rotation

CLASSES = ("walk", "run", "skip", "reach", "crouch")  # the default library (the paper's kinds)
EXTRA_CLASSES = ("rom",)  # range of motion: on request, to widen the library's coverage
FPS = 30.0
THIGH, SHIN = 0.43, 0.42  # nominal segment lengths (m); leg_length = THIGH + SHIN
SEQUENCE_SECONDS = (2.0, 4.0)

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


# ---------------------------------------------------------------------------------- helpers

def _bump(phase, centre, kappa):
    """Periodic smooth bump in [0,1] peaking at ``centre`` (cycles); larger kappa = narrower."""
    return np.exp(kappa * (np.cos(2 * np.pi * (phase - centre)) - 1.0))


def _smoothstep(u):
    return u * u * (3.0 - 2.0 * u)


class _Cycles:
    """Per-cycle parameters blended with a smoothstep between cycle boundaries (C1 in phase)."""

    def __init__(self, rng, n_cycles: int, ranges: dict[str, tuple[float, float]]):
        self.values = {k: rng.uniform(lo, hi, n_cycles + 1) for k, (lo, hi) in ranges.items()}

    def __call__(self, name: str, phase):
        v = self.values[name]
        k = np.clip(np.floor(phase).astype(int), 0, len(v) - 2)
        u = np.clip(phase - k, 0.0, 1.0)
        return v[k] + (v[k + 1] - v[k]) * _smoothstep(u)


def _phase(freq: _Cycles, n: int, start: float) -> np.ndarray:
    """[n] cycle phase integrating the per-cycle cadence (Hz) at :data:`FPS`."""
    phase = np.empty(n)
    phase[0] = start
    for i in range(1, n):
        phase[i] = phase[i - 1] + freq("freq", phase[i - 1]) / FPS
    return phase


def _softmax(a, b, tau=0.01):
    m = np.maximum(a, b)
    return m + tau * np.log(np.exp((a - m) / tau) + np.exp((b - m) / tau))


def _gait(angles, phase, hip_mean, hip_amp, knee_stance, knee_swing, swing_kappa, ankle, toe):
    """Leg angles of a periodic gait; the right leg runs half a cycle behind the left."""
    for side, offset in (("Left", 0.0), ("Right", 0.5)):
        p = phase + offset
        # Hip flexion peaks at heel strike (p = 0.25); the knee bends a little in loading
        # response and a lot in mid-swing; the ankle pushes off before toe-off.
        angles[(f"{side}UpLeg", "flex")] = hip_mean + hip_amp * np.sin(2 * np.pi * p)
        angles[(f"{side}Leg", "flex")] = (3.0 + knee_stance * _bump(p, 0.37, 8.0)
                                          + knee_swing * _bump(p, 0.05, swing_kappa))
        angles[(f"{side}Foot", "plantar")] = ankle * (_bump(p, 0.85, 6.0) - 0.5 * _bump(p, 0.6, 6.0))
        angles[(f"{side}ToeBase", "extend")] = toe * _bump(p, 0.8, 8.0)


def _arms_swing(angles, phase, down, swing, elbow, elbow_swing, horiz=5.0):
    """Arms lowered to the sides, swinging opposite to the legs."""
    for side, offset in (("Left", 0.5), ("Right", 0.0)):
        s = np.sin(2 * np.pi * (phase + offset))
        angles[(f"{side}Arm", "down")] = down
        angles[(f"{side}Arm", "flex")] = 5.0 + swing * s
        angles[(f"{side}Arm", "horiz")] = horiz
        angles[(f"{side}ForeArm", "flex")] = elbow + elbow_swing * (0.5 + 0.5 * s)
        angles[(f"{side}ForeArm", "twist")] = -20.0
        angles[(f"{side}FingerBase", "curl")] = 15.0
        angles[(f"{side}HandFinger1", "curl")] = 20.0


# ---------------------------------------------------------------------------------- classes
# Each returns (angles {(joint, dof): [n]}, speed [n] m/s along the heading, lift [n] m).

def _walk(rng, n):
    cyc = _Cycles(rng, 16, {"freq": (0.8, 1.05), "stride": (0.8, 1.2), "arm": (8, 28),
                            "elbow": (10, 25), "down": (78, 86), "lean": (0, 6)})
    ph = _phase(cyc, n, rng.uniform())
    stride, lean = cyc("stride", ph), cyc("lean", ph)
    hip_amp = 21.0 * stride
    a = {("Hips", "tilt"): lean, ("Hips", "turn"): 5.0 * stride * np.sin(2 * np.pi * ph),
         ("Hips", "roll"): 3.0 * np.sin(4 * np.pi * ph)}
    _gait(a, ph, 8.0, hip_amp, 15.0, 55.0 * stride, 2.5, 14.0, 22.0)
    _arms_swing(a, ph, cyc("down", ph), cyc("arm", ph), cyc("elbow", ph), 12.0)
    a[("Spine1", "twist")] = -4.0 * stride * np.sin(2 * np.pi * ph)
    a[("Neck", "flex")] = -lean
    speed = 4 * (THIGH + SHIN) * np.sin(np.radians(hip_amp)) * cyc("freq", ph)
    return a, speed, np.zeros(n)


def _run(rng, n):
    cyc = _Cycles(rng, 16, {"freq": (1.2, 1.45), "stride": (0.85, 1.15), "arm": (20, 35),
                            "elbow": (75, 95), "down": (68, 80), "lean": (6, 12)})
    ph = _phase(cyc, n, rng.uniform())
    stride, lean = cyc("stride", ph), cyc("lean", ph)
    hip_amp = 28.0 * stride
    a = {("Hips", "tilt"): lean, ("Hips", "turn"): 7.0 * np.sin(2 * np.pi * ph),
         ("Hips", "roll"): 4.0 * np.sin(4 * np.pi * ph)}
    _gait(a, ph, 18.0 + lean, hip_amp, 25.0, 75.0 * stride, 2.0, 22.0, 25.0)
    _arms_swing(a, ph, cyc("down", ph), cyc("arm", ph), cyc("elbow", ph), 15.0, horiz=12.0)
    a[("Spine1", "twist")] = -8.0 * np.sin(2 * np.pi * ph)
    a[("Spine", "flex")] = 0.5 * lean
    a[("Neck", "flex")] = -lean
    speed = 1.4 * 4 * (THIGH + SHIN) * np.sin(np.radians(hip_amp)) * cyc("freq", ph)
    lift = 0.06 * stride * _bump(2 * ph, 0.5, 2.0)  # flight phase twice per stride
    return a, speed, lift


def _skip(rng, n):
    cyc = _Cycles(rng, 16, {"freq": (0.9, 1.15), "knee_lift": (55, 80), "arm": (30, 55),
                            "elbow": (40, 70), "hop": (0.05, 0.11), "down": (65, 80)})
    ph = _phase(cyc, n, rng.uniform())
    lift_amp = cyc("knee_lift", ph)
    a = {("Hips", "roll"): 4.0 * np.sin(2 * np.pi * ph), ("Hips", "tilt"): 4.0}
    for side, offset in (("Left", 0.0), ("Right", 0.5)):
        p = ph + offset
        # Step-hop: this leg's knee drive at p = 0.25 while the other leg hops.
        drive = _bump(p, 0.25, 2.5)
        a[(f"{side}UpLeg", "flex")] = -10.0 + lift_amp * drive
        a[(f"{side}Leg", "flex")] = 8.0 + 1.3 * lift_amp * drive + 15.0 * _bump(p, 0.7, 6.0)
        a[(f"{side}Foot", "plantar")] = 25.0 * _bump(p, 0.62, 5.0) - 10.0 * drive
        a[(f"{side}ToeBase", "extend")] = 20.0 * _bump(p, 0.6, 8.0)
    # Arms: the arm opposite the driving knee swings forward and up.
    _arms_swing(a, ph + 0.25, cyc("down", ph), cyc("arm", ph), cyc("elbow", ph), 20.0)
    a[("Spine1", "twist")] = -6.0 * np.sin(2 * np.pi * (ph + 0.25))
    speed = 1.1 * (THIGH + SHIN) * cyc("freq", ph) * (1.0 + 0.2 * np.cos(4 * np.pi * ph))
    lift = cyc("hop", ph) * _bump(2 * ph, 0.0, 1.5)
    return a, speed, lift


def _standing(a, weight_shift, knee):
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        a[(f"{side}UpLeg", "flex")] = 4.0 + knee * 0.5
        a[(f"{side}UpLeg", "abduct")] = 3.0 + sign * weight_shift
        a[(f"{side}Leg", "flex")] = knee
        a[(f"{side}Foot", "plantar")] = -0.4 * knee
    a[("Hips", "roll")] = weight_shift


def _reach(rng, n):
    cycles = 8
    cyc = _Cycles(rng, cycles, {"freq": (0.4, 0.65)})
    ph = _phase(cyc, n, 0.0)  # start at rest, arms down
    k = np.clip(np.floor(ph).astype(int), 0, cycles)
    env = 0.5 - 0.5 * np.cos(2 * np.pi * ph)  # 0 at each cycle boundary, C1
    side = rng.integers(0, 3, cycles + 1)  # 0: left, 1: right, 2: both
    target = {"horiz": rng.uniform(30, 100, (cycles + 1, 2)),
              "down": rng.uniform(-60, 40, (cycles + 1, 2)),
              "elbow": rng.uniform(0, 40, (cycles + 1, 2)),
              "flex": rng.uniform(-10, 20, (cycles + 1, 2))}
    rest = {"horiz": 5.0, "down": 82.0, "elbow": 15.0, "flex": 3.0}
    a: dict = {}
    _standing(a, 4.0 * np.sin(np.pi * ph), 8.0 * env)
    lean = np.zeros(n)
    twist = np.zeros(n)
    for s, name in enumerate(("Left", "Right")):
        active = (side[k] == s) | (side[k] == 2)
        e = env * active
        a[(f"{name}Arm", "horiz")] = rest["horiz"] + e * (target["horiz"][k, s] - rest["horiz"])
        a[(f"{name}Arm", "down")] = rest["down"] + e * (target["down"][k, s] - rest["down"])
        a[(f"{name}Arm", "flex")] = rest["flex"] + e * (target["flex"][k, s] - rest["flex"])
        a[(f"{name}ForeArm", "flex")] = rest["elbow"] + e * (target["elbow"][k, s] - rest["elbow"])
        a[(f"{name}Shoulder", "elevate")] = 15.0 * e * (target["down"][k, s] < 0)
        a[(f"{name}Shoulder", "protract")] = 15.0 * e * target["horiz"][k, s] / 100.0
        a[(f"{name}Hand", "flex")] = -15.0 * e
        a[(f"{name}FingerBase", "curl")] = 10.0 + 10.0 * (1 - e)
        a[(f"{name}HandFinger1", "curl")] = 10.0 + 15.0 * (1 - e)
        # Lean towards low, far targets; turn the chest towards a one-handed reach.
        lean = lean + e * np.clip(target["down"][k, s], 0, None) * 0.25
        twist = twist + e * (side[k] == s) * (1.0 if s == 0 else -1.0) * 12.0
    for spine in ("LowerBack", "Spine", "Spine1"):
        a[(spine, "flex")] = lean / 3.0
        a[(spine, "twist")] = twist / 3.0
    a[("Head", "flex")] = 0.5 * lean
    return a, np.zeros(n), np.zeros(n)


def _crouch(rng, n):
    cycles = 8
    cyc = _Cycles(rng, cycles, {"freq": (0.3, 0.5)})
    ph = _phase(cyc, n, 0.0)  # start standing
    k = np.clip(np.floor(ph).astype(int), 0, cycles)
    env = 0.5 - 0.5 * np.cos(2 * np.pi * ph)
    depth = rng.uniform(70, 140, cycles + 1)[k] * env   # knee flexion at the bottom
    arms = rng.uniform(0.6, 1.0, cycles + 1)[k] * env   # how far the arms come forward
    lean = rng.uniform(10, 30, cycles + 1)[k] * env
    tilt = 0.15 * depth
    a = {("Hips", "tilt"): tilt}
    for side in ("Left", "Right"):
        # Thigh flexion relative to the tilted pelvis; shin leans forward, heel down.
        a[(f"{side}UpLeg", "flex")] = 3.0 + 0.8 * depth + tilt
        a[(f"{side}UpLeg", "abduct")] = 4.0 + 0.1 * depth
        a[(f"{side}Leg", "flex")] = 3.0 + depth
        a[(f"{side}Foot", "plantar")] = -np.minimum(0.2 * depth, 25.0)
        a[(f"{side}Arm", "down")] = 84.0 - arms * 74.0
        a[(f"{side}Arm", "horiz")] = 5.0 + arms * 80.0
        a[(f"{side}ForeArm", "flex")] = 15.0 + arms * 20.0
        a[(f"{side}FingerBase", "curl")] = 15.0
        a[(f"{side}HandFinger1", "curl")] = 20.0
    for spine in ("LowerBack", "Spine", "Spine1"):
        a[(spine, "flex")] = lean / 3.0
    a[("Neck", "flex")] = -0.5 * lean - 0.5 * tilt
    return a, np.zeros(n), np.zeros(n)


def _rom(rng, n):
    """Range of motion, as captured to train a rig: every DOF of both sides ranges over its
    whole table interval. At each cycle boundary each DOF draws, with probability 1/2, a
    uniform angle within its limits and otherwise returns to its T-pose value (0, or the
    nearest limit), so poses mix exercised and resting joints; smoothstep in between."""
    cycles = 8  # at most 0.8 Hz x 4 s of them are used
    cyc = _Cycles(rng, cycles, {"freq": (0.4, 0.8)})
    ph = _phase(cyc, n, 0.0)
    k = np.clip(np.floor(ph).astype(int), 0, cycles - 1)
    u = _smoothstep(np.clip(ph - k, 0.0, 1.0))
    a = {}
    for joint, dof, _, _, lo, hi in limits_table():
        if joint == "Hips":  # a rigid turn of the whole body; the AO does not see it
            continue
        drawn = rng.uniform(size=cycles + 1) < 0.5
        v = np.where(drawn, rng.uniform(lo, hi, cycles + 1), np.clip(0.0, lo, hi))
        a[(joint, dof)] = v[k] + (v[k + 1] - v[k]) * u
    return a, np.zeros(n), np.zeros(n)


_GENERATORS = {"walk": _walk, "run": _run, "skip": _skip, "reach": _reach, "crouch": _crouch,
               "rom": _rom}


# ---------------------------------------------------------------------------------- assembly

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
    unknown = [c for c in classes if c not in _GENERATORS]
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
            angles, speed, lift = _GENERATORS[cls](rng, n)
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
