#!/usr/bin/env python
"""Benchmark the ground-truth bake -> reports/bench_bake.json and reports/bench_bake.md.

The argparse shim over :mod:`aomitsuba.experiments.bench_bake` (see its docstring for the options).
"""

import sys

from aomitsuba.experiments.bench_bake import main

if __name__ == "__main__":
    sys.exit(main())
