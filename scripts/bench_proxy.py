#!/usr/bin/env python
"""Where the proxy model's evaluation time goes: frames/s against the number of spheres.

The argparse shim over :mod:`experiments.bench_proxy` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_proxy import main

if __name__ == "__main__":
    sys.exit(main())
