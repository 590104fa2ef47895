#!/usr/bin/env python
"""What more training data buys the proxy model: subjects, frames, a second source (held out by subject).

    python scripts/proxy_data_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        --mocap data/mh_mocap5_4096.zarr [--out reports/proxy_data_cmu]

Protocol: :mod:`experiments.proxy_data` (written into the report); it chooses nothing. Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments import proxy_data, write_report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--mocap", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_data_cmu"))
    args = ap.parse_args(argv)
    command = " ".join(["python", "scripts/proxy_data_cmu.py"] + (sys.argv[1:] if argv is None else list(argv)))
    try:
        res = proxy_data.run(args.train, args.test, args.mocap, log=lambda s: print(s, file=sys.stderr, flush=True))
        res["command"] = command
        print(f"wrote {write_report(args.out, res, proxy_data.markdown(res, command))}")
    except AomitsubaError as e:
        print(f"proxy_data_cmu: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
