#!/usr/bin/env python
"""Table 1 on real motion: the paper's grid and the baselines, held out by subject (CMU).

    python scripts/table1_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--mocap data/mh_mocap5_4096.zarr] [--out reports/table1_cmu]

The protocol is in :mod:`experiments.subject_holdout` (and written into the report).
Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError
from experiments import subject_holdout as sh


def _f(x, fmt=".4f"):
    return "-" if x is None else format(x, fmt)


def _name(r):
    return r["method"] if r["clusters"] is None else f"{r['method']}({r['clusters']},{r['dims']})"


def markdown(res: dict, command: str) -> str:
    rows = res["rows"]
    by = {_name(r): r for r in rows}
    static, lin = by["static"]["mean_abs_error"], by["global-linear"]["mean_abs_error"]
    subjects = res["subjects"]
    classes = list(rows[0]["per_class"])
    doc = sh.__doc__.split("Protocol", 1)[1].split("\n", 1)[1].strip()
    out = ["# Table 1 on real motion (CMU, held out by subject)", "",
           f"Train: `{res['train']['path']}`, {res['train']['frames']} frames at "
           f"{res['train']['spp']} spp. Test: `{res['test']['path']}`, {res['test']['frames']} frames "
           f"at {res['test']['spp']} spp (GT noise {res['test']['gt_noise']:.4f} mean abs, from the "
           f"bake's standard errors). {res['vertices']} vertices, {res['features']} pose features.",
           "", "## Protocol (fixed before any score was seen)", "", doc, "",
           "## Results", "",
           "Mean abs AO error over all held-out frames and vertices (pooled over the folds), "
           "against the 4096-spp GT. `x static`: error relative to static AO. Bytes: float32 "
           "arrays a renderer needs. Fit s: mean over the folds, on this 2-core machine.", "",
           "| method | error | x static | x global linear | mean over subjects | "
           + " | ".join(f"subject {s}" for s in subjects) + " | bytes/vertex | MB | fit s | paper error | paper MB |",
           "|---|---:|---:|---:|---:|" + "---:|" * len(subjects) + "---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: r["mean_abs_error"]):
        p = r["paper"] or (None, None)
        out.append(f"| {_name(r)} | {r['mean_abs_error']:.4f} | {r['mean_abs_error'] / static:.2f} | "
                   f"{r['mean_abs_error'] / lin:.2f} | {r['mean_over_subjects']:.4f} | "
                   + " | ".join(f"{r['per_subject'][str(s)]:.4f}" for s in subjects)
                   + f" | {r['bytes_per_vertex']:.0f} | {r['bytes'] / 1e6:.2f} | {r['fit_seconds']:.1f} | "
                   f"{_f(p[0], '.3f')} | {_f(p[1], '.1f')} |")
    out += ["", "### Per motion class (held-out frames of that class, pooled over folds)", "",
            "| method | " + " | ".join(classes) + " |", "|---|" + "---:|" * len(classes)]
    for r in sorted(rows, key=lambda r: r["mean_abs_error"]):
        out.append(f"| {_name(r)} | " + " | ".join(f"{r['per_class'][c]:.4f}" for c in classes) + " |")
    p55 = by["clustered(5,5)"]
    out += ["", "### What the paper's (5,5) reaches here", "",
            f"The paper's method at 5 clusters x 5 dims: {p55['mean_abs_error']:.4f} "
            f"({p55['mean_abs_error'] / static:.2f}x static, {p55['mean_abs_error'] / lin:.2f}x global "
            f"linear, {p55['bytes_per_vertex']:.0f} bytes/vertex); the paper reports 0.011 on its own "
            f"mocap, trained and tested on the same actors' motions. Per class: "
            + ", ".join(f"{c} {p55['per_class'][c]:.4f}" for c in classes) + "."]
    if res.get("mocap"):
        m = res["mocap"]
        mrows = {_name(r): r for r in m["rows"]}
        ms = mrows["static"]["mean_abs_error"]
        out += ["", "## A second source: the DeepMimic clips", "",
                f"Models fitted on all {res['train']['frames']} train frames (all five subjects), "
                f"scored on `{m['path']}` ({m['frames']} frames at {m['spp']} spp, GT noise "
                f"{m['gt_noise']:.4f}), a source none of them saw.", "",
                "| method | error | x static |", "|---|---:|---:|"]
        for r in sorted(m["rows"], key=lambda r: r["mean_abs_error"]):
            out.append(f"| {_name(r)} | {r['mean_abs_error']:.4f} | {r['mean_abs_error'] / ms:.2f} |")
    out += ["", "![error against bytes per vertex, Pareto front marked](table1_cmu.png)"]
    out += ["", f"Regenerate: `{command}` ({res['machine']}); data: `bash scripts/bake_cmu_data.sh`.", ""]
    return "\n".join(out)


def figure(res: dict, path: Path) -> None:
    """Error against bytes per vertex of every method, the Pareto front marked."""
    from aomitsuba.validate.plots import bytes_accuracy_plot
    points = [{"method": r["method"], "label": _name(r), "bytes": r["bytes_per_vertex"],
               "error": r["mean_abs_error"]} for r in res["rows"]]
    bytes_accuracy_plot(path, points, "Real motion held out by subject (CMU, leave one subject out)",
                        label_methods=("static", "global-linear", "clustered", "regional"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--mocap", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("reports/table1_cmu"))
    ap.add_argument("--min-test-spp", type=int, default=4096)
    ap.add_argument("--replot", action="store_true",
                    help="redraw OUT.md and OUT.png from OUT.json (no fitting)")
    args = ap.parse_args(argv)
    json_path = args.out.with_name(args.out.name + ".json")
    if args.replot:
        res = json.loads(json_path.read_text())
        write_text(args.out.with_name(args.out.name + ".md"), markdown(res, res["command"]))
        figure(res, args.out.with_name(args.out.name + ".png"))
        print(f"redrew {args.out}.md and {args.out}.png")
        return 0
    command = " ".join(["python", "scripts/table1_cmu.py"] + (sys.argv[1:] if argv is None else argv))
    try:
        res = sh.run(args.train, args.test, args.mocap, min_test_spp=args.min_test_spp)
    except AomitsubaError as e:
        print(f"table1_cmu: error: {e}", file=sys.stderr)
        return 1
    res["command"] = command
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(json_path, json.dumps(res, indent=2))
    write_text(args.out.with_name(args.out.name + ".md"), markdown(res, command))
    figure(res, args.out.with_name(args.out.name + ".png"))
    print(f"wrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
