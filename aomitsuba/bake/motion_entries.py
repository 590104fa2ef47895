"""The motions of a bake dataset (:class:`MotionEntries`, a part of
:class:`~aomitsuba.bake.dataset.Dataset`): the attrs ``motions`` entries a bake plans, and the
Motions that re-pose the finished frames.

Entries: one per added motion, in order (``index``), with its ``source``, ``frames`` spec,
content ``hash``, its frames' ``offset`` and ``count`` on the dataset's frame axis, its sequence
ids' ``sequence_offset`` and ``n_sequences``, and the re-posing keys below. A bake plans a
motion with :meth:`~MotionEntries.add_motion` (arrays grown first, then the attrs) and resumes
one it finds by hash (:meth:`~MotionEntries.find_motion`).

Re-posing: :meth:`~MotionEntries.motions` rebuilds the finished frames as one
:class:`~aomitsuba.motion.Motion` per motion entry, so each keeps its own ``rest_directions``
(the limb correction of a mocap whose zero pose is not the T-pose, ``motion.retarget``) and
``leg_length`` (root translation scale): a dataset may mix motions whose rest directions
differ (BVH clips of different subjects). ``rest_directions`` is stored as [J] rows of 3
floats, ``null`` for a row's undefined (NaN) entries, or ``null`` for a motion without them
(synthetic ones). Datasets written before these keys existed rebuild with ``rest_directions``
None, ``leg_length`` 0.85 and ``fps`` 30 (the Motion defaults); re-running their bake command
with the same motions records the keys (it traces no rays when the dataset is complete).
"""

from __future__ import annotations

import numpy as np

from ..errors import AomitsubaError
from ..motion import DEFAULT_LEG_LENGTH, Motion


def _posing(rest_directions, leg_length: float, fps: float) -> dict:
    """A motion entry's re-posing keys, JSON-safe (NaN -> null; float32 values round-trip)."""
    rest = None
    if rest_directions is not None:
        rest = [[float(x) if np.isfinite(x) else None for x in row]
                for row in np.asarray(rest_directions, np.float32)]
    return {"rest_directions": rest, "leg_length": float(leg_length), "fps": float(fps)}


def _rest_from_json(rows) -> np.ndarray | None:
    if rows is None:
        return None
    return np.array([[np.nan if x is None else x for x in row] for row in rows], np.float32)


class MotionEntries:
    """The motion entries of a :class:`~aomitsuba.bake.dataset.Dataset` (a mixin: the dataset
    provides ``path``, ``_group``, ``attrs``, ``arrays``, ``_read``, the array properties and
    ``_need_writable``)."""

    def find_motion(self, content_hash: str) -> dict | None:
        for entry in self._group.attrs["motions"]:
            if entry["hash"] == content_hash:
                return entry
        return None

    def add_motion(self, source: str, frames: str, content_hash: str, count: int,
                   joints, labels, rest_directions=None, leg_length: float = DEFAULT_LEG_LENGTH,
                   fps: float = 30.0, parents=None) -> dict:
        """Append a motion of ``count`` frames to the plan; returns its entry (with ``offset``).

        ``rest_directions`` [J,3] (or None), ``leg_length`` and ``fps`` are the motion's own,
        kept so :meth:`motions` can re-pose its frames."""
        self._need_writable()
        a = self.attrs
        if list(joints) != a["joints"]:
            raise AomitsubaError(f"motion {source!r} has joints {', '.join(joints)}; the dataset "
                                 f"{self.path} has {', '.join(a['joints'])}")
        if (None if parents is None else [int(p) for p in parents]) != a.get("parents"):
            kind = {True: "a native motion (its character's own joints)", False: "canonical"}
            raise AomitsubaError(f"motion {source!r} is {kind[parents is not None]}; the dataset "
                                 f"{self.path} holds {kind['parents' in a]} motions of another hierarchy"
                                 if parents is not None and "parents" in a else
                                 f"motion {source!r} is {kind[parents is not None]}; the dataset "
                                 f"{self.path} is {kind['parents' in a]}")
        entries = a["motions"]
        seq_offset = max([e["sequence_offset"] + e["n_sequences"] for e in entries], default=0)
        entry = {"index": len(entries), "source": source, "frames": frames, "hash": content_hash,
                 "offset": a["n_frames"], "count": int(count), "sequence_offset": int(seq_offset),
                 "n_sequences": 0, **_posing(rest_directions, leg_length, fps)}
        classes = list(a["classes"]) + sorted(set(map(str, labels)) - set(a["classes"]))
        # Arrays first, then the plan: arrays longer than the plan are harmless.
        n = a["n_frames"] + int(count)
        for name in self.arrays:
            arr = self._group[name]
            arr.resize((n, *arr.shape[1:]))
        self._update_attrs({"motions": entries + [entry], "classes": classes, "n_frames": n})
        return entry

    def set_posing(self, index: int, rest_directions, leg_length: float, fps: float) -> None:
        """Record entry ``index``'s re-posing keys (datasets baked before they existed)."""
        self._need_writable()
        entries = self.attrs["motions"]
        entries[index].update(_posing(rest_directions, leg_length, fps))
        self._update_attrs({"motions": entries})

    def set_sequence_count(self, index: int, n_sequences: int) -> None:
        entries = self.attrs["motions"]
        entries[index]["n_sequences"] = int(n_sequences)
        self._update_attrs({"motions": entries})

    def motions(self) -> list:
        """The finished frames as Motions that re-pose them: one per run of frames of one motion
        entry, in dataset order (concatenated, frame i poses finished row i), each with its
        entry's ``rest_directions``, ``leg_length`` and ``fps``; ``sequence`` holds the
        dataset's sequence ids, ``source`` the entry's source."""
        entries = {e["index"]: e for e in self.attrs["motions"]}
        joints = tuple(self.attrs["joints"])
        src = self._read("source")
        arrays = {k: getattr(self, k) for k in ("rotations", "root_translation", "labels", "sequence",
                                                 "frame_index")}
        parents = self.attrs.get("parents")
        moved = self._read("translations") if parents is not None else None
        cuts = np.flatnonzero(src[1:] != src[:-1]) + 1
        out = []
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(src)]):
            if a == b:
                continue
            e = entries[int(src[a])]
            out.append(Motion(joints, arrays["rotations"][a:b], arrays["root_translation"][a:b],
                              float(e.get("fps", 30.0)), arrays["labels"][a:b], arrays["sequence"][a:b],
                              arrays["frame_index"][a:b], e["source"], float(e.get("leg_length", DEFAULT_LEG_LENGTH)),
                              _rest_from_json(e.get("rest_directions")), parents,
                              None if moved is None else moved[a:b]))
        return out
