"""Resumable per-vertex AO bake of a character over motions into a :class:`Dataset`.

The dataset's frame axis is the concatenation of the motions (each restricted to ``frames``),
cut into chunks of ``chunk_frames``. :func:`bake_chunk` bakes one chunk on its own -- skin its
frames, estimate AO, write all arrays, mark it done -- so chunks can be baked in any order, by
any process. Frame g of the dataset is randomized with ``frame_key = g``, i.e. chunk c's noise
is a function of (seed, c) alone: a resumed or distributed bake is bitwise identical to an
uninterrupted one. :func:`bake` plans the dataset (create, or check and extend) and bakes every
chunk that has no marker.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence, TypedDict

import numpy as np

from ..errors import AomitsubaError
from ..motion.features import FEATURE_VERSION
from ..motion.retarget import skin
from . import adaptive as ad
from . import ao as ao_mod
from .dataset import DEFAULT_CHUNK_FRAMES, Dataset, check_chunk_frames, features_of
from .lock import store_lock
from .sampling import DEFAULT_REPLICATES, DEFAULT_SAMPLER, check_seed, check_settings


def parse_frames(spec: str | None, n_frames: int, where: str) -> np.ndarray:
    """Frame indices [k] of ``spec`` = "A:B:S" (Python slice, B exclusive; parts optional)."""
    if spec is None or spec == "":
        return np.arange(n_frames)
    parts = spec.split(":")
    if len(parts) > 3:
        raise AomitsubaError(f"{where}: frames {spec!r} is not A:B:S")
    try:
        vals = [int(p) if p.strip() else None for p in parts] + [None] * (3 - len(parts))
    except ValueError:
        raise AomitsubaError(f"{where}: frames {spec!r} is not A:B:S with integers") from None
    if len(parts) == 1:  # a single frame number
        vals = [vals[0], vals[0] + 1, 1]
    a, b, s = vals
    a, b, s = (0 if a is None else a), (n_frames if b is None else b), (1 if s is None else s)
    if s <= 0 or a < 0 or b <= a:
        raise AomitsubaError(f"{where}: frames {spec!r} selects nothing (need 0 <= A < B, S > 0)")
    if a >= n_frames or b > n_frames:
        raise AomitsubaError(f"{where}: frames {spec!r} out of range (the motion has {n_frames} frames)")
    return np.arange(a, b, s)


def motion_hash(motion) -> str:
    """16 hex digits identifying a (selected) motion's content."""
    h = hashlib.sha256()
    for a in (motion.rotations, motion.root_translation, motion.sequence, motion.frame_index):
        h.update(np.ascontiguousarray(a).tobytes())
    if motion.native:  # canonical motions hash as before
        h.update(np.asarray(motion.parents, np.int32).tobytes())
        if motion.translations is not None:
            h.update(np.ascontiguousarray(motion.translations).tobytes())
    h.update("\0".join(motion.joints).encode())
    h.update("\0".join(map(str, motion.labels)).encode())
    return h.hexdigest()[:16]


class BakeSettings(TypedDict):
    """The settings a dataset records and a resumed bake must match (``dataset.SETTINGS``)."""

    spp: int                      # samples per vertex (an adaptive bake: min_spp, the floor)
    sampler: str                  # "sobol" | "independent"
    replicates: int               # K, behind the standard error
    seed: int
    variant: str                  # the Mitsuba variant
    epsilon: float                # ray offset (m), from the rest pose
    max_distance: float | None    # None: unbounded
    ground: bool
    feature_version: int
    target_error: float | None    # adaptive sampling (bake.adaptive); None: fixed spp
    min_spp: int | None
    max_spp: int | None


#: The one table of bake-setting defaults: what a scene file's ``[bake]`` table starts from
#: (its keys are the keys that table allows, ``aomitsuba.bake.scene``); ``bake()``'s keywords and the
#: sampler / replicates / chunk size / adaptive constants it takes its values from agree.
DEFAULT_BAKE = {"spp": 1024, "seed": 0, "sampler": DEFAULT_SAMPLER, "replicates": DEFAULT_REPLICATES,
                "chunk_frames": DEFAULT_CHUNK_FRAMES, "max_distance": math.inf, "ground": False,
                "frames": None, "variant": None, "target_error": None,  # target_error: adaptive
                "min_spp": ad.Adaptive.min_spp, "max_spp": ad.Adaptive.max_spp}

#: :data:`DEFAULT_BAKE` as a dataset records it (:class:`BakeSettings`), for the keys a reader
#: needs to bake more of the same: an unbounded ``max_distance`` is None, and ``epsilon`` None
#: stands for the bake's own (``ao.mesh_epsilon`` of the rest pose). Validation assumes these
#: for an ``Inputs`` built from arrays and for keys a dataset lacks (``validate.inputs``).
RECORDED_DEFAULTS = {**{k: DEFAULT_BAKE[k] for k in ("seed", "sampler", "replicates")}, "epsilon": None,
                     "max_distance": None if math.isinf(DEFAULT_BAKE["max_distance"]) else DEFAULT_BAKE["max_distance"],
                     **{k: DEFAULT_BAKE[k] for k in ("ground", "variant")}}


def bake_settings(character, spp: "int | ad.Adaptive", seed: int = 0, sampler: str = DEFAULT_SAMPLER,
                  replicates: int = DEFAULT_REPLICATES, variant: str | None = None,
                  max_distance: float = math.inf, ground: bool = False) -> BakeSettings:
    """The settings a dataset records and checks on resume (see ``dataset.SETTINGS``).

    ``spp``: samples per vertex, or an :class:`~aomitsuba.bake.adaptive.Adaptive` for an
    adaptive bake (recorded as its target_error, min_spp, max_spp, with ``spp`` = min_spp).
    """
    adaptive = None
    if isinstance(spp, ad.Adaptive):
        adaptive, spp = spp.check(replicates), spp.min_spp
    elif not isinstance(spp, int) or isinstance(spp, bool):
        raise AomitsubaError(f"spp must be an integer or adaptive settings, got {spp!r}")
    check_settings(spp, sampler, replicates)
    seed = check_seed(seed)
    if not max_distance > 0:
        raise AomitsubaError(f"max_distance must be positive, got {max_distance}")
    return BakeSettings(**{"spp": int(spp), "sampler": sampler, "replicates": int(replicates), "seed": int(seed),
            "variant": ao_mod.resolve_variant(variant),
            "epsilon": ao_mod.mesh_epsilon(character.vertices),  # rest pose: one value per character
            "max_distance": None if math.isinf(max_distance) else float(max_distance),
            "ground": bool(ground), "feature_version": FEATURE_VERSION,
            "target_error": None if adaptive is None else float(adaptive.target_error),
            "min_spp": None if adaptive is None else adaptive.min_spp,
            "max_spp": None if adaptive is None else adaptive.max_spp})


def adaptive_of(attrs) -> "ad.Adaptive | None":
    """The dataset's adaptive sampling settings (None for a fixed-spp bake)."""
    if attrs.get("target_error") is None:
        return None
    return ad.Adaptive(float(attrs["target_error"]), int(attrs["min_spp"]), int(attrs["max_spp"]))


@dataclass
class Plan:
    """An opened dataset and the selected motion of each of its entries."""

    dataset: Dataset
    motions: dict[int, object]  # entry index -> Motion (frames already selected)
    corrupt: tuple = ()         # finished chunks that failed their checksums: baked again


def plan(character, motions: Sequence, out, settings: dict, frames: str | None = None,
         chunk_frames: int = DEFAULT_CHUNK_FRAMES) -> Plan:
    """Create ``out`` or open it (refusing another character or settings); add new motions.

    A motion already in the dataset (same content over the same frames) is resumed, not added.
    A bake finishes every unfinished chunk, so it must be given every motion those chunks hold
    (:func:`_refuse_unresumable`): otherwise it is refused before the store changes, and the
    bake that left them can still resume.
    """
    if not motions:
        raise AomitsubaError("no motion to bake")
    selected = []
    for m in motions:
        m.check()   # never bake NaN, scaled or zero rotations, absurd fps or translations
        idx = parse_frames(frames, m.n_frames, f"motion {m.source!r}")
        selected.append(m.subset(idx))
        if len(idx):  # pose one frame first: a character the motion cannot drive writes nothing
            skin(character, selected[-1].subset(slice(0, 1)), backend="numpy")
    out = Path(out)
    if (out / "zarr.json").exists():
        ds = Dataset.open(out, "r+")
        ds.check_compatible(character, settings)
        corrupt = tuple(ds.verify())   # damaged finished chunks are baked again, not trusted
        _refuse_unresumable(ds, selected, corrupt)
        ds.forget_chunks(corrupt)
    elif out.exists() and any(out.iterdir()):
        raise AomitsubaError(f"{out}: exists and is not an aomitsuba dataset")
    else:
        corrupt = ()
        if out.exists():
            out.rmdir()
        feature_dim = features_of(selected[0].subset(slice(0, 1)), settings).shape[1]
        ds = Dataset.create(out, character, settings, selected[0].joints, feature_dim, chunk_frames,
                            parents=selected[0].parents)
    by_entry = {}
    for m in selected:
        key = motion_hash(m)
        entry = ds.find_motion(key)
        if entry is None:
            entry = ds.add_motion(m.source, frames or ":", key, m.n_frames, m.joints, m.labels,
                                  m.rest_directions, m.leg_length, m.fps, m.parents)
            ds.set_sequence_count(entry["index"], len(np.unique(m.sequence)))
        elif "rest_directions" not in entry:  # baked before entries kept them: record now
            ds.set_posing(entry["index"], m.rest_directions, m.leg_length, m.fps)
        by_entry[entry["index"]] = m
    return Plan(ds, by_entry, corrupt)


def _refuse_unresumable(ds: Dataset, selected, corrupt) -> None:
    """AomitsubaError, before anything is written, when chunks this bake would have to bake
    (unfinished, corrupt, or the last one if it is partial and motions are added) hold frames
    of a motion entry that is not among ``selected``: planning on would leave a dataset that
    neither this bake nor the one that started those chunks can finish."""
    given = {motion_hash(m) for m in selected}
    entries = ds.attrs["motions"]
    todo = set(ds.pending_chunks()) | set(corrupt)
    if ds.n_frames % ds.chunk_frames and any(ds.find_motion(k) is None for k in given):
        todo.add(ds.n_chunks - 1)   # appended frames grow the last chunk: it is baked again
    missing = {}
    for c in sorted(todo):
        start, stop = ds.chunk_range(c)
        for e in entries:
            if e["offset"] < stop and e["offset"] + e["count"] > start and e.get("hash") not in given:
                missing.setdefault(e["index"], (e, c))
    if missing:
        shown = "; ".join(f"{e.get('source')!r} (frames {e.get('frames', ':')}, in chunk {c})" for e, c in missing.values())
        raise AomitsubaError(f"{ds.path}: this bake would have to bake chunks (unfinished ones, or the partial "
                             f"last one that new motions extend) holding frames of motions not given: {shown}; "
                             "give those motions too; nothing was changed")


def bake_chunk(dataset: Dataset, chunk: int, character, motions: dict, scene=None) -> dict:
    """Bake and write one chunk; returns its stats (frames, rays, seconds).

    Args:
        dataset: opened "r+", already planned.
        motions: entry index -> selected Motion, for every entry the chunk touches.
        scene: an :class:`~aomitsuba.bake.ao.VertexScene` of the character to reuse.
    """
    a = dataset.attrs
    start, stop = dataset.chunk_range(chunk)
    if scene is None:
        scene = make_scene(character, a)
    classes = {c: i for i, c in enumerate(a["classes"])}
    t0 = time.perf_counter()
    adaptive = adaptive_of(a)
    average = ad.ring_average(character.faces, character.n_vertices) if adaptive else None
    parts = {k: [] for k in dataset.arrays}
    native = "parents" in a
    rays = 0
    for entry in a["motions"]:
        lo, hi = max(start, entry["offset"]), min(stop, entry["offset"] + entry["count"])
        if lo >= hi:
            continue
        if entry["index"] not in motions:
            raise AomitsubaError(f"chunk {chunk} needs motion {entry['source']!r}, which was not given")
        m = motions[entry["index"]].subset(np.arange(lo, hi) - entry["offset"])
        verts, normals = skin(character, m)
        common = dict(seed=a["seed"], max_distance=_max_distance(a), sampler=a["sampler"],
                      replicates=a["replicates"], epsilon=a["epsilon"], scene=scene)
        for i in range(len(verts)):
            if adaptive is None:
                v, n = ao_mod.vertex_ao(verts[i], normals[i], character.faces, a["spp"],
                                        frame_key=lo + i, **common)
                rays += character.n_vertices * a["spp"]
            else:
                v, n, spp, r = ad.adaptive_vertex_ao(verts[i], normals[i], character.faces, adaptive,
                                                     frame_key=lo + i, average=average, **common)
                parts["sample_count"].append(spp)
                rays += r
            parts["ao"].append(v)
            parts["std_error"].append(n)
        seq_ids = {s: k for k, s in enumerate(np.unique(motions[entry["index"]].sequence))}
        parts["features"].append(features_of(m, a))
        parts["rotations"].append(m.rotations)
        parts["root_translation"].append(m.root_translation)
        if native:
            parts["translations"].append(np.zeros((len(m.rotations), len(m.joints), 3), np.float32)
                                         if m.translations is None else m.translations)
        parts["labels"].append(np.array([classes[str(x)] for x in m.labels], np.int16))
        parts["sequence"].append(np.array([entry["sequence_offset"] + seq_ids[s] for s in m.sequence]))
        parts["frame_index"].append(m.frame_index)
        parts["source"].append(np.full(hi - lo, entry["index"], np.int16))
    arrays = {k: (np.stack(v) if k in ("ao", "std_error", "sample_count") else np.concatenate(v))
              for k, v in parts.items()}
    seconds = time.perf_counter() - t0
    stats = {"frames": stop - start, "rays": int(rays), "seconds": round(seconds, 3)}
    dataset.write_chunk(chunk, arrays, stats)
    return stats


def _max_distance(attrs) -> float:
    return math.inf if attrs["max_distance"] is None else float(attrs["max_distance"])


def make_scene(character, attrs) -> ao_mod.VertexScene:
    """The reusable Mitsuba scene of a dataset's bake: the character, and with ``ground`` a
    floor at the rest pose's lowest point (the soles: motions keep the feet at that height)."""
    floor = float(np.min(character.vertices[:, 2])) if attrs["ground"] else None
    return ao_mod.VertexScene(character.faces, character.n_vertices, attrs["variant"], ground=floor)


@dataclass
class Progress:
    """What a progress callback sees: once after planning, then after each chunk."""

    frames_done: int      # finished frames of the dataset
    frames_total: int
    frames_this_run: int
    rays_this_run: int
    seconds: float        # wall time of this run so far


@dataclass
class Summary:
    path: str
    frames_total: int
    frames_baked: int     # in this run
    chunks_baked: int
    rays: int
    seconds: float
    corrupt_chunks: tuple = ()   # re-baked because they failed their checksums

    @property
    def rays_per_second(self) -> float:
        return self.rays / self.seconds if self.seconds > 0 else 0.0

    @property
    def seconds_per_frame(self) -> float:
        return self.seconds / self.frames_baked if self.frames_baked else 0.0


def bake(character, motions: Sequence, out, spp: "int | ad.Adaptive", seed: int = 0, frames: str | None = None,
         sampler: str = DEFAULT_SAMPLER, replicates: int = DEFAULT_REPLICATES,
         variant: str | None = None, max_distance: float = math.inf, ground: bool = False,
         chunk_frames: int = DEFAULT_CHUNK_FRAMES,
         progress: Callable[[Progress], None] | None = None) -> Summary:
    """Bake (or resume, or extend) ``out`` with ``motions`` (each restricted to ``frames``).

    Rerunning the same call resumes at the first unfinished chunk; adding motions appends
    them; another character or other settings are refused. A motion is identified by its
    content over the selected frames, so other ``frames`` of a motion already in the dataset
    are appended as another motion. ``spp``: samples per vertex, or an
    :class:`~aomitsuba.bake.adaptive.Adaptive` (per-vertex counts to a target standard error,
    stored as the dataset's ``sample_count``). One process at a time may write a dataset: the bake holds
    its :func:`~aomitsuba.bake.lock.store_lock`, and a second one refuses (chunks may be baked
    by many processes of one distributed bake, see ``bake.distributed``).
    """
    settings = bake_settings(character, spp, seed, sampler, replicates, variant, max_distance, ground)
    chunk_frames = check_chunk_frames(chunk_frames)
    for m in motions:   # before the lock file is made: a refused bake leaves nothing
        m.check()
    with store_lock(out) as lock:
        return _bake_locked(character, motions, out, settings, frames, chunk_frames, progress, lock)


def _bake_locked(character, motions, out, settings, frames, chunk_frames, progress, lock) -> Summary:
    p = plan(character, motions, out, settings, frames, chunk_frames)
    ds = p.dataset
    pending = ds.pending_chunks()
    scene = make_scene(character, ds.attrs) if pending else None
    done = int(ds.done_mask().sum())
    t0 = time.perf_counter()
    frames_run = rays = 0
    if progress is not None:
        progress(Progress(done, ds.n_frames, 0, 0, 0.0))
    for c in pending:
        lock.check()   # the lock file still ours: no second bake took a new one
        stats = bake_chunk(ds, c, character, p.motions, scene)
        frames_run += stats["frames"]
        rays += stats["rays"]
        if progress is not None:
            progress(Progress(done + frames_run, ds.n_frames, frames_run, rays, time.perf_counter() - t0))
    return Summary(str(ds.path), ds.n_frames, frames_run, len(pending), rays, time.perf_counter() - t0,
                   p.corrupt)
