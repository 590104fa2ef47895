#!/usr/bin/env python
"""Table 1 on real motion: the paper's grid and the baselines, held out by subject (CMU).

    python scripts/table1_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        [--mocap data/mh_mocap5_4096.zarr] [--out reports/table1_cmu] [--proxy-from reports/accuracy_cmu.json]
    python scripts/table1_cmu.py --replot --proxy-from reports/accuracy_cmu.json

The protocol is in :mod:`experiments.subject_holdout` (and written into the report).
Writes OUT.md, OUT.json and OUT.png. ``--proxy-from``: the report of ``scripts/accuracy_cmu.py``
(the proxy model under this protocol, on the same train and test sets), whose proxy rows the
chart draws beside this table's families (refused when its sets are not this table's).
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


def proxy_points(res: dict, path: Path | None) -> list[dict]:
    """The chart's points of the proxy model from an ``accuracy_cmu`` report (none: no path),
    which must have scored the same train and test sets."""
    if path is None:
        return []
    acc = json.loads(Path(path).read_text())
    for part in ("train", "test"):
        mine, theirs = res[part], acc.get(part, {})
        if (mine["path"], mine["frames"]) != (theirs.get("path"), theirs.get("frames")):
            raise AomitsubaError(f"{path}: its {part} set is {theirs.get('path')} ({theirs.get('frames')} "
                                 f"frames), this table's {mine['path']} ({mine['frames']})")
    return [{"method": "proxy", "label": name, "bytes": r["bytes_per_vertex"], "error": r["mean_abs_error"]}
            for name, r in acc["rows"].items() if name.startswith("proxy")]


def markdown(res: dict, command: str, proxy_from: Path | None = None) -> str:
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
    if proxy_from is not None:
        out += ["", f"The chart's proxy points (the project's default model) come from `{proxy_from}`: "
                    "the same train and test sets, folds and headline, fitted in that report's run "
                    "(`scripts/accuracy_cmu.py`); this table's runs fit the paper's families and the baselines. "
                    f"Chart and page redrawn with `python scripts/table1_cmu.py --replot --proxy-from {proxy_from}`."]
    out += ["", f"Regenerate: `{command}` ({res['machine']}); data: `bash scripts/bake_cmu_data.sh`.", ""]
    return "\n".join(out)


def figure(res: dict, path: Path, proxy_from: Path | None = None) -> None:
    """Error against bytes per vertex of every method (the proxy model's from ``proxy_from``),
    the Pareto front marked."""
    from aomitsuba.validate.plots import bytes_accuracy_plot
    points = [{"method": r["method"], "label": _name(r), "bytes": r["bytes_per_vertex"],
               "error": r["mean_abs_error"]} for r in res["rows"]] + proxy_points(res, proxy_from)
    bytes_accuracy_plot(path, points, "Real motion held out by subject (CMU, leave one subject out)",
                        label_methods=("static", "global-linear", "clustered", "regional", "proxy"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", type=Path, help="required unless --replot")
    ap.add_argument("--test", type=Path, help="required unless --replot")
    ap.add_argument("--mocap", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("reports/table1_cmu"))
    ap.add_argument("--min-test-spp", type=int, default=4096)
    ap.add_argument("--proxy-from", type=Path, default=None,
                    help="accuracy_cmu report whose proxy rows the chart draws (same train/test sets)")
    ap.add_argument("--replot", action="store_true",
                    help="redraw OUT.md and OUT.png from OUT.json (no fitting)")
    args = ap.parse_args(argv)
    json_path = args.out.with_name(args.out.name + ".json")
    if args.replot:
        res = json.loads(json_path.read_text())
        try:
            figure(res, args.out.with_name(args.out.name + ".png"), args.proxy_from)
        except AomitsubaError as e:
            print(f"table1_cmu: error: {e}", file=sys.stderr)
            return 1
        write_text(args.out.with_name(args.out.name + ".md"), markdown(res, res["command"], args.proxy_from))
        print(f"redrew {args.out}.md and {args.out}.png")
        return 0
    if args.train is None or args.test is None:
        ap.error("--train and --test are required (unless --replot)")
    command = " ".join(["python", "scripts/table1_cmu.py"] + (sys.argv[1:] if argv is None else argv))
    try:
        res = sh.run(args.train, args.test, args.mocap, min_test_spp=args.min_test_spp)
    except AomitsubaError as e:
        print(f"table1_cmu: error: {e}", file=sys.stderr)
        return 1
    res["command"] = command
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(json_path, json.dumps(res, indent=2))
    write_text(args.out.with_name(args.out.name + ".md"), markdown(res, command, args.proxy_from))
    figure(res, args.out.with_name(args.out.name + ".png"), args.proxy_from)
    print(f"wrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
