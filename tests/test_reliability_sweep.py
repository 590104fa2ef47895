"""The bad-input sweep script runs and its cases stay clean (a subset: the full sweep is
`python scripts/reliability_sweep.py`, about 7 minutes on 2 busy cores, reports/reliability_sweep.md)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_sweep_subset_is_clean(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "reliability_sweep.py"), "--work", str(tmp_path),
                        "--only", "dataset verify"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "{'clean': 26}" in p.stdout
