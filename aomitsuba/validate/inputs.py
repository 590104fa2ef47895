"""What a validation run works on: the model, the dataset's arrays, the character and motion
that pose each frame, the cameras, and extra bakes (reference and low-spp AO).

:class:`Inputs` is built from files by :func:`load_inputs`, or directly from arrays (tests,
the pipeline script). Extra bakes use the dataset's own bake settings (sampler, replicates,
ray offset, max distance, ground) with seeds of their own (:func:`purpose_seed`), so their
noise is independent of the dataset's; they are cached in ``work`` as ``.npz`` keyed by the
character, the poses, spp and seed, so re-running a report does not re-trace rays.
"""

from __future__ import annotations

import hashlib
import math
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..atomic import atomic_path
from ..bake.ao import mesh_epsilon, vertex_ao
from ..bake.bake import RECORDED_DEFAULTS, make_scene
from ..bake.dataset import Dataset
from ..bake.image import render_mesh_ao
from ..bake.scene import SCENES_DIR, character_scene, load_scene
from ..camera import Camera
from ..character import load_recorded_character
from ..errors import AomitsubaError, file_error
from ..export import load_model_file as load_model
from ..model.data import check_character
from ..model.spheres import skin_inputs
from ..motion.retarget import skin


def purpose_seed(purpose: str, spp: int, avoid: int) -> int:
    """A deterministic 31-bit seed for one kind of extra bake, never the dataset's own ``avoid``."""
    s = zlib.crc32(f"aomitsuba-validate|{purpose}|{spp}".encode()) & 0x7FFFFFFF
    return s + 1 if s == avoid else s


@dataclass(eq=False)
class Inputs:
    """Everything validation reads.

    Attributes:
        model: a fitted estimator on the ClusteredAO API; model_path: its file (or a label).
        dataset: path (or label) of the dataset.
        features [F,P], ao [F,V], std_error [F,V], labels [F], sequence [F], frame_index [F]:
            the dataset's arrays (rows in dataset order).
        spp: samples per vertex of the dataset's AO (None if unknown).
        character: :class:`aomitsuba.character.Character`; motions: a list of
            :class:`aomitsuba.motion.Motion` whose frames, concatenated, pose the dataset rows
            (one per dataset motion, as :meth:`aomitsuba.bake.dataset.Dataset.motions` gives
            them, so each keeps its own ``rest_directions`` and ``leg_length``).
        cameras: callable(row, vertices [V,3]) -> list[Camera] for one posed frame (scene
            cameras are placed relative to the posed character).
        bake_settings: the dataset's bake settings (keys of
            :data:`aomitsuba.bake.bake.RECORDED_DEFAULTS`, its defaults where missing).
        reference_images: False to skip Mitsuba per-pixel references (then (b), (c) and camera
            agreement are reported as not measured).
        work: folder for cached bakes (None: no cache).
    """

    model: object
    model_path: str
    dataset: str
    features: np.ndarray
    ao: np.ndarray
    std_error: np.ndarray
    labels: np.ndarray
    sequence: np.ndarray
    frame_index: np.ndarray
    spp: int | None
    character: object
    motions: list
    cameras: Callable[[int, np.ndarray], list[Camera]]
    bake_settings: dict = field(default_factory=dict)
    reference_images: bool = True
    work: Path | None = None
    scene_name: str = ""
    skin_features: np.ndarray | None = None     # [F,12J] skinning matrices (ProxyAO inputs)
    gt_sampling: str | None = None              # how the GT was sampled, for the page ("128 spp")
    _vertex_scene: object = field(default=None, repr=False)

    def inputs_for(self, model) -> np.ndarray:
        """[F,...] what ``model`` predicts from: the pose features, or for a model with
        ``input_kind == "skin"`` (ProxyAO) the skinning matrices of every frame."""
        if model.input_kind != "skin":
            return self.features
        if self.skin_features is None:
            self.skin_features = skin_inputs(self.character, self.motions)
        return self.skin_features

    def __post_init__(self):
        f = len(self.ao)
        self.bake_settings = {**RECORDED_DEFAULTS, **(self.bake_settings or {})}
        self.labels = np.asarray(self.labels).astype(str)
        self.sequence = np.asarray(self.sequence)
        self.frame_index = np.asarray(self.frame_index)
        self.motions = list(self.motions)
        self._starts = _starts(self.motions)
        if self._starts[-1] != f or len(self.features) != f:
            raise AomitsubaError(f"{self.dataset}: motions have {self._starts[-1]} frames and features "
                                 f"{len(self.features)} rows, the AO {f}")
        if self.ao.shape[1] != self.character.n_vertices:
            raise AomitsubaError(f"{self.dataset}: AO has {self.ao.shape[1]} vertices, character "
                                 f"{self.character.name!r} {self.character.n_vertices}")
        v = self.model.coef_.shape[-2]
        if v != self.ao.shape[1]:
            raise AomitsubaError(f"{self.model_path}: model has {v} vertices, dataset {self.ao.shape[1]}")
        if self.model.n_features_in_ != self.inputs_for(self.model).shape[1]:
            raise AomitsubaError(f"{self.model_path}: model expects {self.model.n_features_in_} "
                                 f"features, the dataset has {self.inputs_for(self.model).shape[1]}")

    @property
    def faces(self) -> np.ndarray:
        return self.character.faces

    @property
    def max_distance(self) -> float:
        d = self.bake_settings["max_distance"]
        return math.inf if d is None else float(d)

    @property
    def epsilon(self) -> float:
        e = self.bake_settings["epsilon"]
        return mesh_epsilon(self.character.vertices) if e is None else float(e)

    def seed(self, purpose: str, spp: int) -> int:
        return purpose_seed(purpose, spp, int(self.bake_settings["seed"]))

    def pose(self, rows) -> tuple[np.ndarray, np.ndarray]:
        """Posed vertices and normals [n,V,3] of dataset rows."""
        rows = np.asarray(rows, np.int64)
        part = np.searchsorted(self._starts, rows, side="right") - 1
        verts = np.empty((len(rows), self.character.n_vertices, 3), np.float32)
        normals = np.empty_like(verts)
        for i in np.unique(part):  # skin each motion's rows with its own retargeting
            sel = part == i
            verts[sel], normals[sel] = skin(self.character, self.motions[i], rows[sel] - self._starts[i])
        return verts, normals

    def bake(self, rows, spp: int, purpose: str, timed: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
        """Per-vertex AO of dataset rows at ``spp`` (seed from ``purpose``; frame key = row).

        Returns ao [n,V], std_error [n,V] and the wall-clock seconds per frame of the bake
        (posed mesh upload, BVH rebuild and tracing; the kernel-compiling first frame excluded;
        a single frame is traced twice for that unless ``timed`` is False, then NaN).
        """
        rows = np.asarray(rows, np.int64)
        seed = self.seed(purpose, spp)
        st = self.bake_settings
        verts, normals = self.pose(rows)  # keyed by the posed mesh: whatever changes the pose counts
        key = hashlib.sha256(
            f"{self.character.content_hash}|{spp}|{seed}|{st['sampler']}|{st['replicates']}|{self.epsilon}|"
            f"{self.max_distance}|{st['ground']}|".encode()
            + rows.tobytes() + np.ascontiguousarray(verts, np.float32).tobytes())
        path = self.work / f"bake-{purpose}-{spp}spp-{key.hexdigest()[:16]}.npz" if self.work else None
        if path is not None and path.exists():
            with np.load(path) as z:
                return z["ao"], z["std_error"], float(z["seconds_per_frame"])
        if self._vertex_scene is None:  # the dataset's own scene (character, ground if any)
            self._vertex_scene = make_scene(self.character, st)

        def one(i):
            return vertex_ao(verts[i], normals[i], self.faces, spp, seed, int(rows[i]), self.max_distance,
                             sampler=st["sampler"], replicates=st["replicates"], epsilon=self.epsilon,
                             scene=self._vertex_scene)

        ao = np.empty((len(rows), self.character.n_vertices), np.float32)
        se = np.empty_like(ao)
        ao[0], se[0] = one(0)  # compiles the kernel: not timed
        t0 = time.perf_counter()
        for i in range(1, len(rows)):
            ao[i], se[i] = one(i)
        if len(rows) > 1:
            per_frame = (time.perf_counter() - t0) / (len(rows) - 1)
        elif not timed:
            per_frame = float("nan")
        else:
            t0 = time.perf_counter()
            one(0)
            per_frame = time.perf_counter() - t0
        if path is not None:
            _save_npz(path, ao=ao, std_error=se, seconds_per_frame=np.float64(per_frame))
        return ao, se, per_frame

    def reference(self, row: int, camera: Camera, vertices, normals, spp: int):
        """Mitsuba per-pixel AO image [H,W] (NaN = background) of one posed row and camera, or
        None when reference images are off. Cached like the bakes."""
        if not self.reference_images:
            return None
        st = self.bake_settings
        seed = self.seed("image", spp)
        key = hashlib.sha256(f"{self.character.content_hash}|{row}|{camera}|{spp}|{seed}|{st['sampler']}|"
                             f"{st['replicates']}|{self.epsilon}|{self.max_distance}".encode()
                             + np.ascontiguousarray(vertices, np.float32).tobytes()).hexdigest()[:16]
        path = self.work / f"image-{camera.name}-{spp}spp-{key}.npz" if self.work else None
        if path is not None and path.exists():
            with np.load(path) as z:
                return z["image"]
        img, _ = render_mesh_ao(vertices, normals, self.faces, camera, spp, seed, self.max_distance,
                                st["variant"], st["sampler"], st["replicates"], self.epsilon)
        img = np.asarray(img, np.float32)
        if path is not None:
            _save_npz(path, image=img)
        return img


def _save_npz(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def _starts(motions) -> np.ndarray:
    """[M+1] first row of each motion (rows are the motions' frames, concatenated), then the total."""
    return np.cumsum([0] + [m.n_frames for m in motions])


def motion_at(motions, row: int) -> tuple[object, int]:
    """(the Motion of ``motions`` posing row ``row`` of their concatenation, its frame in it)."""
    starts = _starts(motions)
    if not 0 <= row < starts[-1]:
        raise AomitsubaError(f"row {row} out of range (the motions have {starts[-1]} frames)")
    i = int(np.searchsorted(starts, row, side="right")) - 1
    return motions[i], int(row - starts[i])


def scene_cameras(scene, character, motions) -> Callable[[int, np.ndarray], list[Camera]]:
    """cameras(row, vertices) for a :class:`aomitsuba.bake.scene.Scene`'s camera specs; rows index
    the concatenated frames of ``motions``."""
    specs = list(scene.cameras.values())

    def cameras(row: int, vertices: np.ndarray) -> list[Camera]:
        motion, frame = motion_at(motions, int(row))
        return [spec.resolve(character, motion, frame, vertices) for spec in specs]
    return cameras


def load_inputs(model_path, dataset_path, scene=None, work=None) -> Inputs:
    """Open a model file and a baked dataset (zarr from ``aomitsuba bake``) for validation.

    Args:
        scene: scene name or path for the cameras (default: the scene named like the dataset's
            character, e.g. ``aomitsuba/scenes/makehuman.toml``; a glTF character's
            :func:`aomitsuba.bake.scene.character_scene`).
    """
    model = load_model(model_path)
    dataset_path = Path(dataset_path)
    if dataset_path.suffix == ".npz":
        raise file_error(dataset_path, "validation needs the zarr dataset from `aomitsuba bake` (the "
                                       ".npz export lacks the joint rotations that pose each frame)")
    ds = Dataset.open(dataset_path)
    ds.require_intact()
    a = ds.attrs
    arrays = {k: getattr(ds, k) for k in ("ao", "std_error", "features", "labels", "sequence", "frame_index")}
    if len(arrays["ao"]) == 0:
        raise file_error(dataset_path, "dataset has no finished frames (bake it first)")
    if not (np.isfinite(arrays["ao"]).all() and np.isfinite(arrays["features"]).all()):
        raise file_error(dataset_path, "ao or features hold NaN/inf")
    character = load_recorded_character(a["character"], a["character_hash"], dataset_path)
    check_character(model, {"n_vertices": a["n_vertices"], "character_hash": a["character_hash"]}, dataset_path)
    motions = ds.motions()
    # a character with no scene file of its own (a glTF file, a character TOML) gets the default one
    own = scene is not None or (SCENES_DIR / f"{a['character']}.toml").is_file()
    sc = load_scene(scene or a["character"]) if own else character_scene(character)
    if sc.character != a["character"]:
        raise file_error(sc.path, f"scene is for character {sc.character!r}, the dataset for {a['character']!r}")
    if not sc.cameras:
        raise file_error(sc.path, "scene has no cameras ([cameras.NAME]) to validate images with")
    settings = {k: a.get(k, RECORDED_DEFAULTS[k]) for k in RECORDED_DEFAULTS}
    sampling = f"{a.get('spp')} spp" if a.get("target_error") is None else (
        f"adaptive: {float(ds.sample_count.mean()):.0f} spp on average, to a {a['target_error']} standard error")
    return Inputs(model=model, model_path=str(model_path), dataset=str(dataset_path),
                  features=arrays["features"], ao=arrays["ao"], std_error=arrays["std_error"],
                  labels=arrays["labels"], sequence=arrays["sequence"], frame_index=arrays["frame_index"],
                  spp=a.get("spp"), character=character, motions=motions,
                  cameras=scene_cameras(sc, character, motions), bake_settings=settings,
                  reference_images=not a.get("ground", False), work=Path(work) if work else None,
                  scene_name=str(sc.path), gt_sampling=sampling)
