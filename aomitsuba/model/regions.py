"""The body regions of a dataset's character (:mod:`aomitsuba.character.regions` holds the
regions themselves)."""

from __future__ import annotations

import numpy as np

from ..character import load_recorded_character
from ..character.regions import body_regions
from ..errors import AomitsubaError


def dataset_regions(meta: dict, path, n_vertices: int) -> np.ndarray | None:
    """:func:`body_regions` of a dataset's character (``meta`` from
    :func:`~aomitsuba.model.data.load_training_data`); None when the dataset names no
    character. AomitsubaError naming ``path`` when the character here is not the one baked."""
    name = meta.get("character")
    if not name:
        return None
    ch = load_recorded_character(name, meta.get("character_hash"), path)
    if len(ch.vertices) != n_vertices:
        raise AomitsubaError(f"{path}: {n_vertices} vertices, character {name!r} has {len(ch.vertices)}")
    return body_regions(ch)
