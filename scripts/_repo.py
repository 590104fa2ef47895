"""The repository root first on ``sys.path``, for the scripts: ``python scripts/NAME.py`` runs
with scripts/ as ``sys.path[0]``, and the research code the reports come from, ``experiments/``
at the root, is not installed with the package (the wheel ships ``aomitsuba`` only). A script
that uses it imports this module first (``import _repo  # noqa: F401``); this tree's
``aomitsuba`` then comes first too, so the experiments and the library are of one checkout."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
