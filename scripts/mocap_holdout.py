#!/usr/bin/env python
"""Real mocap held out: models trained on the synthetic library, scored on DeepMimic clips.

    python scripts/mocap_holdout.py --train DS --test DS_MOCAP [--out reports/mocap_holdout] [--figure]

The measurement is :mod:`experiments.mocap_holdout` (protocol in its docstring).
Writes OUT.md and OUT.json; with ``--figure`` (a zarr DS_MOCAP) also OUT.png.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_json, write_text
from aomitsuba.errors import AomitsubaError
from experiments.mocap_holdout import figure, markdown, run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True)
    ap.add_argument("--test", required=True)
    ap.add_argument("--out", default="reports/mocap_holdout")
    ap.add_argument("--figure", action="store_true", help="also draw OUT.png (zarr test set)")
    ap.add_argument("--note", default="", help="a paragraph for the report (how the training set came to be)")
    args = ap.parse_args(argv)
    try:
        res, fitted = run(args.train, args.test)
        res["out"], res["note"] = str(args.out), args.note
        if args.figure:
            figure(args.test, fitted, f"{args.out}.png")
            res["figure"] = f"{Path(args.out).name}.png"
    except AomitsubaError as e:
        print(f"mocap_holdout: error: {e}", file=sys.stderr)
        return 1
    write_json(f"{args.out}.json", res)
    write_text(f"{args.out}.md", markdown(res))
    print(f"wrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
