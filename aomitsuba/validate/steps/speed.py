"""Step 4: speed against accuracy: every method refitted on the training sequences (static,
global-linear, the clusters x dims grid with and without blending, the model's configuration;
without a training split only the model as given), timed and scored against the reference bake,
beside the GT bake itself at each ``bake_spps``; the Pareto fronts and the Table 1 analog."""

from __future__ import annotations

import time
from dataclasses import dataclass

from ...model import GlobalLinearAO, NearestClusterAO, StaticAO
from ...model.baselines import clustered_like
from ...model.evaluate import mean_abs_error, seconds_per_frame
from ...model.io import model_bytes
from ...paper import TABLE1 as PAPER_TABLE1
from .. import plots, stability
from .accuracy import Accuracy
from .context import Run, Step, label, shape
from .reference import Reference


@dataclass(kw_only=True)
class SpeedAccuracy(Step):
    """``points``: one dict per method and configuration (``method``, ``label``, ``clusters``,
    ``dims``, ``bytes``, ``time_s`` per frame, ``error`` vs the reference, ``error_vs_dataset_gt``,
    ``fit_seconds``, ``pareto_time``/``pareto_bytes``; GT bakes add ``spp``, ``mean_std_error``);
    ``grid``: :func:`~aomitsuba.validate.stability.grid_sensitivity`'s result (None without a
    split); ``bakes`` {spp: [N,V] the reference rows baked at spp}; ``table1``: the points with
    ``bytes_per_vertex``, ``compression``, ``paper_error``, ``paper_mb``; ``chart``: the page link;
    ``skip_reason``: why the refitted methods are missing (None when measured).
    ``metrics``: {"speed_accuracy", "table1"}."""

    points: list
    grid: dict | None
    bakes: dict
    table1: list
    chart: str
    skip_reason: str | None


def _eval_time(model, features, repeats: int) -> float:
    """Seconds per frame of Dr.Jit evaluation (blending weights included)."""
    return seconds_per_frame(model, features, repeats)


def speed_accuracy(run: Run, ref: Reference, acc: Accuracy) -> SpeedAccuracy:
    """Time and score every method (see the module docstring)."""
    inp, s = run.inputs, run.settings
    step = Step()
    xtr, atr, gtr = inp.features[run.train], inp.ao[run.train], inp.sequence[run.train]
    rows, ao_ref = ref.rows, ref.ao
    xr = inp.features[rows]
    points = []

    def add(method, label_, model, fit_s, extra=None):
        x = inp.inputs_for(model)
        pred = model.predict(x[rows])
        e_ref = mean_abs_error(pred, ao_ref)
        e_gt = mean_abs_error(model.predict(x[run.test]), inp.ao[run.test])
        t = _eval_time(model, x[run.test], s.timing_repeats)
        k, d = shape(model)
        pt = {"method": method, "label": label_, "clusters": k, "dims": d, "bytes": int(model_bytes(model)),
              "time_s": t, "error": e_ref, "error_vs_dataset_gt": e_gt, "fit_seconds": fit_s}
        pt.update(extra or {})
        points.append(pt)
        return pt

    grid, skipped = None, None
    if run.split:
        for name, est in (("static", StaticAO()), ("global-linear", GlobalLinearAO())):
            t0 = time.perf_counter()
            m = est.fit(xtr, atr, groups=gtr)
            add(name, name, m, time.perf_counter() - t0)
        grid = stability.grid_sensitivity(clustered_like(inp.model), xtr, atr, xr, ao_ref,
                                          s.grid_clusters, s.grid_dims, groups=gtr)
        for (k, d), m in grid["models"].items():
            add("clustered+MLS", f"K{k} D{d}", m, grid["fit_seconds"][(k, d)])
            add("nearest-cluster", f"K{k} D{d}", NearestClusterAO.of(m), float("nan"))
        add("model", f"model {label(acc.refit)}", acc.refit,
            acc.metrics["accuracy"]["refit_on_train"]["fit_seconds"])
    else:  # the model as given is timed and scored; nothing is refitted
        skipped = step.skip("speed_accuracy.refitted_methods",
                            "static, global-linear and the clusters x dims grid")
        add("model", f"model {label(inp.model)} (as given)", inp.model, None)
    # the GT bake itself: ray tracing at spp, bytes = a float32 table of the test frames
    n_test = int(run.test.sum())
    bake_rows = []
    for spp in s.bake_spps:
        ao_s, se_s, t_s = inp.bake(rows, int(spp), "test")
        pt = {"method": "GT bake", "label": f"{spp} spp", "clusters": None, "dims": None,
              "bytes": int(n_test * inp.character.n_vertices * 4), "time_s": t_s,
              "error": mean_abs_error(ao_s, ao_ref),
              "error_vs_dataset_gt": None, "fit_seconds": None, "spp": int(spp),
              "mean_std_error": float(se_s.mean())}
        points.append(pt)
        bake_rows.append((int(spp), ao_s))
    front_t = plots.pareto_front([p["time_s"] for p in points], [p["error"] for p in points])
    front_b = plots.pareto_front([p["bytes"] for p in points], [p["error"] for p in points])
    for p, a, b in zip(points, front_t, front_b):
        p["pareto_time"], p["pareto_bytes"] = bool(a), bool(b)
    step.metrics["speed_accuracy"] = {"points": points, "reference_spp": s.ref_spp,
                                      "reference_frames": int(len(rows)),
                                      "grid_failures": grid["failures"] if grid else None}
    p_chart, r_chart = run.rel("speed_accuracy.png")
    plots.speed_accuracy_plot(p_chart, points, title=f"Speed vs accuracy ({inp.character.name}; error vs "
                              f"{s.ref_spp}-spp reference on {len(rows)} test frames)")
    table1 = table1_rows(points, inp.character.n_vertices, n_test)
    step.metrics["table1"] = table1
    return step.finish(SpeedAccuracy, points=points, grid=grid, bakes=dict(bake_rows), table1=table1,
                       chart=r_chart, skip_reason=skipped)


def table1_rows(points: list[dict], n_vertices: int, n_test: int) -> list[dict]:
    """The Table 1 analog: every point with its bytes per vertex, its compression (a float32
    table of the ``n_test`` test frames' per-vertex AO over its bytes) and, for the blended
    clustered configurations, the paper's error and MB at the same (K, D)
    (:data:`aomitsuba.paper.TABLE1`)."""
    v = n_vertices
    rows = []
    for p in points:
        k, d = p.get("clusters"), p.get("dims")
        pe = PAPER_TABLE1.get((k, d)) if p["method"] == "clustered+MLS" else None
        rows.append({**p, "bytes_per_vertex": p["bytes"] / v,
                     "compression": (n_test * v * 4) / p["bytes"] if p["bytes"] else None,
                     "paper_error": pe[0] if pe else None, "paper_mb": pe[1] if pe else None})
    return rows
