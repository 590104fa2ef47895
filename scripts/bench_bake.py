#!/usr/bin/env python
"""Benchmark the ground-truth bake -> reports/bench_bake.json and reports/bench_bake.md.

The argparse shim over :mod:`experiments.bench_bake` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_bake import main

if __name__ == "__main__":
    sys.exit(main())
