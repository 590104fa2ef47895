#!/usr/bin/env python
"""Synthesize, bake, fit and validate one scene in one go (library calls, no shelling out).

The argparse shim over :mod:`aomitsuba.cli.validate_pipeline` (see its docstring for the options).
"""

import sys

from aomitsuba.cli.validate_pipeline import main

if __name__ == "__main__":
    sys.exit(main())
