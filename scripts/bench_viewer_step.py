#!/usr/bin/env python
"""What the per-frame step costs in the browser: ms per ``AOModel.update`` on a live cross-fade.

The argparse shim over :mod:`experiments.bench_viewer_step` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_viewer_step import main

if __name__ == "__main__":
    sys.exit(main())
