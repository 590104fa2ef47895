#!/usr/bin/env python
"""Errors with and without the arm-clearance retarget, held out by subject (issue 14, item 3).

    python scripts/clearance_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        --cleared-train data/cmu_clear_train128.zarr --cleared-test data/cmu_clear_test4096.zarr \
        [--out reports/clearance_cmu]

The cleared datasets come from ``scripts/bake_cmu_data.sh`` (``aomitsuba motion clear-arms``).
See :mod:`experiments.clearance`. Writes OUT.json and OUT.md.
"""

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments import clearance, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name in ("--train", "--test", "--cleared-train", "--cleared-test"):
        ap.add_argument(name, required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/clearance_cmu"))
    args = ap.parse_args(argv)
    res = clearance.run({"as retargeted": (args.train, args.test),
                         "arms cleared": (args.cleared_train, args.cleared_test)},
                        log=lambda s: print(s, file=sys.stderr))
    cmd = " ".join(["python", "scripts/clearance_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res["command"] = cmd
    print(f"wrote {write_report(args.out, res, clearance.markdown(res, cmd))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
