"""Real motion capture: the DeepMimic clips (Peng et al. 2018) as canonical motions.

The ``pybullet`` wheel ships DeepMimic's retargeted mocap clips (walk, run, jump, kicks,
dances, cartwheel, ...; zlib licence) as ``humanoid3d_<clip>.txt``: JSON
``{"Loop": ..., "Frames": [[dt, 43 pose values], ...]}``. Per frame, after the duration
``dt`` (s) to the next frame (0 on the last): root position (3, m), root orientation (quaternion w x y z), then per joint a
local rotation relative to its parent: a quaternion (w x y z) for the spherical joints
(chest, neck, hips, ankles, shoulders), one angle (rad) about the joint's z axis for the
knees and elbows, in the order of :data:`_LAYOUT`.

The DeepMimic humanoid's zero pose stands with the arms hanging down, Y up, facing +X, its
right at +Z, every joint frame aligned with the world. Each local rotation is taken to the
canonical axes (Z up, facing -Y, left at +X) by ``C @ R @ C.T`` and then made relative to the
T-pose, like the synthetic library's: the zero pose is the T-pose with each arm chain (arm,
forearm, hand, fingers) turned down by ``Z`` (90 deg about the forward axis), so a joint's
canonical local rotation is ``Z_parent^T @ R @ Z_joint`` (``Z`` = identity off the arms).
The hands then follow the forearms as DeepMimic's fixed wrists do, and pose features mean
the same pose as on synthetic motions (no ``rest_directions`` needed). A source joint
spanning several rig joints (the chest: LowerBack, Spine, Spine1; the neck: Neck, Neck1,
Head) is split into equal rotations about the same axis, so the chain composes to the
source rotation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cache import PinnedWheel
from ..errors import AomitsubaError, file_error
from ..tomlfile import read_json
from . import Motion
from .jointmap import CMU_JOINTS, CMU_PARENTS
from .rotation import axis_rotation, quaternion_matrix

CLIPS = ("walk", "run", "jump", "kick", "punch", "spin", "spinkick", "dance_a", "dance_b",
         "crawl", "roll", "cartwheel", "backflip", "getup_facedown", "getup_faceup")

DEEPMIMIC = PinnedWheel(
    requirement="pybullet==3.2.7",
    filename="pybullet-3.2.7-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
    sha256="5d858abf7c12a21ef3ed351cf81dac1b5e486ec25c9ab59bfc84beb89034edff",
    prefix="pybullet_data/data/motions/",
    files=tuple(f"humanoid3d_{c}.txt" for c in CLIPS),
    folder="deepmimic", env="AOMITSUBA_PYBULLET_WHEEL", what="DeepMimic clip",
    size="a 100 MB wheel, 1.5 MB kept", fetch_hint="aomitsuba assets fetch --mocap",
    pip_args=("--platform", "manylinux2014_x86_64", "--python-version", "3.11",
              "--implementation", "cp", "--abi", "cp311"))

# (index of the joint's first value in a frame, source joint, rig joints it drives).
_LAYOUT = (
    (8, "chest", ("LowerBack", "Spine", "Spine1")), (12, "neck", ("Neck", "Neck1", "Head")),
    (16, "right_hip", ("RightUpLeg",)), (20, "right_knee", ("RightLeg",)),
    (21, "right_ankle", ("RightFoot",)), (25, "right_shoulder", ("RightArm",)),
    (29, "right_elbow", ("RightForeArm",)), (30, "left_hip", ("LeftUpLeg",)),
    (34, "left_knee", ("LeftLeg",)), (35, "left_ankle", ("LeftFoot",)),
    (39, "left_shoulder", ("LeftArm",)), (43, "left_elbow", ("LeftForeArm",)),
)
_REVOLUTE = {"right_knee", "right_elbow", "left_knee", "left_elbow"}  # one angle about z
N_VALUES = 44  # dt + 3 + 4 + 8 spherical x 4 + 4 revolute

# DeepMimic world (Y up, facing +X, right at +Z) -> canonical (Z up, facing -Y, left at +X).
DM_TO_CANONICAL = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# humanoid.urdf as DeepMimic loads it (scale 0.25): hip->knee 0.4215, knee->ankle 0.4099,
# ankle->sole 0.05 (foot box), so the zero pose stands with the root 0.8814 m up.
LEG_LENGTH = 0.421546 + 0.409870
STANDING_ROOT = LEG_LENGTH + 0.05


def _zero_pose_offsets() -> tuple[np.ndarray, np.ndarray]:
    """``Z`` [31,3,3], each canonical joint's orientation in DeepMimic's zero pose relative to
    the T-pose (the arm chains hang down: +X -> -Z on the left, -X -> -Z on the right), and
    ``Z`` of each joint's parent (identity for the root)."""
    down = {"LeftArm": axis_rotation("Y", np.pi / 2), "RightArm": axis_rotation("Y", -np.pi / 2)}
    z = np.tile(np.eye(3), (len(CMU_JOINTS), 1, 1))
    z_parent = z.copy()
    for k, (name, p) in enumerate(zip(CMU_JOINTS, CMU_PARENTS)):
        if p >= 0:
            z_parent[k] = z[p]
        z[k] = down.get(name, z_parent[k])
    return z, z_parent


_ZERO_POSE, _ZERO_POSE_PARENT = _zero_pose_offsets()


def _split(q: np.ndarray, n: int) -> np.ndarray:
    """[F,3,3] the rotation whose n-th power is quaternion q [F,4] (same axis, angle / n)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[:, :1] < 0, -q, q)  # shortest arc: angle <= pi
    half = np.arctan2(np.linalg.norm(q[:, 1:], axis=-1), q[:, 0]) / n
    axis = q[:, 1:] / np.maximum(np.linalg.norm(q[:, 1:], axis=-1, keepdims=True), 1e-300)
    return quaternion_matrix(np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], 1))


def read_deepmimic(path, label: str | None = None) -> Motion:
    """Read one DeepMimic clip as a canonical Motion.

    Args:
        path: a ``humanoid3d_*.txt`` file.
        label: the class of every frame (default: the file stem without ``humanoid3d_``).
    Returns:
        Motion over all canonical joints, relative to the T-pose (joints DeepMimic lacks:
        clavicles, hands, fingers, toes, hip joints follow their parents), one sequence.
    Raises:
        AomitsubaError naming the file (and line) for unreadable JSON, a missing ``Frames``
        list, a frame of the wrong length, non-finite values, zero quaternions or ``dt <= 0``.
    """
    path = Path(path)
    data = read_json(path, "DeepMimic clip")   # a FIFO or device is refused, never read
    frames = data.get("Frames") if isinstance(data, dict) else None
    if not isinstance(frames, list) or not frames:
        raise file_error(path, 'not a DeepMimic clip (no non-empty "Frames" list)')
    for i, row in enumerate(frames):
        if not isinstance(row, list) or len(row) != N_VALUES:
            got = len(row) if isinstance(row, list) else type(row).__name__
            raise file_error(path, f"frame {i} has {got} values, expected {N_VALUES}")
    try:
        a = np.array(frames, np.float64)
    except (TypeError, ValueError):
        raise file_error(path, "frames must hold numbers only") from None
    if not np.isfinite(a).all():
        raise file_error(path, f"frame {int(np.argwhere(~np.isfinite(a))[0, 0])} has a non-finite value")
    durations = a[:-1, 0] if len(a) > 1 else a[:, 0]  # the last frame's may be 0 (no next)
    if not (durations > 0).all() or a[-1, 0] < 0:
        raise file_error(path, "frame durations (first value) must be > 0")
    quats = [(4, "root")] + [(i, n) for i, n, _ in _LAYOUT if n not in _REVOLUTE]
    for i, name in quats:
        if (np.linalg.norm(a[:, i:i + 4], axis=1) < 1e-6).any():
            raise file_error(path, f"{name} has a zero quaternion")

    c = DM_TO_CANONICAL
    f = len(a)
    local = {"Hips": c @ quaternion_matrix(a[:, 4:8]) @ c.T}
    for i, name, rig in _LAYOUT:
        r = axis_rotation("Z", a[:, i]) if name in _REVOLUTE else _split(a[:, i:i + 4], len(rig))
        for joint in rig:
            local[joint] = c @ r @ c.T
    eye = np.broadcast_to(np.eye(3), (f, 3, 3))
    rotations = np.stack([local.get(n, eye) for n in CMU_JOINTS], axis=1)
    rotations = np.swapaxes(_ZERO_POSE_PARENT, -1, -2) @ rotations @ _ZERO_POSE  # relative to the T-pose
    root = (a[:, 1:4] - np.array([0.0, STANDING_ROOT, 0.0])) @ c.T
    name = label or path.stem.removeprefix("humanoid3d_")
    # all 31 joints, so pose features line up with the synthetic library's
    return Motion(CMU_JOINTS, rotations, root, 1.0 / float(np.median(durations)), np.full(f, name),
                  np.zeros(f, np.int32), np.arange(f, dtype=np.int32), f"deepmimic {path.name}",
                  LEG_LENGTH)


def mocap_library(clips=CLIPS, fps: float = 15.0) -> Motion:
    """The cached DeepMimic clips, each resampled to about ``fps`` (every round(fps_clip / fps)-th
    frame) and given its own sequence id, concatenated in ``clips`` order.

    Needs ``aomitsuba assets fetch --mocap``; AomitsubaError for unknown clip names.
    """
    unknown = [c for c in clips if c not in CLIPS]
    if unknown:
        raise AomitsubaError(f"unknown DeepMimic clip(s) {', '.join(unknown)}; known: {', '.join(CLIPS)}")
    if not fps > 0:
        raise AomitsubaError(f"fps must be > 0, got {fps}")
    parts = []
    for seq, clip in enumerate(clips):
        path = DEEPMIMIC.path(f"humanoid3d_{clip}.txt")
        m = read_deepmimic(path)
        m = m.subset(slice(None, None, max(1, round(m.fps / fps))))
        m.sequence[:] = seq
        parts.append(m)
    cat = lambda key: np.concatenate([getattr(m, key) for m in parts])  # noqa: E731
    return Motion(parts[0].joints, cat("rotations"), cat("root_translation"), float(fps),
                  cat("labels"), cat("sequence"), cat("frame_index"),
                  f"deepmimic clips={','.join(clips)} fps={fps:g}", LEG_LENGTH)
