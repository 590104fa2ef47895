#!/usr/bin/env python
"""The proxy model on the walking clips, fitted to walks alone: held out by subject.

    python scripts/proxy_walks_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr [--out reports/proxy_walks_cmu]

Protocol: :mod:`experiments.proxy_walks` (written into the report). Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments import proxy_walks, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_walks_cmu"))
    args = ap.parse_args(argv)
    command = " ".join(["python", "scripts/proxy_walks_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    try:
        res = proxy_walks.run(args.train, args.test, log=lambda s: print(s, file=sys.stderr, flush=True))
        res["command"] = command
        print(f"wrote {write_report(args.out, res, proxy_walks.markdown(res, command))}")
    except AomitsubaError as e:
        print(f"proxy_walks_cmu: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
