#!/usr/bin/env python
"""The proxy-sphere model's floor on real motion: held out, subject seen, fitted on the test frames.

    python scripts/proxy_bound_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--loss squared|absolute] [--out reports/proxy_bound_cmu]

See :mod:`experiments.proxy_bound`. Writes OUT.json and OUT.md.
"""

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.model.proxy import LOSSES
from experiments import proxy_bound, write_report
from experiments.proxy_holdout import LEAST_SQUARES, TARGETS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--loss", choices=LOSSES, default=LEAST_SQUARES,
                    help="the fits' loss (default: least squares, the committed report's)")
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_bound_cmu"))
    args = ap.parse_args(argv)
    res = proxy_bound.run(args.train, args.test, loss=args.loss, log=lambda s: print(s, file=sys.stderr))
    cmd = " ".join(["python", "scripts/proxy_bound_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res["command"] = cmd
    print(f"wrote {write_report(args.out, res, proxy_bound.markdown(res, cmd, TARGETS))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
