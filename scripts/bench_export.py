#!/usr/bin/env python
"""Size and held-out error of exported models over the Table 1 grid (clusters x dims).

    python scripts/bench_export.py --model-dataset TRAIN --test TEST [--out reports/export]

The measurement is :mod:`experiments.bench_export` (what it measures in its
docstring). ``--synthetic V`` writes and uses stand-in datasets (smooth synthetic AO of V
vertices, no rendering) so the script runs before real bakes exist; the report says so.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.errors import AomitsubaError
from experiments.bench_export import report, run, synthetic_datasets


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model-dataset", type=Path, help="training dataset (zarr or .npz)")
    ap.add_argument("--test", type=Path, help="held-out dataset")
    ap.add_argument("--synthetic", type=int, metavar="V", help="use stand-in datasets of V vertices")
    ap.add_argument("--method", choices=("clustered", "regional"), default="clustered")
    ap.add_argument("--clusters", default="5,10,15")
    ap.add_argument("--dims", default="5,10,15")
    ap.add_argument("--shader-frames", type=int, default=16)
    ap.add_argument("--note", default="", help="a line for the report (e.g. how the data was baked)")
    ap.add_argument("--out", type=Path, default=Path("reports/export"), help="writes OUT.md and OUT.json")
    a = ap.parse_args(argv)
    clusters = [int(c) for c in a.clusters.split(",")]
    dims = [int(d) for d in a.dims.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if a.synthetic:
            train, test = synthetic_datasets(tmp, a.synthetic)
        elif a.model_dataset and a.test:
            train, test = a.model_dataset, a.test
        else:
            ap.error("give --model-dataset and --test (or --synthetic V)")
        try:
            res = run(train, test, clusters, dims, tmp, a.shader_frames, a.method)
        except AomitsubaError as e:
            print(f"bench_export: error: {e}", file=sys.stderr)
            return 1
    if a.synthetic:
        res["train"]["path"] = res["test"]["path"] = f"synthetic (V={a.synthetic})"
    command = "python scripts/bench_export.py " + " ".join(shlex.quote(s) for s in (argv or sys.argv[1:]))
    res["command"] = command
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.with_suffix(".json").write_text(json.dumps(res, indent=1))
    a.out.with_suffix(".md").write_text(report(res, command, bool(a.synthetic), a.note))
    print(f"wrote {a.out.with_suffix('.md')} and {a.out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
