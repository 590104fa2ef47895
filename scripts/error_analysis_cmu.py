#!/usr/bin/env python
"""What the real-motion error is made of (per body part, contact, interpenetration, data).

    python scripts/error_analysis_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--out reports/error_analysis_cmu]

See :mod:`experiments.error_analysis`. Writes OUT.json and OUT.md.
"""

import argparse
import json
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_text
from experiments import error_analysis as ea

ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
ap.add_argument("--train", required=True, type=Path)
ap.add_argument("--test", required=True, type=Path)
ap.add_argument("--out", type=Path, default=Path("reports/error_analysis_cmu"))
args = ap.parse_args()
res = ea.run(args.train, args.test, log=lambda s: print(s, file=sys.stderr))
res["command"] = " ".join(["python", "scripts/error_analysis_cmu.py"] + sys.argv[1:])
models = list(res["models"])
md = ["# What the real-motion error is made of (CMU, held out by subject)", "",
      ea.__doc__.strip(), "",
      f"Test: `{res['test']}`, {res['frames']} frames, {res['vertices']} vertices; train `{res['train']}`. "
      "Errors: mean abs AO error against the 4096-spp GT; share: of each model's total error.", "",
      "| model | error |", "|---|---:|"] + [f"| {m} | {e:.4f} |" for m, e in res["models"].items()]
md += ["", "## Per body part", "", "| part | vertices | " + " | ".join(f"{m} error | {m} share" for m in models) + " |",
       "|---|---:|" + "---:|---:|" * len(models)]
for n, p in res["parts"].items():
    md.append(f"| {n} | {p['vertices']} | " + " | ".join(f"{p[m]['error']:.4f} | {100 * p[m]['share']:.0f} %"
                                                        for m in models) + " |")
md += ["", "## By contact (distance to the nearest non-adjacent body part, posed)", "",
       "| distance | share of vertex-frames | " + " | ".join(f"{m} error | {m} share" for m in models) + " |",
       "|---|---:|" + "---:|---:|" * len(models)]
for b in res["contact"]:
    hi = "inf" if b["to_m"] is None else format(100 * b["to_m"], ".0f")
    cells = [("-" if b[m]["error"] is None else format(b[m]["error"], ".4f"), 100 * b[m]["share"])
             for m in models]
    md.append(f"| {100 * b['from_m']:.0f}-{hi} cm | {100 * b['vertex_frames']:.1f} % | "
              + " | ".join(f"{e} | {sh:.0f} %" for e, sh in cells) + " |")
pen = res["interpenetration"]
md += ["", "## Interpenetration", "",
       f"{pen['inside_per_frame']:.0f} vertices per frame ({100 * pen['inside_share']:.2f} %) lie inside the posed skin.", "",
       "| model | error inside | error outside | share of the error inside |", "|---|---:|---:|---:|"]
md += [f"| {m} | {pen[m]['error_inside']:.4f} | {pen[m]['error_outside']:.4f} | {100 * pen[m]['share_inside']:.1f} % |"
       for m in models]
md += ["", "Inside vertices per frame, by body part: " + ", ".join(
    f"{n} {v:.0f}" for n, v in pen["per_region_inside_per_frame"].items() if v >= 0.5) + ".", "",
       "| clip | frames | inside per frame | max |", "|---|---:|---:|---:|"]
md += [f"| {c} | {v['frames']} | {v['inside_per_frame']:.0f} | {v['inside_max']} |" for c, v in pen["per_clip"].items()]
md += ["", "## How much training data buys (global linear)", "",
       "| share of each fold's training frames | error |", "|---:|---:|"]
md += [f"| {100 * float(f):.0f} % | {e:.4f} |" for f, e in res["training_data"].items()]
md += ["", f"Regenerate: `{res['command']}`.", ""]
args.out.parent.mkdir(parents=True, exist_ok=True)
write_text(args.out.with_name(args.out.name + ".json"), json.dumps(res, indent=2))
write_text(args.out.with_name(args.out.name + ".md"), "\n".join(md))
print(f"wrote {args.out}.md and {args.out}.json")
