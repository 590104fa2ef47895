"""Motions: per-frame poses in a character-independent, CMU-named form.

Rotations are *canonical*: for each joint, its rotation relative to the T-pose, as a local
delta expressed in world axes of the T-pose (Z up, character facing -Y, its left at +X).
Composing them down the hierarchy gives each joint's global rotation relative to the
T-pose, ``G_j = G_parent(j) @ rotations[:, j]``; a BVH's all-zero frame is exactly identity.
:func:`aomitsuba.motion.retarget.local_rotations` maps this onto any character's rig, so one
motion file drives both the MakeHuman and the procedural character.

File format (``.npz``, ``allow_pickle=False``), ``format`` = "aomitsuba-motion", ``version`` = 1:

================  ===============  =================================================
key               shape, dtype     meaning
================  ===============  =================================================
joints            [J] str          CMU MotionBuilder-style joint names
rotations         [F,J,3,3] f32    canonical local rotations (above)
root_translation  [F,3] f32        Hips head offset from its T-pose position, in the
                                   units of ``leg_length`` (file units for BVH imports;
                                   retargeting uses only the ratio)
leg_length        [] f64           hip-to-ankle length, same units as root_translation
fps               [] f64           frames per second
labels            [F] str          motion class per frame (walk, run, skip, reach, crouch, ...)
sequence          [F] i32          sequence (clip/cycle) id per frame; CV folds use it
frame_index       [F] i32          frame number in the source
source            [] str           where it came from (file path, "synth seed=0", ...)
rest_directions   [J,3] f32        optional: unit direction of each joint's bone in the
                                   source's zero pose (canonical world axes), NaN rows
                                   where undefined; absent when the zero pose is the
                                   T-pose by construction (synthetic motions)
================  ===============  =================================================

``rest_directions`` lets retargeting match bone *directions*, not only rotations: a source
whose zero pose is not the rig's T-pose (CMU files have the legs ~20 deg apart) would
otherwise pose the rig's limbs off by that difference. Files written before it existed
(no key) load with ``rest_directions = None``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..bounded import check_npz
from ..errors import AomitsubaError, file_error

FORMAT, VERSION = "aomitsuba-motion", 1


#: leg length (m) of a motion that does not say (the synthetic library's skeleton)
DEFAULT_LEG_LENGTH = 0.85
#: what :meth:`Motion.check` accepts: frame rates, |R^T R - I| of a rotation, how far (in leg
#: lengths) the root and native joints may move from their rest positions
FPS_RANGE = (1e-3, 1e4)
ROTATION_TOLERANCE = 1e-3
MAX_TRANSLATION = 1e4


@dataclass(eq=False)
class Motion:
    """A motion in canonical form (see the module docstring for every field)."""

    joints: tuple[str, ...]
    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    labels: np.ndarray
    sequence: np.ndarray
    frame_index: np.ndarray
    source: str
    leg_length: float = DEFAULT_LEG_LENGTH
    rest_directions: np.ndarray | None = None
    parents: tuple[int, ...] | None = None
    translations: np.ndarray | None = None

    @property
    def native(self) -> bool:
        """True for a motion in a character's own joints (``parents`` given)."""
        return self.parents is not None

    def __post_init__(self):
        self.joints = tuple(self.joints)
        f, j = len(self.rotations), len(self.joints)
        self.rotations = np.asarray(self.rotations, np.float32)
        self.root_translation = np.asarray(self.root_translation, np.float32)
        self.labels = np.asarray(self.labels, dtype=str)
        self.sequence = np.asarray(self.sequence, np.int32)
        self.frame_index = np.asarray(self.frame_index, np.int32)
        shapes = {"rotations": (self.rotations.shape, (f, j, 3, 3)),
                  "root_translation": (self.root_translation.shape, (f, 3)),
                  "labels": (self.labels.shape, (f,)), "sequence": (self.sequence.shape, (f,)),
                  "frame_index": (self.frame_index.shape, (f,))}
        if self.rest_directions is not None:
            self.rest_directions = np.asarray(self.rest_directions, np.float32)
            shapes["rest_directions"] = (self.rest_directions.shape, (j, 3))
        if self.parents is not None:
            self.parents = tuple(int(p) for p in self.parents)
            if len(self.parents) != j or any(not -1 <= p < k for k, p in enumerate(self.parents)):
                raise AomitsubaError(f"motion {self.source!r}: parents must list, per joint, an "
                                     "earlier joint or -1")
        if self.translations is not None:
            if self.parents is None:
                raise AomitsubaError(f"motion {self.source!r}: translations need parents (a native motion)")
            self.translations = np.asarray(self.translations, np.float32)
            shapes["translations"] = (self.translations.shape, (f, j, 3))
        for key, (got, want) in shapes.items():
            if got != want:
                raise AomitsubaError(f"motion {self.source!r}: {key} has shape {got}, expected {want}")
        if self.rest_directions is not None:
            if np.isnan(self.rest_directions).all():
                self.rest_directions = None
            else:
                finite = np.isfinite(self.rest_directions).all(axis=1)
                norms = np.linalg.norm(self.rest_directions[finite], axis=1)
                if not np.allclose(norms, 1.0, atol=1e-4):
                    raise AomitsubaError(f"motion {self.source!r}: rest_directions rows must be "
                                         "unit vectors or NaN")

    @property
    def n_frames(self) -> int:
        return len(self.rotations)

    def check(self, where=None) -> "Motion":
        """The motion itself (for chaining) when it can be posed and baked; AomitsubaError naming
        ``where`` (default: the motion's source) with the first problem otherwise.

        Refused: no frame; fps not in ``FPS_RANGE`` (0, NaN, inf, a BVH ``Frame Time`` of
        1e-300); empty or duplicate joint names; rotations that are not rotation matrices
        (NaN/inf, all zero, scaled, reflected: |R^T R - I| > ``ROTATION_TOLERANCE`` or det <= 0);
        a non-finite or non-positive leg length; root (and native joint) translations that are
        not finite or farther than ``MAX_TRANSLATION`` leg lengths; parents that are not earlier
        joints (checked on construction). Shapes are checked on construction.
        """
        where = where or f"motion {self.source!r}"
        if self.n_frames == 0:
            raise AomitsubaError(f"{where}: has no frames")
        lo, hi = FPS_RANGE
        if not (isinstance(self.fps, (int, float, np.floating)) and lo <= self.fps <= hi):
            raise AomitsubaError(f"{where}: fps must be in [{lo:g}, {hi:g}], got {self.fps!r}")
        if len(self.joints) == 0 or any(not isinstance(n, str) or not n for n in self.joints):
            raise AomitsubaError(f"{where}: joint names must be non-empty strings")
        if len(set(self.joints)) != len(self.joints):
            dup = sorted({n for n in self.joints if self.joints.count(n) > 1})
            raise AomitsubaError(f"{where}: duplicate joint names {', '.join(dup)}")
        if not (np.isfinite(self.leg_length) and self.leg_length > 0):
            raise AomitsubaError(f"{where}: leg_length must be positive, got {self.leg_length!r}")
        r = self.rotations.astype(np.float64)
        if not np.isfinite(r).all():
            f, j = np.argwhere(~np.isfinite(r).all(axis=(2, 3)))[0]
            raise AomitsubaError(f"{where}: frame {f} joint {self.joints[j]!r}: rotation holds NaN/inf")
        err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max(axis=(2, 3))
        bad = (err > ROTATION_TOLERANCE) | (np.linalg.det(r) <= 0)
        if bad.any():
            f, j = np.argwhere(bad)[0]
            raise AomitsubaError(f"{where}: frame {f} joint {self.joints[j]!r}: not a rotation matrix "
                                 f"(|R^T R - I| = {err[f, j]:.3g}, det {np.linalg.det(r[f, j]):.3g})")
        limit = MAX_TRANSLATION * self.leg_length
        for name, t in (("root_translation", self.root_translation), ("translations", self.translations)):
            if t is None:
                continue
            ok = np.isfinite(t) & (np.abs(t) <= limit)
            if not ok.all():
                f = int(np.argwhere(~ok.reshape(len(t), -1).all(axis=1))[0, 0])
                raise AomitsubaError(f"{where}: frame {f}: {name} is not finite or beyond "
                                     f"{MAX_TRANSLATION:g} leg lengths")
        return self

    def subset(self, frames) -> "Motion":
        """The motion restricted to ``frames`` (indices, slice or boolean mask)."""
        idx = np.arange(self.n_frames)[frames]
        return Motion(self.joints, self.rotations[idx], self.root_translation[idx], self.fps,
                      self.labels[idx], self.sequence[idx], self.frame_index[idx], self.source,
                      self.leg_length, self.rest_directions, self.parents,
                      None if self.translations is None else self.translations[idx])

    def classes(self) -> dict[str, int]:
        names, counts = np.unique(self.labels, return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts)}

    def save(self, path) -> None:
        """Write atomically (temp file, then rename), so a crash never leaves half a file; a
        motion that fails :meth:`check` is refused (nothing written): imports never save one."""
        path = Path(path)
        self.check()
        optional = {} if self.rest_directions is None else {"rest_directions": self.rest_directions}
        if self.parents is not None:
            optional["parents"] = np.asarray(self.parents, np.int32)
        if self.translations is not None:
            optional["translations"] = self.translations
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # a handle: numpy adds no .npz
            np.savez_compressed(fh, format=FORMAT, version=VERSION, joints=np.array(self.joints),
                                rotations=self.rotations, root_translation=self.root_translation,
                                leg_length=self.leg_length, fps=self.fps, labels=self.labels,
                                sequence=self.sequence, frame_index=self.frame_index,
                                source=self.source, **optional)

    @classmethod
    def load(cls, path) -> "Motion":
        path = Path(path)
        check_npz(path, "motion file", "corrupt motion file")   # a regular file whose declared sizes are what it holds
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["format"]) != FORMAT:
                    raise file_error(path, f"not an aomitsuba motion (format {z['format']})")
                if int(z["version"]) != VERSION:
                    raise file_error(path, f"motion format version {int(z['version'])} unsupported")
                m = cls(tuple(str(s) for s in z["joints"]), z["rotations"], z["root_translation"],
                           float(z["fps"]), z["labels"], z["sequence"], z["frame_index"],
                        str(z["source"]), float(z["leg_length"]),
                        z["rest_directions"] if "rest_directions" in z.files else None,
                        tuple(z["parents"].tolist()) if "parents" in z.files else None,
                        z["translations"] if "translations" in z.files else None)
        except AomitsubaError as e:
            if str(e).startswith(str(path)):
                raise
            raise file_error(path, str(e)) from None
        except Exception as e:  # zip/npy corruption, missing keys
            raise file_error(path, f"corrupt motion file ({type(e).__name__}: {e})") from None
        return m.check(str(path))
