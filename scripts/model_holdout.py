#!/usr/bin/env python
"""Train/hold-out errors of the model stage's estimators on one baked dataset.

    python scripts/model_holdout.py DS [--json OUT.json] [--select] [--ablate]

The measurement is :mod:`experiments.model_holdout` (protocol in its docstring).
"""

from __future__ import annotations

import argparse
import json
import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.model_holdout import run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--select", action="store_true", help="also compare select_model's CV error")
    ap.add_argument("--ablate", action="store_true", help="also fit with GCV ridge / no clamp")
    args = ap.parse_args(argv)
    res = run(args.dataset, args.select, args.ablate)
    res["command"] = " ".join(["python", "scripts/model_holdout.py"] + sys.argv[1:])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
