#!/usr/bin/env python
"""Which body part each inside vertex of the retargeted skin is in (issue 14, item 3's premise).

    python scripts/penetration_cmu.py --dataset data/cmu_test4096.zarr [--out reports/penetration_cmu]

See :mod:`experiments.penetration`. Writes OUT.json and OUT.md.
"""

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from experiments import penetration, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/penetration_cmu"))
    args = ap.parse_args(argv)
    res = penetration.run(args.dataset, log=lambda s: print(s, file=sys.stderr))
    cmd = " ".join(["python", "scripts/penetration_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res["command"] = cmd
    print(f"wrote {write_report(args.out, res, penetration.markdown(res, cmd))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
