#!/usr/bin/env python
"""Nested choice of the proxy spheres on real motion (training subjects only choose).

    python scripts/proxy_select_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--out reports/proxy_select_cmu]

Protocol: :mod:`experiments.proxy_select` (written into the report). Writes OUT.md, OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError
from experiments import proxy_select as ps


def markdown(res: dict, command: str) -> str:
    doc = "The folds of " + ps.__doc__.split("the folds of", 1)[1].strip()
    subs = list(res["nested_per_subject"])
    out = ["# Choosing the proxy spheres by nested cross-validation (CMU, held out by subject)", "",
           f"Train {res['train_frames']} frames, test {res['test_frames']} frames.", "",
           "## Protocol (fixed before these candidates were scored)", "", doc, "",
           "## Inner scores (training subjects only; what chooses)", "",
           "| vertices/sphere, radius scale | spheres | " + " | ".join(f"outer {s}" for s in subs) + " |",
           "|---|---:|" + "---:|" * len(subs)]
    for c in res["candidates"]:
        key = str(tuple(c))
        out.append(f"| {c[0]}, {c[1]} | {res['spheres'][key]} | "
                   + " | ".join(f"{res['inner'][f'{key}|{s}']:.4f}" for s in subs) + " |")
    out += ["", "Chosen per fold: " + ", ".join(f"{s}: {tuple(c)}" for s, c in res["chosen"].items()) + ".", "",
            f"**Nested held-out error: {res['nested_mean_abs_error']:.4f}** (per subject: "
            + ", ".join(f"{s} {e:.4f}" for s, e in res["nested_per_subject"].items()) + ").", "",
            "Each candidate's own held-out error (reported for the sensitivity; used for nothing): "
            + ", ".join(f"{k} {v:.4f}" for k, v in res["outer_by_candidate"].items()) + ".", "",
            f"Regenerate: `{command}`.", ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=Path("reports/proxy_select_cmu"))
    args = ap.parse_args(argv)
    command = " ".join(["python", "scripts/proxy_select_cmu.py"] + (sys.argv[1:] if argv is None else argv))
    try:
        res = ps.run(args.train, args.test)
    except AomitsubaError as e:
        print(f"proxy_select_cmu: error: {e}", file=sys.stderr)
        return 1
    res["command"] = command
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out.with_name(args.out.name + ".json"), json.dumps(res, indent=2))
    write_text(args.out.with_name(args.out.name + ".md"), markdown(res, command))
    print(f"wrote {args.out}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
