"""Step 5: the stability suite on the model (:mod:`aomitsuba.validate.stability` holds the
array-level studies): each motion class held out of training, cluster-switch pops, training on
noisy GT, extrapolation away from the clusters, clusters x dims sensitivity and more clusters
than motion classes. The studies that refit are skipped without a training split; the
cluster-only ones say why they are not measured for a model without pose clusters."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from sklearn.base import clone

from ...model.baselines import clustered_like, without_blending
from ...model.evaluate import mean_abs_error
from ...motion.cmu import label_class
from .. import plots
from .. import stability as suite
from ..html import fmt
from .accuracy import Accuracy
from .context import Run, Step, shape, spread
from .reference import Reference
from .speed import SpeedAccuracy


@dataclass(kw_only=True)
class Stability(Step):
    """``studies``: the ``metrics["stability"]`` dict (``held_out_class``, ``transitions``,
    ``noisy_gt``, ``extrapolation``, ``grid``, ``tiny_clusters``; those skipped absent);
    ``figures`` {study: page link} of the studies drawn; ``study_skipped`` {study: reason} of the
    studies skipped for want of a training split. ``metrics``: {"stability"}."""

    studies: dict
    figures: dict
    study_skipped: dict


def stability(run: Run, ref: Reference, acc: Accuracy, speed: SpeedAccuracy) -> Stability:
    """Run the studies (see the module docstring)."""
    inp, s = run.inputs, run.settings
    step = Step()
    model = inp.model
    template = clone(model)
    test, train = run.test, run.train
    out = {}
    figs = {}
    skipped = {}  # study -> reason (no training split)

    # held-out class: by motion class ("walk" of "walk:s3"), so that a hold-out by subject
    # (whose test labels never train anyway) still measures a motion never trained on
    if run.split:
        classes = np.array([label_class(c) for c in inp.labels])
        ho = suite.held_out_class(template, inp.inputs_for(model), inp.ao, classes, test, groups=inp.sequence)
        out["held_out_class"] = ho
        step.values["held_out_class"] = ho["max_ratio"]
        names = list(ho["classes"])
        p, figs["held_out"] = run.rel("held_out_class.png")
        plots.bars_plot(p, names, {"in-class": [ho["classes"][c]["in_class"] for c in names],
                                   "class held out": [ho["classes"][c]["held_out"] for c in names]},
                        "mean |error|", "Held-out motion class")
    else:
        skipped["held_out_class"] = step.skip("stability.held_out_class", "the configuration without each class",
                                              ("held_out_class",))

    # cluster transitions (the model as given on the test frames)
    k, _ = shape(model)
    if k is not None and k > 1:
        tp = suite.transition_pops(acc.pred, inp.ao[test], acc.nearest, inp.sequence[test],
                                   inp.frame_index[test])
        nearest = without_blending(model)   # the same clusters and fits, nearest cluster only
        tpn = suite.transition_pops(nearest.predict(inp.features[test]), inp.ao[test], acc.nearest,
                                    inp.sequence[test], inp.frame_index[test])
        out["transitions"] = {"pop": tp["pop"], "switches": tp["switches"], "transitions": tp["transitions"],
                              "pop_without_blending": tpn["pop"]}
        step.values["pop"] = tp["pop"]
        p, figs["transitions"] = run.rel("transitions.png")
        plots.transitions_plot(p, tp["dm"], tp["dg"], tp["switch"],
                               f"Frame-to-frame AO change; pop = {fmt(tp['pop'], 3)} "
                               f"(same clusters without blending: {fmt(tpn['pop'], 3)})")
    else:
        out["transitions"] = {"pop": None, "reason": "the model has one cluster: no switches" if k else
                              "the proxy model has no pose clusters: no switches"}

    # noisy GT: training frames re-baked at low spp, tested against the reference frames
    if run.split:
        tr_rows = np.flatnonzero(train)
        tr_rows = tr_rows[spread(len(tr_rows), s.noise_frames)]
        by_spp, t_by_spp = {}, {}
        for spp in s.noise_spps:
            by_spp[int(spp)] = inp.bake(tr_rows, int(spp), "noisy-train")[0]
            t_by_spp[int(spp)] = speed.bakes.get(int(spp))
            if t_by_spp[int(spp)] is None:
                t_by_spp[int(spp)] = inp.bake(ref.rows, int(spp), "test")[0]
        x = inp.inputs_for(model)
        nr = suite.noise_robustness(template, x[tr_rows], by_spp, x[ref.rows],
                                    ref.ao, t_by_spp, groups=inp.sequence[tr_rows])
        nr["train_frames"] = int(len(tr_rows))
        out["noisy_gt"] = nr
        step.values["noise_degradation"] = nr["degradation"]
        p, figs["noise"] = run.rel("noisy_gt.png")
        plots.noise_plot(p, nr["spp"], nr["model_error"], nr["gt_noise"],
                         f"Fitted on noisy GT ({len(tr_rows)} frames), tested vs {s.ref_spp} spp")
    else:
        skipped["noisy_gt"] = step.skip("stability.noisy_gt", "the configuration on low-spp GT",
                                        ("noise_degradation",))

    # extrapolation: error against distance to the nearest cluster
    fe = acc.err.mean(axis=1)
    if k is None:
        out["extrapolation"] = {"far_near_ratio": None,
                                "reason": "the proxy model has no pose clusters to be far from"}
    else:
        ex = suite.extrapolation(model, inp.features[test], fe)
        out["extrapolation"] = {k2: ex[k2] for k2 in ("bin_edges", "bin_error", "bin_count", "far_near_ratio",
                                                      "spearman")}
        step.values["extrapolation"] = ex["far_near_ratio"]
        p, figs["extrapolation"] = run.rel("extrapolation.png")
        plots.extrapolation_plot(p, ex["distance"], ex["error"], ex["bin_edges"], ex["bin_error"],
                                 f"Error vs distance to nearest cluster (Spearman {fmt(ex['spearman'], 2)})")

    if run.split:
        # clusters x dims (from the speed-accuracy grid, errors vs reference)
        grid = speed.grid
        best = float(np.nanmin(grid["error"])) if np.isfinite(grid["error"]).any() else math.nan
        refit_err_ref = mean_abs_error(acc.refit.predict(inp.inputs_for(model)[ref.rows]), ref.ao)
        out["grid"] = {"clusters": grid["clusters"], "dims": grid["dims"], "error": grid["error"],
                       "best": best, "model_error": refit_err_ref, "failures": grid["failures"]}
        step.values["grid_best_ratio"] = refit_err_ref / best if math.isfinite(best) else None
        p, figs["grid"] = run.rel("grid.png")
        plots.grid_plot(p, grid["clusters"], grid["dims"], grid["error"],
                        f"Clusters x dims: error vs {s.ref_spp}-spp reference",
                        mark=None if k is None else shape(acc.refit))

        # tiny clusters: more clusters than distinct motions
        tc = suite.tiny_clusters(clustered_like(model), inp.features[train], inp.ao[train],
                                 inp.labels[train], inp.features[ref.rows], ref.ao,
                                 s.tiny_multiples, groups=inp.sequence[train])
        out["tiny_clusters"] = tc
        step.values["tiny_clusters"] = tc["ratio"]
        ok = [r for r in tc["rows"] if r["failure"] is None]
        p, figs["tiny"] = run.rel("tiny_clusters.png")
        plots.curve_plot(p, [r["k"] for r in ok], {"error vs reference": [r["error"] for r in ok]},
                         "clusters K", "mean |error|", f"More clusters than the {tc['n_classes']} motion classes",
                         logx=True)
    else:
        skipped["grid"] = step.skip("stability.grid", "the clusters x dims grid", ("grid_best_ratio",))
        skipped["tiny_clusters"] = step.skip("stability.tiny_clusters", "the configuration with more clusters",
                                             ("tiny_clusters",))
    step.metrics["stability"] = out
    return step.finish(Stability, studies=out, figures=figs, study_skipped=skipped)
