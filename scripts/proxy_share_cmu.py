#!/usr/bin/env python
"""Spheres per vertex against error and speed: the proxy model's sphere lists cut per bone.

    python scripts/proxy_share_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--out reports/proxy_share_cmu]

Protocol and the default it chooses: :mod:`aomitsuba.experiments.proxy_share` (written into the
report). Time it on a quiet machine: the default comes from its frames/s. Writes OUT.json and OUT.md.
"""

import argparse
import sys
from pathlib import Path

from aomitsuba.errors import AomitsubaError
from aomitsuba.experiments import proxy_share, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_share_cmu"))
    args = ap.parse_args(argv)
    try:
        res = proxy_share.run(args.train, args.test, log=lambda s: print(s, file=sys.stderr))
    except AomitsubaError as e:
        print(f"proxy_share_cmu: error: {e}", file=sys.stderr)
        return 1
    cmd = " ".join(["python", "scripts/proxy_share_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    res["command"] = cmd
    print(f"wrote {write_report(args.out, res, proxy_share.markdown(res, cmd))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
