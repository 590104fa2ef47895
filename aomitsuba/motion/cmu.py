"""The shipped real-motion library: 50 clips of the CMU motion capture database, canonical form.

Subjects 1, 3, 5, 6 and 7 (playground climbing and jumps, walking on uneven terrain, modern
dance, basketball dribbling, walking), converted once from Character Creator-named BVH files
by ``scripts/convert_cmu.py`` (built-in joint map and T-pose reference,
:mod:`aomitsuba.motion.transfer`; the T-pose frame prepended to ten clips dropped; 60 -> 30 fps)
into :data:`LIBRARY`. Credit (CMU's terms, also in the file): :data:`CREDIT`.

Library file (``.npz``, ``allow_pickle=False``), ``format`` = "aomitsuba-cmu-library", version 1:
``joints`` [J] str; ``quaternions`` [F,J,4] f32 canonical rotations (w, x, y, z); ``root_translation``
[F,3] f32 (cm, Z up); ``clip`` [F] i16 row of the clip table; ``frame_index`` [F] i32 (frame of
the 60 fps source); ``rest_directions`` [J,3] f32; ``leg_length`` (cm); ``fps``; ``clips`` JSON
(per clip: file, subject, trial, class, description, source_frames, dropped_tpose_frames);
``credit``, ``licence``, ``source`` str.

:func:`cmu_library` gives one sequence per clip, labelled ``"<class>:s<subject>"``
(:func:`label_class`, :func:`label_subject`), so a hold-out by subject is a label pattern
(``"*:s3"``).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..bounded import check_npz
from ..errors import AomitsubaError, file_error
from . import Motion
from .bvh import read_bvh
from .rotation import matrix_quaternion, quaternion_matrix
from .transfer import bvh_to_motion, leading_tpose_frames

FORMAT, VERSION = "aomitsuba-cmu-library", 1
LIBRARY = Path(__file__).parent / "data" / "cmu.npz"
CREDIT = ("The data used in this project was obtained from mocap.cs.cmu.edu. "
          "The database was created with funding from NSF EIA-0196217.")
LICENCE = ("CMU: free for use in research projects; may be included in commercially-sold "
           "products, but not resold directly, even in converted form.")
CLASSES = ("walk", "dance", "basketball", "climb")


def clip_class(description: str) -> str:
    """The motion class of a CMU clip from its description: walk, dance, basketball or climb
    (the playground clips: climbing, jumping, dangling)."""
    d = description.lower()
    for key, cls in (("playground", "climb"), ("dance", "dance"), ("basketball", "basketball"),
                     ("walk", "walk")):
        if key in d:
            return cls
    raise AomitsubaError(f"no motion class for the CMU clip description {description!r}")


def label_class(label: str) -> str:
    """``"dance:s5" -> "dance"`` (a label without a subject is its own class)."""
    return str(label).split(":s")[0]


def label_subject(label: str) -> int | None:
    """``"dance:s5" -> 5``; None for labels without a subject."""
    head, sep, tail = str(label).rpartition(":s")
    return int(tail) if sep and tail.isdigit() else None


def rotation_quaternions(r: np.ndarray) -> np.ndarray:
    """[...,4] unit quaternions (w, x, y, z), w >= 0, of rotation matrices [...,3,3]."""
    shape = r.shape[:-2]
    xyzw = matrix_quaternion(r).reshape(-1, 4)
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(shape + (4,))


def read_library(path=LIBRARY) -> dict:
    """The library file's arrays (see the module docstring); errors name the file."""
    path = Path(path)
    if not path.exists():
        raise file_error(path, "no such CMU library file")
    check_npz(path, "CMU library file", "corrupt CMU library")
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != FORMAT or int(z["version"]) != VERSION:
                raise file_error(path, f"not a version {VERSION} {FORMAT} file")
            out = {k: z[k] for k in z.files}
    except AomitsubaError:
        raise
    except Exception as e:  # zip/npy corruption, missing keys
        raise file_error(path, f"corrupt CMU library ({type(e).__name__}: {e})") from None
    out["clips"] = json.loads(str(out["clips"]))
    return out


def library_clips(path=LIBRARY) -> list[dict]:
    """The clip table: one dict per clip (file, subject, trial, class, description, ...)."""
    return read_library(path)["clips"]


def _parse_list(values, what: str, cast=str) -> list:
    if values is None:
        return []
    if isinstance(values, str):
        values = [v for v in values.split(",") if v.strip()]
    try:
        return [cast(str(v).strip()) for v in values]
    except ValueError:
        raise AomitsubaError(f"{what} must be a comma-separated list, got {values!r}") from None


def cmu_library(subjects=None, clips=None, fps: float = 30.0, path=LIBRARY) -> Motion:
    """The shipped CMU clips as one Motion: one sequence per clip (ids 0.. in table order),
    labels ``"<class>:s<subject>"``, resampled to about ``fps`` (every round(30 / fps)-th
    frame; the motion's fps is the rate that gives).

    Args:
        subjects: subject numbers to keep (ints or "1,5,6"); None: all.
        clips: clip names to keep ("005_02" or "005_02.bvh", list or comma-separated); None: all.
        fps: target rate, <= the library's 30 fps.
    """
    lib = read_library(path)
    table = lib["clips"]
    base_fps = float(lib["fps"])
    if not 0 < fps <= base_fps:
        raise AomitsubaError(f"fps must be in (0, {base_fps:g}], got {fps}")
    want_subjects = set(_parse_list(subjects, "subjects", int))
    want_clips = {c.removesuffix(".bvh") for c in _parse_list(clips, "clips")}
    names = [c["file"].removesuffix(".bvh") for c in table]
    unknown = sorted(want_clips - set(names))
    if unknown:
        raise AomitsubaError(f"unknown CMU clip(s) {', '.join(unknown)}; known: {', '.join(names)}")
    unknown = sorted(want_subjects - {c["subject"] for c in table})
    if unknown:
        raise AomitsubaError(f"unknown CMU subject(s) {', '.join(map(str, unknown))}; known: "
                             f"{', '.join(map(str, sorted({c['subject'] for c in table})))}")
    chosen = [i for i, c in enumerate(table)
              if (not want_subjects or c["subject"] in want_subjects)
              and (not want_clips or names[i] in want_clips)]
    if not chosen:
        raise AomitsubaError("no CMU clip matches both --subjects and --clips")
    step = max(1, round(base_fps / fps))
    rows, seq, labels = [], [], []
    for s, i in enumerate(chosen):
        r = np.flatnonzero(lib["clip"] == i)[::step]
        rows.append(r)
        seq.append(np.full(len(r), s, np.int32))
        labels.append(np.full(len(r), f"{table[i]['class']}:s{table[i]['subject']}"))
    rows = np.concatenate(rows)
    rotations = quaternion_matrix(lib["quaternions"][rows])
    desc = f"cmu subjects={','.join(map(str, sorted(want_subjects))) or 'all'}"
    if want_clips:
        desc += f" clips={','.join(sorted(want_clips))}"
    return Motion(tuple(str(j) for j in lib["joints"]), rotations, lib["root_translation"][rows],
                  base_fps / step, np.concatenate(labels), np.concatenate(seq),
                  lib["frame_index"][rows], f"{desc} fps={base_fps / step:g} ({CREDIT})",
                  float(lib["leg_length"]), lib["rest_directions"])


def convert_folder(folder, fps: float = 30.0) -> dict:
    """Convert the raw clips of ``folder`` (its ``clips.csv`` and BVH files, as in
    ``../shared/mocap/cmu/``) to the library's arrays (see the module docstring): built-in
    Character Creator map and T-pose, leading T-pose frames dropped, every
    round(source_fps / fps)-th frame kept. Every clip must share one skeleton (same joints,
    rest directions and leg length); AomitsubaError otherwise."""
    folder = Path(folder)
    table_path = folder / "clips.csv"
    if not table_path.exists():
        raise file_error(table_path, "no clip table (clips.csv)")
    with open(table_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    parts, table = {k: [] for k in ("quaternions", "root_translation", "clip", "frame_index")}, []
    first = None
    for i, row in enumerate(rows):
        bvh = read_bvh(folder / row["file"])
        m = bvh_to_motion(bvh, label=clip_class(row["description"]))
        skip = leading_tpose_frames(m)
        step = max(1, round(m.fps / fps))
        keep = np.arange(skip, m.n_frames, step)
        if first is None:
            first = m
        elif m.joints != first.joints or m.leg_length != first.leg_length or not np.array_equal(
                m.rest_directions, first.rest_directions, equal_nan=True):
            raise file_error(folder / row["file"], "another skeleton than the first clip's")
        parts["quaternions"].append(rotation_quaternions(m.rotations[keep]).astype(np.float32))
        parts["root_translation"].append(m.root_translation[keep])
        parts["clip"].append(np.full(len(keep), i, np.int16))
        parts["frame_index"].append(m.frame_index[keep])
        table.append({"file": row["file"], "subject": int(row["subject"]), "trial": int(row["trial"]),
                      "class": clip_class(row["description"]), "description": row["description"],
                      "source_frames": int(m.n_frames), "dropped_tpose_frames": skip})
        source_fps = m.fps
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out.update(joints=np.array(first.joints), rest_directions=first.rest_directions,
               leg_length=first.leg_length,
               fps=round(source_fps / max(1, round(source_fps / fps)), 2),  # frame time 0.016667 s
               clips=json.dumps(table), credit=CREDIT, licence=LICENCE,
               source=f"CMU mocap, Character Creator BVH ({len(table)} clips), "
                      f"built-in map and T-pose (aomitsuba.motion.transfer)")
    return out


def write_library(arrays: dict, path=LIBRARY) -> None:
    """Write :func:`convert_folder`'s arrays atomically as a library file."""
    with atomic_path(Path(path)) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, format=FORMAT, version=VERSION, **arrays)
