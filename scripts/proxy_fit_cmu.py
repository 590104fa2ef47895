#!/usr/bin/env python
"""How the proxy model fits its coefficients, chosen by leave-one-subject-out CV on training frames only.

    python scripts/proxy_fit_cmu.py --train data/cmu_train128.zarr [--out reports/proxy_fit_cmu]

Protocol: :mod:`experiments.proxy_fit` (written into the report); no test frame is
read. Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments import proxy_fit, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_fit_cmu"))
    args = ap.parse_args(argv)
    command = " ".join(["python", "scripts/proxy_fit_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    try:
        res = proxy_fit.run(args.train, log=lambda s: print(s, file=sys.stderr, flush=True))
        res["command"] = command
        print(f"wrote {write_report(args.out, res, proxy_fit.markdown(res, command))}")
    except AomitsubaError as e:
        print(f"proxy_fit_cmu: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
