#!/usr/bin/env python
"""How densely does the training library cover the test poses? A k-nearest-neighbour bound.

    python scripts/knn_bound.py --train data/mh_train128.zarr --test data/mh_test4096.zarr [--out reports/knn_bound]

The measurement is :mod:`experiments.knn_bound` (protocol in its docstring). Writes
OUT.md/.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_json, write_text
from experiments.knn_bound import markdown, run


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=Path, required=True)
    ap.add_argument("--test", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("reports/knn_bound"))
    args = ap.parse_args(argv)
    result = run(args.train, args.test)
    write_json(args.out.with_suffix(".json"), result, indent=2)
    text = markdown(result, args.out)
    write_text(args.out.with_suffix(".md"), text)
    print(text)


if __name__ == "__main__":
    main()
