"""Distances between poses in feature space, shared by the experiments (the nearest-pose column
of :mod:`.mocap_holdout`, the k-nearest-neighbour bound of :mod:`.knn_bound`)."""

from __future__ import annotations

import numpy as np


def sq_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[A,B] squared Euclidean distances between the rows of a [A,P] and b [B,P], in float64,
    clipped at 0 (the expanded form can round slightly below)."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    return np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * a @ b.T, 0.0)


def nearest_pose_distance(train: np.ndarray, test: np.ndarray, block: int = 256) -> np.ndarray:
    """[T] Euclidean distance of each test row [T,P] to its nearest train row [N,P], ``block``
    test rows at a time (memory ~ block x N)."""
    out = [np.sqrt(sq_distances(test[i:i + block], train).min(1)) for i in range(0, len(test), block)]
    return np.concatenate(out)
