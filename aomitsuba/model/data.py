"""Training/test data for the model stage: one loader over the bake stage's datasets.

Accepts the bake stage's zarr v3 dataset (through ``aomitsuba.bake.dataset.Dataset.open``)
and the plain ``.npz`` written by ``aomitsuba dataset export``: keys ``ao`` [F,V],
``std_error`` [F,V], ``features`` [F,P], ``frame_index`` [F], ``labels`` [F], optionally
``sequence`` [F] and ``attrs`` (a JSON string of the dataset's attributes: ``spp``,
``character``, ``character_hash``, ...). Without ``sequence``, a new sequence starts wherever
``frame_index`` does not step by +1 or the label changes.

The estimators' checks of their training inputs (:func:`check_fit_input`, :func:`check_groups`)
and the per-vertex weighted AO statistics (:func:`weighted_mean_std`) are here too.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..bake.dataset import Dataset
from ..bounded import check_npz
from ..character import load_recorded_character
from ..errors import AomitsubaError, file_error
from .spheres import skin_inputs

_KEYS = ("ao", "std_error", "features", "labels", "sequence", "frame_index")


class TrainingData(NamedTuple):
    """What :func:`load_training_data` returns (a tuple: ``x, ao, se, labels, seq, meta = ...``
    unpacks it as before)."""

    features: np.ndarray    # [F,P] float32 pose features
    ao: np.ndarray          # [F,V] float32
    std_error: np.ndarray   # [F,V] float32 (NaN where the file has none)
    labels: np.ndarray      # [F] str
    sequence: np.ndarray    # [F] int64 sequence ids
    meta: dict              # path, n_vertices, frames, and the dataset's scalar attributes (spp, character, ...)


def load_training_data(path) -> TrainingData:
    """Load a dataset for fitting or scoring: a :class:`TrainingData` (features [F,P] f32, ao
    [F,V] f32, std_error [F,V] f32, labels [F] str, sequence [F] i64, meta dict)."""
    path = Path(path)
    if not path.exists():
        raise file_error(path, "no such dataset")
    if path.suffix == ".npz":
        arrays, attrs = _read_npz(path)
    else:
        arrays, attrs = _read_zarr(path)
    for key in ("ao", "features", "labels", "frame_index"):
        if key not in arrays:
            raise file_error(path, f"dataset lacks {key!r}")
    ao = np.asarray(arrays["ao"], np.float32)
    features = np.asarray(arrays["features"], np.float32)
    f = len(ao)
    std = np.asarray(arrays.get("std_error", np.full_like(ao, np.nan)), np.float32)
    labels = np.asarray(arrays["labels"]).astype(str)
    frame_index = np.asarray(arrays["frame_index"], np.int64)
    seq = arrays.get("sequence")
    sequence = _infer_sequences(frame_index, labels) if seq is None else np.asarray(seq, np.int64)
    if ao.ndim != 2 or features.ndim != 2 or std.shape != ao.shape or len(features) != f \
            or any(a.shape != (f,) for a in (labels, frame_index, sequence)):
        raise file_error(path, f"inconsistent shapes: ao {ao.shape}, features {features.shape}, "
                               f"std_error {std.shape}, labels {labels.shape}, sequence {sequence.shape}")
    if f == 0:
        raise file_error(path, "dataset has no frames")
    if not (np.isfinite(ao).all() and np.isfinite(features).all()):
        raise file_error(path, "ao or features hold NaN/inf (an unfinished bake?)")
    meta = {"path": str(path), "n_vertices": int(ao.shape[1]), "frames": int(f)}
    meta.update({k: v for k, v in attrs.items() if isinstance(v, (str, int, float, bool))})
    return TrainingData(features, ao, std, labels, sequence, meta)


def _read_npz(path: Path):
    check_npz(path, "dataset .npz")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as e:
        raise file_error(path, f"not a readable dataset .npz ({e})") from None
    attrs = {}
    if "attrs" in arrays:
        try:
            attrs = json.loads(str(arrays.pop("attrs")))
        except (ValueError, RecursionError) as e:
            raise file_error(path, f"attrs is not JSON ({e})") from None
    return arrays, attrs


def _read_zarr(path: Path):
    ds = Dataset.open(path)
    ds.require_intact()
    arrays = {k: np.asarray(getattr(ds, k)) for k in _KEYS if getattr(ds, k, None) is not None}
    return arrays, dict(getattr(ds, "attrs", {}))


def _infer_sequences(frame_index: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Sequence ids [F]: a new one wherever frame_index does not step by 1 or the label changes."""
    brk = np.ones(len(frame_index), bool)
    brk[1:] = (np.diff(frame_index) != 1) | (labels[1:] != labels[:-1])
    return np.cumsum(brk) - 1


def check_character(model, meta: dict, where) -> None:
    """Refuse to score/fit-compare a model on another character's data (hash or vertex count)."""
    mm = getattr(model, "meta_", {}) or {}
    v = model.coef_.shape[-2]   # [K,V,D+1] (clustered family) or [V,21] (ProxyAO)
    if meta.get("n_vertices", v) != v:
        raise AomitsubaError(f"{where}: dataset has {meta['n_vertices']} vertices, the model {v}")
    a, b = mm.get("character_hash"), meta.get("character_hash")
    if a and b and a != b:
        raise AomitsubaError(f"{where}: dataset character hash {b} differs from the model's {a}")


def training_meta(dataset, attrs: dict, n_vertices: int, train_frames: int, fit_seconds: float,
                  split: str | None = None) -> dict:
    """What a model file remembers of its training data (``model.meta_``): the dataset, its
    character (name, hash, vertex count, checked by ``evaluate``), spp, frames and fit time."""
    meta = {"train_dataset": str(dataset), "character": attrs.get("character"),
            "character_hash": attrs.get("character_hash"), "n_vertices": int(n_vertices),
            "train_spp": attrs.get("spp"), "train_frames": int(train_frames),
            "fit_seconds": round(float(fit_seconds), 3)}
    if split:
        meta["train_split"] = split
    return meta


def skin_inputs_of(path, meta: dict | None = None):
    """:func:`~aomitsuba.model.spheres.skin_inputs` [F,12J] of a bake dataset's finished frames
    (its motions re-posed on its character) and the character. A ``.npz`` export carries no
    motions: AomitsubaError naming ``path``, as for a dataset whose character is not the one here."""
    path = Path(path)
    if path.suffix == ".npz":
        raise file_error(path, "proxy models need the bake's zarr dataset (its motions), not an .npz export")
    ds = Dataset.open(path)
    ds.require_intact()
    name = ds.attrs.get("character")
    if not name:
        raise file_error(path, "the dataset names no character")
    ch = load_recorded_character(name, (meta or ds.attrs).get("character_hash"), path)
    x = skin_inputs(ch, ds.motions())
    if len(x) != len(ds.ao):
        raise file_error(path, f"{len(x)} posed frames for {len(ds.ao)} AO rows")
    return x, ch


# -- an estimator's training inputs -------------------------------------------------------

def weighted_mean_std(a: np.ndarray, w: np.ndarray, chunk: int = 4096):
    """Per-column weighted mean and std [V] (float64) of a [F,V], in column blocks."""
    wn = w / w.sum()
    mean, std = np.empty(a.shape[1]), np.empty(a.shape[1])
    for s in range(0, a.shape[1], chunk):
        blk = a[:, s:s + chunk].astype(np.float64)
        mean[s:s + chunk] = mu = wn @ blk
        std[s:s + chunk] = np.sqrt(np.maximum(wn @ (blk - mu) ** 2, 0.0))
    return mean, std


def check_groups(groups, n: int):
    """``groups`` as an [F=n] array of sequence ids (None stays None); AomitsubaError otherwise."""
    if groups is None:
        return None
    g = np.asarray(groups)
    if g.shape != (n,):
        raise AomitsubaError(f"groups must be [F={n}] (one sequence id per frame), got {g.shape}")
    return g


def check_fit_input(features, ao, sample_weight):
    """An estimator's training inputs checked: (features [F,P] float64, ao [F,V] float32,
    weights [F] float64, ones without ``sample_weight``); AomitsubaError otherwise."""
    x = np.asarray(features, np.float64)
    a = np.asarray(ao, np.float32)
    if x.ndim != 2 or a.ndim != 2 or len(x) != len(a):
        raise AomitsubaError(f"fit needs features [F,P] and ao [F,V] with the same F, got "
                             f"{x.shape} and {a.shape}")
    if len(x) == 0 or a.shape[1] == 0:
        raise AomitsubaError("fit needs at least one frame and one vertex")
    if not (np.isfinite(x).all() and np.isfinite(a).all()):
        raise AomitsubaError("features or ao contain NaN or infinite values")
    w = np.ones(len(x)) if sample_weight is None else np.asarray(sample_weight, np.float64)
    if w.shape != (len(x),) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise AomitsubaError(f"sample_weight must be [F={len(x)}] finite, >= 0, not all zero")
    return x, a, w
