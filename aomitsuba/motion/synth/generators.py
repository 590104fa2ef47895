"""The synthetic library's movement generators, one per motion class (walk, run, skip, reach,
crouch, rom), each ``(rng, n) -> (angles {(joint, dof): [n] degrees}, speed [n] m/s along the
heading, lift [n] m)`` on the DOFs of :mod:`aomitsuba.motion.synth.dofs`.

Per cycle a generator draws its parameters (cadence, stride, arm swing, elbow bend, reach
target, crouch depth, ...); between cycle boundaries they blend with a smoothstep in phase, so
every angle is C1 in time. The phase integrates the per-cycle cadence at :data:`FPS`; speeds
use the nominal leg segments :data:`THIGH` and :data:`SHIN`.
"""

from __future__ import annotations

import numpy as np

from .dofs import limits_table

FPS = 30.0
THIGH, SHIN = 0.43, 0.42  # nominal segment lengths (m); leg_length = THIGH + SHIN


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


GENERATORS = {"walk": _walk, "run": _run, "skip": _skip, "reach": _reach, "crouch": _crouch,
              "rom": _rom}
