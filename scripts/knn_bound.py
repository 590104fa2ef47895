#!/usr/bin/env python
"""How densely does the training library cover the test poses? A k-nearest-neighbour bound.

    python scripts/knn_bound.py --train data/mh_train128.zarr --test data/mh_test4096.zarr [--out reports/knn_bound]

Predicts each test frame's AO as the mean AO of its k nearest training frames in pose-feature
space (k > 1 also averages the training GT's noise) and compares the test poses' distance to the
training set with the training poses' distance to *other* training sequences. Writes OUT.md/.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from aomitsuba.atomic import write_json, write_text
from aomitsuba.model.data import load_training_data


def sq_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[A,B] squared Euclidean distances between the rows of a [A,P] and b [B,P]."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    return np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * a @ b.T, 0.0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=Path, required=True)
    ap.add_argument("--test", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("reports/knn_bound"))
    args = ap.parse_args(argv)
    xtr, atr, _, _, seq, _ = load_training_data(args.train)
    xte, ate, _, _, _, _ = load_training_data(args.test)
    d = sq_distances(xte, xtr)
    order = np.argsort(d, axis=1)
    errors = {k: float(np.abs(atr[order[:, :k]].astype(np.float64).mean(1) - ate).mean()) for k in (1, 4, 16)}
    rows = np.arange(0, len(xtr), 20)
    dd = sq_distances(xtr[rows], xtr)
    dd[seq[rows][:, None] == seq[None, :]] = np.inf  # other sequences only
    result = {"train": str(args.train), "test": str(args.test), "knn_mean_abs_error": errors,
              "median_test_to_train": float(np.median(np.sqrt(d.min(1)))),
              "median_train_to_other_sequence": float(np.median(np.sqrt(dd.min(1))))}
    write_json(args.out.with_suffix(".json"), result, indent=2)
    lines = ["# k-nearest-neighbour bound on the test set", "",
             f"Command: `python scripts/knn_bound.py --train {args.train} --test {args.test} --out {args.out}`", "",
             "| k | mean abs error |", "|--:|--:|"] + [f"| {k} | {e:.4f} |" for k, e in errors.items()] + [
             "", f"Median distance (pose features) of a test pose to its nearest training pose: "
             f"{result['median_test_to_train']:.3f}; of a training pose to its nearest pose in another "
             f"training sequence: {result['median_train_to_other_sequence']:.3f}.", ""]
    write_text(args.out.with_suffix(".md"), "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
