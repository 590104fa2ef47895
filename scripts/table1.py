#!/usr/bin/env python
"""Reproduce Table 1 of Kirk & Arikan 2006: clustered AO error and size over clusters x dims.

    python scripts/table1.py --train DS --test DS_TEST [--out reports/table1]

The measurement is :mod:`experiments.table1` (protocol in its docstring). Writes
OUT.md and OUT.json (OUT defaults to reports/table1).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments.table1 import run, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/table1"))
    ap.add_argument("--min-test-spp", type=int, default=4096)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        res = run(args.train, args.test, min_test_spp=args.min_test_spp, seed=args.seed,
                  command=" ".join(["python", "scripts/table1.py"] + sys.argv[1:]))
    except AomitsubaError as e:
        print(f"table1: error: {e}", file=sys.stderr)
        return 1
    write_report(res, args.out)
    print(f"wrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
