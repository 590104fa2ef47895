"""How densely does the training library cover the test poses? A k-nearest-neighbour bound.

``scripts/knn_bound.py --train DS --test DS_TEST [--out reports/knn_bound]`` runs :func:`run`
and writes :func:`markdown` and the result. Each test frame's AO is predicted as the mean AO of
its k nearest training frames in pose-feature space (k in 1, 4, 16; k > 1 also averages the
training GT's noise), scored by mean abs error over all test frames and vertices; and the test
poses' distance to the training set is compared with the training poses' (every 20th) distance
to *other* training sequences.
"""

from __future__ import annotations

import numpy as np

from aomitsuba.model.data import load_training_data

from .poses import sq_distances

KS = (1, 4, 16)


def run(train_path, test_path) -> dict:
    """The bound and the distances (see the module docstring); returns the JSON-able result."""
    xtr, atr, _, _, seq, _ = load_training_data(train_path)
    xte, ate, _, _, _, _ = load_training_data(test_path)
    d = sq_distances(xte, xtr)
    order = np.argsort(d, axis=1)
    errors = {k: float(np.abs(atr[order[:, :k]].astype(np.float64).mean(1) - ate).mean()) for k in KS}
    rows = np.arange(0, len(xtr), 20)
    dd = sq_distances(xtr[rows], xtr)
    dd[seq[rows][:, None] == seq[None, :]] = np.inf  # other sequences only
    return {"train": str(train_path), "test": str(test_path), "knn_mean_abs_error": errors,
            "median_test_to_train": float(np.median(np.sqrt(d.min(1)))),
            "median_train_to_other_sequence": float(np.median(np.sqrt(dd.min(1))))}


def markdown(result: dict, out) -> str:
    """The report's text (OUT.md) of :func:`run`'s result written to ``out``."""
    errors = result["knn_mean_abs_error"]
    lines = ["# k-nearest-neighbour bound on the test set", "",
             f"Command: `python scripts/knn_bound.py --train {result['train']} --test {result['test']} --out {out}`",
             "", "| k | mean abs error |", "|--:|--:|"] + [f"| {k} | {e:.4f} |" for k, e in errors.items()] + [
             "", f"Median distance (pose features) of a test pose to its nearest training pose: "
             f"{result['median_test_to_train']:.3f}; of a training pose to its nearest pose in another "
             f"training sequence: {result['median_train_to_other_sequence']:.3f}.", ""]
    return "\n".join(lines)
