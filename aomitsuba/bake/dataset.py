"""The baked ground-truth store: a zarr v3 group chunked along frames, resumable chunk by chunk.

Layout of ``DS/`` (every array is chunked ``chunk_frames`` frames at a time, so one bake
chunk is exactly one zarr chunk file per array):

=================  ================  =====================================================
array              shape, dtype      meaning
=================  ================  =====================================================
ao                 [F,V] float16     per-vertex AO in [0,1] (character vertex order)
std_error          [F,V] float16     its standard error (replicate estimate, see bake.ao)
features           [F,P] float32     ``motion.features.pose_features`` of the frame
rotations          [F,J,3,3] f32     the motion's canonical joint rotations (attrs joints)
root_translation   [F,3] float32     the motion's root translation (m, before retargeting)
labels             [F] int16         index into attrs ``classes`` (walk, run, ...)
sequence           [F] int32         sequence id, unique across the dataset's motions
frame_index        [F] int32         the frame's number in its source motion
source             [F] int16         index into attrs ``motions`` (which motion it came from)
sample_count       [F,V] uint16      adaptive bakes only: the samples behind each AO value
                                     (``bake.adaptive``; a fixed bake's are all ``spp``)
=================  ================  =====================================================

Precision: float16 for AO and its error. Its step is 2^-11 ~ 0.00049 on [0.5, 1) (finer below),
so rounding adds at most 0.00024 and 0.00014 RMS (step / sqrt 12); the 1024-spp GT noise is
~0.0032 RMS, so the rounding changes the total error by about 0.1 % (measured on the body in
reports/bench_bake.md). float16 halves the store against float32.

Atomicity: a bake chunk writes all its arrays, then its marker ``done/<chunk>.json`` (last);
readers see only frames of marked chunks, and each marker holds the chunk's checksums
(:mod:`aomitsuba.bake.chunks`).

Attributes (``zarr.json``): format, version, character, character_hash, n_vertices, the bake
settings (spp, sampler, replicates, seed, variant, epsilon, max_distance, ground; for an
adaptive bake target_error, min_spp, max_spp, and spp is min_spp, the fewest samples a vertex
has; all three null for a fixed bake), joints,
feature_version, feature_dim, classes, motions (one entry per added motion: source, frames,
content hash, offset, count, sequence offset, and what re-posing its frames needs besides the
arrays: ``leg_length``, ``fps`` and ``rest_directions``), n_frames, chunk_frames, versions.

Re-posing: :meth:`Dataset.motions` rebuilds the finished frames as one Motion per motion
entry, each with its own ``rest_directions``, ``leg_length`` and ``fps`` (stored form and old
datasets: :mod:`aomitsuba.bake.motion_entries`).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import zarr

from ..atomic import atomic_path
from ..bounded import regular_file
from ..errors import AomitsubaError, file_error
from ..motion.features import FEATURE_VERSION, pose_features
from ..plain import versions
from .chunks import DIGEST_KEY, ChunkMarkers, attrs_digest
from .motion_entries import MotionEntries

FORMAT, VERSION = "aomitsuba-bake", 1
DEFAULT_CHUNK_FRAMES = 16
MAX_CHUNK_FRAMES = 1024  # a chunk is posed and held in memory at once
MAX_METADATA = 64 << 20  # bytes of zarr.json: a store's attributes are a few MB at most
AO_DTYPE = "float16"
SETTINGS = ("spp", "sampler", "replicates", "seed", "variant", "epsilon", "max_distance", "ground",
            "feature_version", "target_error", "min_spp", "max_spp")
ADAPTIVE_SETTINGS = ("target_error", "min_spp", "max_spp")  # null (absent in old datasets): fixed spp
_FRAME_ARRAYS = ("ao", "std_error", "features", "rotations", "root_translation", "labels",
                 "sequence", "frame_index", "source")


NATIVE_ARRAYS = ("translations",)  # [F,J,3] f32: datasets of native motions (attrs ``parents``)


def _frame_arrays(attrs) -> tuple[str, ...]:
    return (_FRAME_ARRAYS + (("sample_count",) if attrs.get("target_error") is not None else ())
            + (NATIVE_ARRAYS if "parents" in attrs else ()))


def check_chunk_frames(chunk_frames) -> int:
    """``chunk_frames`` as an int in [1, ``MAX_CHUNK_FRAMES``]; AomitsubaError otherwise."""
    if isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int) \
            or not 1 <= chunk_frames <= MAX_CHUNK_FRAMES:
        raise AomitsubaError(f"chunk_frames must be an integer in [1, {MAX_CHUNK_FRAMES}], got {chunk_frames!r}")
    return int(chunk_frames)



def features_of(motion, settings: dict) -> np.ndarray:
    """[F,P] pose features of ``motion`` as a dataset with ``settings`` stores them: with a
    ground plane they carry the root tilt and height."""
    return pose_features(motion, with_root=bool(settings["ground"]))

class Dataset(ChunkMarkers, MotionEntries):
    """A baked dataset on disk. Create with :meth:`create`, open with :meth:`open`.

    The array properties (``ao``, ``features``, ...) return the finished frames only, in
    dataset order; ``ao`` and ``std_error`` come back as float32.
    """

    def __init__(self, path: Path, group, writable: bool):
        self.path = Path(path)
        self._group = group
        self.writable = writable

    # -- creation / opening ------------------------------------------------------------------

    @classmethod
    def create(cls, path, character, settings: dict, joints, feature_dim: int,
               chunk_frames: int = DEFAULT_CHUNK_FRAMES, parents=None) -> "Dataset":
        """A new, empty dataset for ``character`` baked with ``settings`` (keys ``SETTINGS``).
        ``parents`` [J]: the joints' hierarchy of native motions (:attr:`Motion.native`): the
        dataset then also stores their ``translations`` [F,J,3] and re-poses them natively."""
        path = Path(path)
        if path.exists():
            raise file_error(path, "already exists")
        check_chunk_frames(chunk_frames)
        settings = {k: None for k in ADAPTIVE_SETTINGS} | dict(settings)
        missing = [k for k in SETTINGS if k not in settings]
        if missing:
            raise AomitsubaError(f"bake settings lack {', '.join(missing)}")
        # Built beside its destination and renamed into place: a crash leaves no half dataset.
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.creating-{os.getpid()}")
        if tmp.exists():
            shutil.rmtree(tmp)
        g = zarr.open_group(str(tmp), mode="w-", zarr_format=3)
        v, j, c = character.n_vertices, len(joints), chunk_frames
        spec = {"ao": ((v,), AO_DTYPE, np.nan), "std_error": ((v,), AO_DTYPE, np.nan),
                "features": ((feature_dim,), "float32", np.nan),
                "rotations": ((j, 3, 3), "float32", np.nan),
                "root_translation": ((3,), "float32", np.nan), "labels": ((), "int16", -1),
                "sequence": ((), "int32", -1), "frame_index": ((), "int32", -1),
                "source": ((), "int16", -1)}
        if settings["target_error"] is not None:
            spec["sample_count"] = ((v,), "uint16", 0)
        if parents is not None:
            spec["translations"] = ((j, 3), "float32", np.nan)
        for name, (tail, dtype, fill) in spec.items():
            g.create_array(name, shape=(0, *tail), chunks=(c, *tail), dtype=dtype, fill_value=fill)
        (tmp / "done").mkdir()
        attrs = {"format": FORMAT, "version": VERSION, "character": character.name,
                 "character_hash": character.content_hash, "n_vertices": int(v),
                 **{k: settings[k] for k in SETTINGS}, "joints": list(joints),
                 "feature_dim": int(feature_dim), "classes": [], "motions": [], "n_frames": 0,
                 "chunk_frames": int(c), "ao_dtype": AO_DTYPE, "versions": versions()}
        if parents is not None:
            attrs["parents"] = [int(p) for p in parents]
        g.attrs.update({**attrs, DIGEST_KEY: attrs_digest(attrs)})
        try:
            os.rename(tmp, path)
        except OSError:  # someone else created it meanwhile
            shutil.rmtree(tmp, ignore_errors=True)
            raise file_error(path, "already exists") from None
        return cls.open(path, "r+")

    @classmethod
    def open(cls, path, mode: str = "r") -> "Dataset":
        """Open an existing dataset (``mode`` "r" or "r+")."""
        path = Path(path)
        if not (path / "zarr.json").is_file():
            raise file_error(path, "no such dataset (expected a zarr v3 group from `aomitsuba bake`)")
        if regular_file(path / "zarr.json") > MAX_METADATA:
            raise file_error(path / "zarr.json", f"holds over {MAX_METADATA:,} bytes of metadata; refused")
        try:
            g = zarr.open_group(str(path), mode=mode, zarr_format=3)
            fmt, ver = g.attrs.get("format"), g.attrs.get("version")
        except Exception as e:  # malformed metadata
            raise file_error(path, f"unreadable dataset ({type(e).__name__}: {e})") from None
        if fmt != FORMAT:
            raise file_error(path, f"not an aomitsuba bake dataset (format {fmt!r})")
        if ver != VERSION:
            raise file_error(path, f"dataset format version {ver} unsupported (expected {VERSION})")
        try:
            missing = [a for a in _frame_arrays(g.attrs) if a not in g]
        except Exception as e:  # an array's zarr.json is garbage
            raise file_error(path, f"unreadable array metadata ({type(e).__name__}: {e})") from None
        if missing:
            raise file_error(path, f"dataset lacks arrays {', '.join(missing)}")
        ds = cls(path, g, mode != "r")
        ds._check_structure()   # specific messages first; any other edit fails the checksum
        ds.check_attrs()
        return ds

    def _check_structure(self) -> None:
        """One-line errors for attributes and array shapes a reader would trip over."""
        try:
            a = self.attrs
            shapes = {n: tuple(self._group[n].shape) for n in self.arrays}
        except Exception as e:  # a garbage array zarr.json
            raise file_error(self.path, f"unreadable array metadata ({type(e).__name__}: {e})") from None

        def is_int(x, lo):
            return isinstance(x, int) and not isinstance(x, bool) and x >= lo
        for key, lo in (("n_frames", 0), ("chunk_frames", 1), ("n_vertices", 1), ("feature_dim", 1)):
            if not is_int(a.get(key), lo):
                raise file_error(self.path, f"attribute {key!r} must be an integer >= {lo}, got {a.get(key)!r}")
        if a["chunk_frames"] > MAX_CHUNK_FRAMES:
            raise file_error(self.path, f"attribute 'chunk_frames' must be at most {MAX_CHUNK_FRAMES}, "
                                        f"got {a['chunk_frames']}")
        if not isinstance(a.get("classes"), list) or not all(isinstance(c, str) for c in a["classes"]) \
                or (a["n_frames"] > 0 and not a["classes"]):
            raise file_error(self.path, f"attribute 'classes' must list the class names, got {a.get('classes')!r}")
        if not isinstance(a.get("motions"), list) or not all(isinstance(m, dict) for m in a["motions"]) \
                or (a["n_frames"] > 0 and not a["motions"]):
            raise file_error(self.path, "attribute 'motions' must list the dataset's motions")
        if not isinstance(a.get("joints"), list):
            raise file_error(self.path, "attribute 'joints' must list the joint names")
        want = {"ao": (a["n_vertices"],), "std_error": (a["n_vertices"],), "features": (a["feature_dim"],),
                "sample_count": (a["n_vertices"],),
                "rotations": (len(a["joints"]), 3, 3), "root_translation": (3,),
                "translations": (len(a["joints"]), 3)}
        for name, shape in shapes.items():
            if shape[0] < a["n_frames"] or shape[1:] != want.get(name, ()):
                raise file_error(self.path, f"array {name!r} has shape {list(shape)}, expected "
                                            f"[>= {a['n_frames']}, {', '.join(map(str, want.get(name, ())))}]"
                                            .replace(", ]", "]"))


    # -- metadata ----------------------------------------------------------------------------

    @property
    def attrs(self) -> dict:
        return dict(self._group.attrs)

    @property
    def arrays(self) -> tuple[str, ...]:
        """The per-frame arrays of this dataset (``sample_count`` only in an adaptive bake)."""
        return _frame_arrays(self._group.attrs)

    @property
    def adaptive(self) -> bool:
        return self._group.attrs.get("target_error") is not None

    @property
    def n_frames(self) -> int:
        """Planned frames (finished or not)."""
        return int(self._group.attrs["n_frames"])

    @property
    def chunk_frames(self) -> int:
        return int(self._group.attrs["chunk_frames"])

    @property
    def n_chunks(self) -> int:
        return -(-self.n_frames // self.chunk_frames)

    def chunk_range(self, chunk: int) -> tuple[int, int]:
        """[start, stop) frames of ``chunk`` under the current plan."""
        if not 0 <= chunk < self.n_chunks:
            raise AomitsubaError(f"{self.path}: chunk {chunk} out of range (0..{self.n_chunks - 1})")
        c = self.chunk_frames
        return chunk * c, min(self.n_frames, (chunk + 1) * c)

    def check_compatible(self, character, settings: dict) -> None:
        """Refuse another character or other bake settings, naming the difference."""
        a = self._group.attrs
        if a["character_hash"] != character.content_hash or a["n_vertices"] != character.n_vertices:
            raise file_error(self.path, f"dataset holds character {a['character']!r} (hash "
                                        f"{a['character_hash']}, {a['n_vertices']} vertices), not "
                                        f"{character.name!r} (hash {character.content_hash}, "
                                        f"{character.n_vertices} vertices)")
        diff = [f"{k}={a.get(k)!r} here, {settings.get(k)!r} asked" for k in SETTINGS
                if a.get(k) != settings.get(k)]
        if diff:
            hint = " (bake into a new --out)"
            if a.get("feature_version") != settings.get("feature_version"):
                hint = (" (run `aomitsuba dataset upgrade` on it to rewrite its features, or bake "
                        "into a new --out)")
            raise file_error(self.path, "dataset was baked with other settings: " + "; ".join(diff)
                             + hint)

    def _need_writable(self):
        if not self.writable:
            raise AomitsubaError(f"{self.path}: dataset opened read-only")

    # -- reading -----------------------------------------------------------------------------

    def _read(self, name: str) -> np.ndarray:
        return self._group[name][:self.n_frames][self.done_mask()]

    @property
    def ao(self) -> np.ndarray:
        return self._read("ao").astype(np.float32)

    @property
    def std_error(self) -> np.ndarray:
        return self._read("std_error").astype(np.float32)

    @property
    def sample_count(self) -> np.ndarray:
        """[F,V] int32: the samples behind each stored AO value (all ``spp`` in a fixed bake)."""
        if not self.adaptive:
            return np.full((int(self.done_mask().sum()), self.attrs["n_vertices"]), self.attrs["spp"], np.int32)
        return self._read("sample_count").astype(np.int32)

    @property
    def features(self) -> np.ndarray:
        """[F,P] pose features. Features are a pure function of the stored pose, so those of
        a dataset baked under an older ``feature_version`` are recomputed from its rotations
        (no rays): old datasets fit and score with the current features."""
        a = self.attrs
        if a.get("feature_version") == FEATURE_VERSION:
            return self._read("features")
        parts = [features_of(m, a) for m in self.motions()]
        return np.concatenate(parts) if parts else self._read("features")

    @property
    def rotations(self) -> np.ndarray:
        return self._read("rotations")

    @property
    def root_translation(self) -> np.ndarray:
        return self._read("root_translation")

    @property
    def labels(self) -> np.ndarray:
        classes = np.array(self.attrs["classes"] or [""], dtype=str)
        return classes[self._read("labels")]

    @property
    def sequence(self) -> np.ndarray:
        return self._read("sequence")

    @property
    def frame_index(self) -> np.ndarray:
        return self._read("frame_index")

    @property
    def source(self) -> np.ndarray:
        """[F] str: the source of each finished frame's motion."""
        names = np.array([e["source"] for e in self.attrs["motions"]] or [""], dtype=str)
        return names[self._read("source")]


    def info(self) -> dict:
        """Summary for `aomitsuba dataset info`."""
        a = self.attrs
        mask = self.done_mask()
        labels = np.array(a["classes"] or [""], dtype=str)[self._group["labels"][:][mask]] \
            if mask.any() else np.array([], str)
        names, counts = np.unique(labels, return_counts=True)
        return {"path": str(self.path), "frames": int(mask.sum()), "planned_frames": self.n_frames,
                "complete": bool(mask.all()), "vertices": a["n_vertices"],
                "character": a["character"], "character_hash": a["character_hash"],
                **{k: a.get(k) for k in SETTINGS}, "chunk_frames": a["chunk_frames"],
                **({"samples": self._sample_summary(mask)} if self.adaptive else {}),
                "chunks_done": int(sum(self.chunk_done(c) for c in range(self.n_chunks))),
                "chunks": self.n_chunks, "feature_dim": a["feature_dim"],
                "classes": {str(n): int(c) for n, c in zip(names, counts)},
                "motions": [{k: e[k] for k in ("source", "frames", "count", "offset")} for e in a["motions"]],
                "ao_dtype": a["ao_dtype"], "versions": a["versions"]}

    def _sample_summary(self, mask) -> dict:
        """Per-vertex sample counts of the finished frames of an adaptive bake."""
        if not mask.any():
            return {}
        n = self._group["sample_count"][:self.n_frames][mask].astype(np.int64)
        levels, counts = np.unique(n, return_counts=True)
        return {"mean_spp": float(n.mean()), "min_spp": int(n.min()), "max_spp": int(n.max()),
                "share_by_spp": {str(int(k)): round(float(c) / n.size, 4) for k, c in zip(levels, counts)}}

    def upgrade_features(self) -> bool:
        """Rewrite the stored features in the current ``feature_version`` (from the stored
        rotations; no rays), so the dataset can grow again. False if already current.

        Crash-safe: the array is resized and rewritten chunk file by chunk file, and the
        version attribute changes last; until it does, :attr:`features` recomputes, so a
        reader never sees a mix of versions."""
        self._need_writable()
        if self.attrs.get("feature_version") == FEATURE_VERSION:
            return False
        done = self.done_mask()
        if not done.any():  # nothing baked yet: the bake plans the width from its first frame
            raise file_error(self.path, "dataset has no finished frames; bake into a new --out")
        new = self.features  # recomputed: [finished frames, P']
        p = new.shape[1]
        arr = self._group["features"]
        full = np.full((arr.shape[0], p), np.nan, np.float32)
        full[:self.n_frames][done] = new
        arr.resize((arr.shape[0], p))
        arr[...] = full
        self._update_attrs({"feature_version": FEATURE_VERSION, "feature_dim": int(p)})
        return True

    def export_npz(self, out) -> Path:
        """Plain npz of the finished frames: ao, std_error [F,V] f32, features [F,P] f32,
        frame_index [F] int32, labels [F] str, sequence [F] int32, source [F] str, attrs (JSON)."""
        out = Path(out)
        if self.done_mask().sum() == 0:
            raise file_error(self.path, "dataset has no finished frames to export")
        features = self.features  # current version (recomputed for an older dataset)
        attrs = {**self.attrs, "feature_version": FEATURE_VERSION, "feature_dim": int(features.shape[1])}
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:  # a handle: numpy adds no .npz
            np.savez_compressed(fh, ao=self.ao, std_error=self.std_error, features=features,
                                frame_index=self.frame_index, labels=self.labels,
                                sequence=self.sequence, source=self.source, attrs=json.dumps(attrs))
        return out
