#!/usr/bin/env python
"""The proxy model's GLSL vertex shader: each bone's sphere list against looping over every sphere.

The argparse shim over :mod:`experiments.bench_glsl_proxy` (see its docstring for the options).
"""

import sys

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments.bench_glsl_proxy import main

if __name__ == "__main__":
    sys.exit(main())
