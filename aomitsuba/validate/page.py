"""The validation report's page (``report.html``): renders the steps' records
(:mod:`aomitsuba.validate.steps`) and the verdict; measures nothing and writes no picture.

Sections in order: banner, Findings (:func:`findings`: where and why the model errs, in a few
sentences), Thresholds, Data and model, Accuracy per vertex, Image comparisons, Speed vs
accuracy (with the Table 1 analog), Stability, Reproduce."""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from ..plain import versions
from .compare import PAIRS
from .html import Html, fmt
from .steps import Accuracy, Reference, Run, SpeedAccuracy, Stability, Views
from .steps.context import NO_SPLIT


def error_regions(vertex_err: np.ndarray, weights: np.ndarray, names, top: float = 0.02, n: int = 3):
    """Where the largest errors sit: the bones that dominate the skin weights of the ``top``
    fraction of vertices by error. Returns [(bone, share of those vertices, their mean error)]."""
    k = max(1, int(round(top * len(vertex_err))))
    idx = np.argsort(vertex_err)[-k:]
    bone = np.asarray(weights)[idx].argmax(axis=1)
    out = []
    for b, c in zip(*np.unique(bone, return_counts=True)):
        out.append((str(names[b]), c / k, float(vertex_err[idx][bone == b].mean())))
    return sorted(out, key=lambda t: -t[1])[:n]


def findings(run: Run, metrics: dict, acc: Accuracy, ref: Reference, skipped: dict) -> list[str]:
    """A few sentences that say where and why the model errs, from the measurements
    (``metrics``: the run's metrics.json sections; ``skipped``: every skipped section)."""
    am, st, inp = metrics["accuracy"], metrics.get("stability", {}), run.inputs
    vr = am["vs_reference"]
    gt = f"{inp.spp}-spp GT" if inp.gt_sampling in (None, f"{inp.spp} spp") else f"GT ({inp.gt_sampling})"
    floor = (f"the dataset's own {gt} is {fmt(vr['dataset_gt'])} from the reference, a floor no "
             "model fitted to it can be expected to beat by much.")
    if vr["refit"] is not None:
        out = [f"Held-out error {fmt(vr['refit'])} per vertex against the {run.settings.ref_spp}-spp reference "
               f"(model as given {fmt(vr['model'])}); the static baseline {fmt(vr['static'])}; " + floor]
    else:
        out = [f"Error of the model as given {fmt(vr['model'])} per vertex against the {run.settings.ref_spp}-spp "
               f"reference, on all frames: {NO_SPLIT}, so there is no held-out refit, no static baseline and "
               f"no study that refits ({len(skipped)} sections skipped); " + floor]
    pc = am["per_class"]
    worst_c = max(pc, key=pc.get)
    w = ref.worst_row
    if len(pc) > 1:
        out.append(f"Against the dataset GT, the worst motion class is {worst_c} ({fmt(pc[worst_c])}; best "
                   f"{min(pc, key=pc.get)} {fmt(min(pc.values()))}); the worst test frame {w} ({inp.labels[w]}) is "
                   "shown under Image comparisons.")
    else:
        out.append(f"Against the dataset GT, the error on {worst_c} (the only class tested) is {fmt(pc[worst_c])}; "
                   f"the worst test frame {w} is shown under Image comparisons.")
    regions = error_regions(acc.err.mean(axis=0), inp.character.weights, inp.character.skeleton.names)
    out.append("The largest per-vertex errors (top 2 % of vertices) are skinned mostly to "
               + ", ".join(f"{b} ({100 * sh:.0f} %, mean {fmt(e)})" for b, sh, e in regions)
               + " (bone of the largest skin weight; see the painted body).")
    views = metrics["views"]["mean"]
    if "gt_vs_reference" in views:
        out.append(f"Image MAE: model vs GT raster (a) {fmt(views['model_vs_gt']['mae'])}; GT per-vertex raster vs "
                   f"Mitsuba per-pixel AO (b) {fmt(views['gt_vs_reference']['mae'])}, the cost of storing AO per "
                   f"vertex at all; end to end (c) {fmt(views['model_vs_reference']['mae'])}.")
    ho = st.get("held_out_class")
    if ho:
        c = ho["worst_class"]
        v = ho["classes"][c]
        sc = am["static_on_test"]["per_class"].get(c)
        cmp = "" if sc is None else (f", {'worse than' if v['held_out'] > sc else 'still better than'} the "
                                     f"static baseline on those frames ({fmt(sc)})")
        out.append(f"Unseen motion is the weak spot: with {c} left out of training its error (vs the dataset "
                   f"GT) grows {fmt(v['ratio'], 2)}x to {fmt(v['held_out'])}{cmp}.")
    tr = st.get("transitions", {})
    if tr.get("pop") is not None:
        out.append(f"Cluster switches: pop {fmt(tr['pop'], 3)} with blending, {fmt(tr['pop_without_blending'], 3)} "
                   f"without ({tr['switches']} switches in the test sequences).")
    ex = st.get("extrapolation")
    if ex and ex.get("far_near_ratio") is not None:
        out.append(f"Poses far from every cluster err more: the farthest 10 % have {fmt(ex['far_near_ratio'], 2)}x "
                   f"the error of the nearest half (rank correlation {fmt(ex['spearman'], 2)}).")
    return out


def write_page(path, run: Run, metrics: dict, steps: dict, verdict: dict, passed: bool, skipped: dict,
               command: str, total_s: float):
    """Write ``report.html`` at ``path``. ``steps``: the records by step name ("reference",
    "accuracy", "views", "speed_accuracy", "stability"); ``skipped``: every skipped section;
    ``total_s``: the run time stated under Reproduce."""
    inp = run.inputs
    ref, acc = steps["reference"], steps["accuracy"]
    page = Html(f"AO model validation: {_name(inp.model_path)} on {_name(inp.dataset)}")
    d, m, pr = metrics["data"], metrics["model"], metrics["protocol"]
    n_skip = sum("skipped" in v for v in verdict.values())
    page.banner(passed, ("PASS" if passed else "FAIL") + f": {sum(v['passed'] is False for v in verdict.values())} "
                + (f"of {len(verdict) - n_skip} measured thresholds failed, {n_skip} skipped (no training frames)"
                   if n_skip else f"of {len(verdict)} thresholds failed"))
    page.h2("Findings", "findings")
    page.raw("<ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in findings(run, metrics, acc, ref, skipped))
             + "</ul>")
    page.h2("Thresholds", "thresholds")
    rows, cls = [], []
    for name, v in verdict.items():
        status = {True: "pass", False: "FAIL", None: "not measured"}[v["passed"]]
        if "skipped" in v:
            status = f"skipped: {v['skipped']}"
        rows.append([name, v["what"], v["value"], ("<= " if v["direction"] == "max" else ">= ") + fmt(v["limit"]), status])
        cls.append({4: "pass" if v["passed"] else ("fail" if v["passed"] is False else "")})
    page.table(["threshold", "measures", "value", "limit", "result"], rows, left_cols=2, classes=cls)
    page.p("Defaults and their justification: <code>aomitsuba/validate/thresholds.py</code>; override with "
           "<code>--thresholds FILE</code>.")
    if skipped:
        page.p("<b>Skipped sections</b> (not measured; no pass is claimed for their thresholds; the verdict is "
               "that of the measured thresholds):")
        page.table(["section", "reason"], [[k, r] for k, r in skipped.items()], left_cols=2)
    page.h2("Data and model", "data")
    rm = metrics["reference"]
    page.table(["", ""], [
        ["dataset", d["dataset"]], ["character", f"{d['character']} ({d['vertices']:,} vertices, hash {d['character_hash']})"],
        ["frames", f"{d['frames']:,} in {d['sequences']} sequences; test: {d['test_frames']:,} frames in "
                   f"{d['test_sequences']} sequences"],
        ["protocol", f"{pr['kind']}: {pr['description']}. Test {pr['test_frames']:,} frames in "
                     f"{pr['test_sequences']} sequences, train {pr['train_frames']:,} frames in "
                     f"{pr['train_sequences']} sequences"
                     + (f"; {pr['sequences_in_both']} sequences have frames in both" if pr["sequences_in_both"] else "")],
        ["classes", ", ".join(f"{c} {n}" for c, n in d["classes"].items())],
        ["GT", f"{d['gt_spp']} spp per vertex, mean std error on test frames {fmt(d['gt_noise_test'])}"],
        ["reference", f"{rm['spp']} spp on {len(rm['frames'])} test frames, "
                      f"mean std error {fmt(rm['mean_std_error'])}; dataset GT vs reference "
                      f"{fmt(rm['dataset_gt_vs_reference'])}"],
        ["model", f"{m['file']}: {m['estimator']} K={m['clusters']} D={m['dims']}, {m['bytes']:,} bytes"],
        ["parameters", json.dumps(m["params"])]], left_cols=2)
    _accuracy(page, run, ref, acc)
    _views(page, run, steps["views"])
    _speed(page, run, steps["speed_accuracy"])
    _stability(page, run, steps["stability"])
    page.h2("Reproduce", "reproduce")
    page.p(f"<code>{command}</code>" if command else "Generated by aomitsuba.validate.run_validation.")
    page.p("Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()) +
           f". Run time {fmt(total_s, 1)} s.")
    page.write(path)


def _name(path) -> str:
    return Path(str(path)).name


def _accuracy(page: Html, run: Run, ref: Reference, acc: Accuracy) -> None:
    inp, test = run.inputs, run.test
    vs_ref, vm, noise = acc.vs_ref, acc.vm, acc.noise
    page.h2("Accuracy per vertex", "accuracy")
    if acc.in_sample:
        page.p("<b>Note:</b> the model's metadata says it was fitted on this dataset, so the test frames "
               "were in its training set and the 'as given' numbers are in-sample. "
               + ("The refitted row (same configuration, training sequences only) is the honest held-out "
                  "error." if acc.refit is not None else "Without a training split there is no held-out "
                  "refit to compare with."))
    nref = len(ref.rows)
    where = "the held-out test sequences" if run.split else "all frames (nothing is held out)"
    page.p(f"Mean |error| per vertex on {where}: against the reference bake of {nref} "
           f"test frames ({run.settings.ref_spp} spp; the thresholds use these) and against the dataset's own GT on "
           f"all {int(test.sum())} test frames ({inp.gt_sampling or f'{inp.spp} spp'}, which includes that GT's noise).")
    rows = [["model as given", vs_ref["model"], vm["mae"], vm["rmse"], vm["psnr"], vm["p99"], vm["max"]]]
    if acc.refit is not None:
        rows += [["same configuration refitted on training sequences", vs_ref["refit"], acc.held, None, None, None,
                  None],
                 ["static baseline (refitted alike)", vs_ref["static"], acc.static_err, None, None, None, None]]
    rows += [["the dataset GT itself", vs_ref["dataset_gt"], None, None, None, None, None],
             ["GT noise (mean std error, test frames)", None, noise, None, None, None, None]]
    page.table(["", f"vs reference ({nref} frames)", "vs dataset GT", "RMSE vs GT", "PSNR vs GT (dB)",
                "p99 vs GT", "max vs GT"], rows)
    if acc.refit is None:
        page.p(f"<b>Skipped</b>: the same configuration refitted on training sequences, and the static "
               f"baseline refitted alike ({NO_SPLIT}).")
    page.table(["class", "mean |error|"], [[c, e] for c, e in acc.per_class.items()])
    page.figure(acc.figures["frames"], "Mean |AO error| per test frame against the dataset's GT; grey lines "
                "separate sequences, red ticks mark frames where the nearest cluster changes; the dashed line is "
                "the GT's own standard error.")
    page.figure(acc.figures["histogram"], "Distribution of |error| over all test vertices and frames (log count).")
    for r, cap in acc.figures["body"]:
        page.figure(r, cap, width=360)


def _views(page: Html, run: Run, v: Views) -> None:
    inp, s = run.inputs, run.settings
    page.h2("Image comparisons", "images")
    page.p("Each row: one test frame from one scene camera. GT is the per-vertex AO of the reference "
           f"bake ({s.ref_spp} spp) drawn by the same raster as the model; the Mitsuba reference traces "
           f"AO per pixel ({s.image_spp} spp). Heatmaps: |difference| inside the character, silhouette "
           "pixels excluded. (a) model vs GT = model error; (b) GT vs Mitsuba = the limit of storing AO "
           "per vertex at all; (c) model vs Mitsuba = end to end. Images are linear AO shown through the "
           "sRGB curve.")
    if not inp.reference_images:
        page.p("<b>No Mitsuba per-pixel reference renderer was available</b>: (b), (c) and camera "
               "agreement are not measured.")
    rows_t = []
    for m, _ in v.results:
        for p in PAIRS:
            mm = m["metrics"].get(p)
            if mm:
                rows_t.append([str(m["frame"]), m["camera"], p, mm["mae"], mm["rmse"], mm["psnr"], mm["ssim"],
                               mm["flip"], m["pixels"], "-" if m["iou"] is None else fmt(m["iou"], 5)])
    page.raw(f"<details><summary>Per-view metrics ({len(v.results)} views)</summary>")
    page.table(["frame", "camera", "comparison", "MAE", "RMSE", "PSNR (dB)", "SSIM", "FLIP", "pixels",
                "silhouette IoU"], rows_t, left_cols=3)
    page.raw("</details>")
    agg = v.mean
    page.table(["mean over views", "MAE", "RMSE", "PSNR", "SSIM", "FLIP"],
               [[p] + [agg[p][k] for k in ("mae", "rmse", "psnr", "ssim", "flip")] for p in agg])
    for m, figs in v.results:
        tag = ", the model's worst test frame" if m["frame"] == v.worst_row else ""
        page.h3(f"frame {m['frame']} ({inp.labels[m['frame']]}{tag}), camera {m['camera']}")
        for rel, cap, width in figs:
            page.figure(rel, cap, width=width)


def _speed(page: Html, run: Run, sp: SpeedAccuracy) -> None:
    s = run.settings
    page.h2("Speed vs accuracy", "speed")
    page.p(("Every method refitted on the training sequences" if sp.skip_reason is None else
            "Only the model as given and the GT bake (<b>skipped</b>: static, global-linear and the clusters x "
            f"dims grid, refitted on training frames; {NO_SPLIT})")
           + ", scored against the reference bake of test "
           f"frames ({s.ref_spp} spp). Evaluation time: Dr.Jit (LLVM, this machine's CPU) per frame, "
           "blending included, best of repeats; the GT bake's time is Mitsuba ray tracing per frame and "
           "its bytes a float32 table of the test animation's per-vertex AO. Circled: the Pareto front "
           "(nothing else is both faster/smaller and more accurate). Timings share 2 CPU cores with "
           "other work and are indicative.")
    page.figure(sp.chart, "Speed (left) and size (right) against mean |AO error|.", width=1100)
    page.h3("Table 1 analog (Kirk & Arikan 2006)")
    page.p("Kirk & Arikan's Table 1 reports, per clusters x dims, the mean AO error and the model size on "
           "their character; their numbers are shown beside ours for the same (K, D) for orientation only "
           "(another character, motion set and GT). Compression: a float32 table of the test animation's "
           "per-vertex AO over the method's bytes.")
    page.table(["method", "config", "bytes", "bytes/vertex", "compression", "eval ms/frame", "fit s",
                "error vs ref", "error vs dataset GT", "paper error", "paper MB"],
               [[r["method"], r["label"], r["bytes"], r["bytes_per_vertex"], r["compression"],
                 1e3 * r["time_s"], r["fit_seconds"], r["error"], r["error_vs_dataset_gt"],
                 r["paper_error"], r["paper_mb"]] for r in sp.table1], left_cols=2)


def _stability(page: Html, run: Run, st: Stability) -> None:
    s = run.settings
    out, figs, skipped = st.studies, st.figures, st.study_skipped
    page.h2("Stability", "stability")
    page.h3("Held-out motion class")
    if "held_out_class" in skipped:
        page.p(f"<b>Skipped</b>: {skipped['held_out_class']}.")
    else:
        ho = out["held_out_class"]
        page.p("Each class in turn is left out of training; its test sequences are scored by that model and by "
               "the model trained on every class. The ratio shows how far the model extrapolates to unseen motion.")
        page.table(["class", "in-class", "held out", "ratio", "frames"],
                   [[c, v["in_class"], v["held_out"], v["ratio"], v["frames"]] for c, v in ho["classes"].items()])
        page.figure(figs["held_out"], "Error with and without the class in training.")
    page.h3("Cluster transitions")
    if "transitions" in figs:
        t = out["transitions"]
        page.p(f"{t['switches']} nearest-cluster switches over {t['transitions']} consecutive test transitions. "
               "Pop = (model change / GT change at switches) / (the same ratio elsewhere); 1 means no pop. "
               f"Measured {fmt(t['pop'], 3)}; the same clusters without blending: {fmt(t['pop_without_blending'], 3)}.")
        page.figure(figs["transitions"], "Mean |AO(t+1) - AO(t)| per transition: model, GT, switches in red.")
    else:
        page.p(out["transitions"]["reason"])
    page.h3("Noisy ground truth")
    if "noisy_gt" in skipped:
        page.p(f"<b>Skipped</b>: {skipped['noisy_gt']}.")
    else:
        nr = out["noisy_gt"]
        page.p(f"The configuration refitted on {nr['train_frames']} training frames re-baked at each spp, scored "
               f"against the {s.ref_spp}-spp reference; dashed: the error of the spp data itself.")
        page.table(["spp", "model error", "GT noise at spp"],
                   [[sp, e, (nr["gt_noise"] or [None] * len(nr["spp"]))[i]]
                    for i, (sp, e) in enumerate(zip(nr["spp"], nr["model_error"]))])
        page.figure(figs["noise"], "Model error vs training spp.")
    page.h3("Extrapolation")
    if "extrapolation" not in figs:
        page.p(f"Not measured: {out['extrapolation']['reason']}.")
    else:
        page.p(f"Error of the 10 % farthest test poses over the nearest 50 %: "
               f"{fmt(out['extrapolation']['far_near_ratio'], 3)}.")
        page.figure(figs["extrapolation"], "Per test frame: distance to the nearest cluster (the model's "
                                           "metric) vs error.")
    page.h3("Clusters x dims sensitivity")
    if "grid" in skipped:
        page.p(f"<b>Skipped</b>: {skipped['grid']}.")
    else:
        g = out["grid"]
        page.p(f"Best grid error {fmt(g['best'])}; the model's configuration {fmt(g['model_error'])} (red box).")
        page.figure(figs["grid"], "Mean |error| vs reference for each (clusters, dims).")
    page.h3("Tiny clusters")
    if "tiny_clusters" in skipped:
        page.p(f"<b>Skipped</b>: {skipped['tiny_clusters']}.")
    else:
        page.table(["clusters", "error", "smallest cluster (train frames)", "failure"],
                   [[r["k"], r["error"], r["min_size"], r["failure"] or ""] for r in out["tiny_clusters"]["rows"]])
        page.figure(figs["tiny"], "Error as clusters outnumber the motion classes.")
