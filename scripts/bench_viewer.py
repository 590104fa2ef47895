#!/usr/bin/env python
"""What the web viewer's AO shader costs in a browser: ms per frame with AO on vs off, same run.

The argparse shim over :mod:`experiments.bench_viewer` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_viewer import main

if __name__ == "__main__":
    sys.exit(main())
