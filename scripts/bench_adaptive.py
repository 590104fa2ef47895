#!/usr/bin/env python
"""Fixed-spp against adaptive bakes in one run -> reports/bench_adaptive.{json,md}.

The argparse shim over :mod:`experiments.bench_adaptive` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_adaptive import main

if __name__ == "__main__":
    sys.exit(main())
