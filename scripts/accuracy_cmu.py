#!/usr/bin/env python
"""Accuracy on real motion: the proxy-sphere model against Table 1's methods, held out by subject.

    python scripts/accuracy_cmu.py --train data/cmu_train128.zarr --test data/cmu_test4096.zarr \
        --mocap data/mh_mocap5_4096.zarr --table1 reports/table1_cmu.json [--out reports/accuracy_cmu]

Protocol and measurements: :mod:`experiments.proxy_holdout` (written into the
report). Writes OUT.md, OUT.json, OUT.png (error against evaluation time and bytes per
vertex, Pareto fronts), OUT_parts.png (per body part) and OUT_worst.png (error maps of the
worst held-out frames). ``--replot`` redraws OUT.md and the charts from OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _repo  # noqa: F401  (experiments/ at the repository root, see scripts/_repo.py)
import numpy as np

from aomitsuba.atomic import write_text
from aomitsuba.errors import AomitsubaError
from experiments import proxy_holdout as ph

TARGETS = ph.TARGETS


def _name(r):
    return r["method"] if r["clusters"] is None else f"{r['method']}({r['clusters']},{r['dims']})"


def points(res: dict, table1: dict) -> list[dict]:
    t = res["eval_seconds_per_frame"]
    pts = [{"method": r["method"], "label": _name(r), "bytes": r["bytes_per_vertex"],
            "error": r["mean_abs_error"], "time_s": t.get(_name(r), np.nan)} for r in table1["rows"]]
    for name in ("proxy", "proxy-u8"):
        r = res["rows"][name]
        pts.append({"method": "proxy", "label": name, "bytes": r["bytes_per_vertex"],
                    "error": r["mean_abs_error"], "time_s": t[name]})
    return pts


def markdown(res: dict, table1: dict, command: str) -> str:
    p, q, st = res["rows"]["proxy"], res["rows"]["proxy-u8"], res["rows"]["static"]
    by = {_name(r): r for r in table1["rows"]}
    lin, paper = by["global-linear"], by["clustered(5,5)"]
    doc = ph.__doc__.split("Protocol:", 1)[1].split("Measured per fold", 1)[0].strip()
    ms = res["eval_seconds_per_frame"]
    out = ["# Accuracy on real motion: proxy-sphere occlusion vs the paper's method (CMU, held out by subject)", "",
           f"Train `{res['train']['path']}` ({res['train']['frames']} frames, {res['train']['spp']} spp), "
           f"test `{res['test']['path']}` ({res['test']['frames']} frames, GT noise "
           f"{res['test']['gt_noise']:.4f}); {res['vertices']} vertices, {res['spheres']} proxy spheres.",
           "", "## Protocol", "", "Protocol: " + doc, "", "## Results", "",
           "Mean abs AO error over every held-out frame and vertex, pooled over the five folds. "
           "Bytes/vertex: what a renderer needs besides the mesh and its skin. ms/frame: Dr.Jit "
           "evaluation of all vertices on this machine's 2 cores, in this run.", "",
           "| method | error | x static | hands | walk clips | DeepMimic | bytes/vertex | ms/frame | fit s |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    mo = res.get("mocap") or {}
    mrows = {_name(r): r["mean_abs_error"] for r in (table1.get("mocap") or {}).get("rows", [])}
    for name, r in (("proxy", p), ("proxy-u8", q)):
        out.append(f"| **{name}** | **{r['mean_abs_error']:.4f}** | {r['mean_abs_error'] / st['mean_abs_error']:.2f} | "
                   f"{r['hands']:.4f} | {r['per_class'].get('walk', float('nan')):.4f} | "
                   f"{mo.get(name, float('nan')):.4f} | {r['bytes_per_vertex']:.1f} | {1e3 * ms[name]:.2f} | "
                   f"{res['fit_seconds']:.1f} |")
    for key in ("regional(5,5)", "global-linear", "clustered(5,15)", "clustered(5,5)", "static"):
        r = by[key]
        out.append(f"| {key} | {r['mean_abs_error']:.4f} | {r['mean_abs_error'] / by['static']['mean_abs_error']:.2f} | "
                   f"- | {r['per_class']['walk']:.4f} | {mrows.get(key, float('nan')):.4f} | "
                   f"{r['bytes_per_vertex']:.0f} | {1e3 * ms.get(key, float('nan')):.2f} | {r['fit_seconds']:.1f} |")
    out += ["", "Per subject (fold): " + ", ".join(f"s{s} {e:.4f}" for s, e in p["per_subject"].items())
            + ". Per class: " + ", ".join(f"{c} {e:.4f}" for c, e in p["per_class"].items()) + ".", "",
            "## Against the targets (issue 14)", "",
            "| target | measured | met |", "|---|---:|---|"]
    checks = [("held-out error <= 0.020", p["mean_abs_error"], p["mean_abs_error"] <= TARGETS["error"]),
              ("walk clips <= 0.012", p["per_class"]["walk"], p["per_class"]["walk"] <= TARGETS["walk"]),
              ("hands <= 0.04", p["hands"], p["hands"] <= TARGETS["hands"]),
              ("DeepMimic <= 0.030", mo.get("proxy", np.nan), mo.get("proxy", np.inf) <= TARGETS["mocap"]),
              ("<= 40 bytes/vertex after u8", q["bytes_per_vertex"], q["bytes_per_vertex"] <= TARGETS["bytes_u8"]),
              (">= 2x better than global linear", lin["mean_abs_error"] / p["mean_abs_error"],
               lin["mean_abs_error"] / p["mean_abs_error"] >= 2),
              ("at <= 1/4 of global linear's bytes", q["bytes_per_vertex"] / lin["bytes_per_vertex"],
               q["bytes_per_vertex"] <= lin["bytes_per_vertex"] / 4),
              (">= 2.5x better than the paper's (5,5)", paper["mean_abs_error"] / p["mean_abs_error"],
               paper["mean_abs_error"] / p["mean_abs_error"] >= 2.5),
              (">= 1000 frames/s", 1 / ms["proxy"], 1 / ms["proxy"] >= 1000),
              ("fit <= 5 min (one fold here)", res["fit_seconds"], res["fit_seconds"] <= 300),
              ("fit of the whole library <= 5 min", res["fit_seconds_all"], res["fit_seconds_all"] <= 300)]
    out += [f"| {n} | {v:.4g} | {'yes' if ok else '**no**'} |" for n, v, ok in checks]
    out += ["", "## Per body part", "", "| part | static | proxy | proxy u8 |", "|---|---:|---:|---:|"]
    out += [f"| {n} | {st['per_part'][n]:.4f} | {p['per_part'][n]:.4f} | {q['per_part'][n]:.4f} |"
            for n in p["per_part"]]
    out += ["", "Worst held-out frames (proxy): " + ", ".join(
        f"{w['label']} row {w['row']} ({w['error']:.4f})" for w in res["worst_frames"]) + ".", "",
        "![error against evaluation time and bytes per vertex](accuracy_cmu.png)", "",
        "![per body part](accuracy_cmu_parts.png)", "",
        "![error maps of the worst frames: GT, proxy model, |error|](accuracy_cmu_worst.png)", "",
        f"Regenerate: `{command}`; data: `bash scripts/bake_cmu_data.sh`.", ""]
    return "\n".join(out)


def figures(res: dict, table1: dict, out: Path) -> None:
    from aomitsuba.validate.plots import bars_plot, speed_accuracy_plot
    speed_accuracy_plot(out.with_name(out.name + ".png"), points(res, table1),
                        "Real motion held out by subject (CMU): error vs evaluation time and bytes/vertex")
    rows = res["rows"]
    parts = list(rows["proxy"]["per_part"])
    bars_plot(out.with_name(out.name + "_parts.png"), parts,
              {k: [rows[k]["per_part"][n] for n in parts] for k in ("static", "proxy", "proxy-u8")},
              "mean |AO error|", "Per body part, held-out subjects")


def worst_maps(res: dict, test: Path, model_path: Path | None, out: Path) -> None:
    """GT, prediction and |error| on the skin for the worst frames (model fitted on all train)."""
    from aomitsuba.bake.dataset import Dataset
    from aomitsuba.camera import Camera
    from aomitsuba.character import load_character
    from aomitsuba.model.data import load_training_data
    from aomitsuba.motion.retarget import skin
    from aomitsuba.validate.inputs import motion_at
    from aomitsuba.validate.plots import _plt
    from aomitsuba.validate.raster import Rasterizer
    _, ate, _, _, _, meta = load_training_data(test)
    ds = Dataset.open(test)
    ch = load_character(ds.attrs["character"])
    motions = ds.motions()
    rast = Rasterizer(480, 560, backend="pyrender")
    plt = _plt()
    fig, axes = plt.subplots(len(res["worst_frames"]), 3, figsize=(7.5, 3.3 * len(res["worst_frames"])), dpi=100)
    cmap = plt.get_cmap("inferno")
    for i, w in enumerate(res["worst_frames"]):
        row = w["row"]
        m, f = motion_at(motions, row)
        v, _ = skin(ch, m, [f])
        v = v[0]
        c = v.mean(0)
        cam = Camera("front", eye=tuple(c + np.array([0.0, -3.2, 0.2])), target=tuple(c), fov_deg=35,
                     width=480, height=560)
        pred = res["_pred"][row]
        err = np.abs(pred - ate[row])
        for j, (vals, title) in enumerate(((ate[row], "GT"), (pred, "proxy"), (None, "|error| (0-0.2)"))):
            img = rast.render(v, ch.faces, cam, values=vals) if vals is not None else \
                rast.render(v, ch.faces, cam, colors=cmap(np.clip(err / 0.2, 0, 1))[:, :3].astype(np.float32))
            rgb = np.where(img.mask[..., None], np.clip(img.rgb, 0, 1) ** (1 / 2.2), 1.0)
            axes[i, j].imshow(rgb)
            axes[i, j].set_axis_off()
            axes[i, j].set_title(f"{title}" + (f" - {w['label']} ({w['error']:.3f})" if j == 0 else ""), fontsize=7)
    from aomitsuba.validate.plots import save_figure
    save_figure(fig, out.with_name(out.name + "_worst.png"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--train", required=True, type=Path)
    ap.add_argument("--test", required=True, type=Path)
    ap.add_argument("--mocap", type=Path, default=None)
    ap.add_argument("--table1", type=Path, default=Path("reports/table1_cmu.json"))
    ap.add_argument("--out", type=Path, default=Path("reports/accuracy_cmu"))
    ap.add_argument("--replot", action="store_true")
    args = ap.parse_args(argv)
    json_path = args.out.with_name(args.out.name + ".json")
    try:
        table1 = json.loads(args.table1.read_text())
    except (OSError, ValueError) as e:
        print(f"accuracy_cmu: error: {args.table1}: {e}", file=sys.stderr)
        return 1
    if args.replot:
        res = json.loads(json_path.read_text())
        write_text(args.out.with_name(args.out.name + ".md"), markdown(res, table1, res["command"]))
        figures(res, table1, args.out)
        return 0
    command = " ".join(["python", "scripts/accuracy_cmu.py"] + (sys.argv[1:] if argv is None else argv))
    try:
        res = ph.run(args.train, args.test, args.mocap, table1)
    except AomitsubaError as e:
        print(f"accuracy_cmu: error: {e}", file=sys.stderr)
        return 1
    res["command"] = command
    args.out.parent.mkdir(parents=True, exist_ok=True)
    pred = res.pop("_pred")
    write_text(json_path, json.dumps(res, indent=2))
    write_text(args.out.with_name(args.out.name + ".md"), markdown(res, table1, command))
    figures(res, table1, args.out)
    res["_pred"] = pred
    worst_maps(res, args.test, None, args.out)
    print(f"wrote {args.out}.md and {args.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
