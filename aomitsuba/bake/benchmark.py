"""Measurements of the ground-truth bake, shared by ``aomitsuba bench`` and the research benchmarks
(``experiments/bench_bake.py``, ``scripts/bench_adaptive.py``).

Each function measures one thing on a character and a motion and returns a JSON-ready dict:

- :func:`bench_rays`: rays/s of the bake (``vertex_ao`` end to end), of Mitsuba ``ray_test``
  alone and of embreex on the SAME rays (``ao.ray_batch``), interleaved, median of the repeats;
  wall clock and process CPU time.
- :func:`bench_noise`: GT noise against spp (mean abs / RMS error against a high-spp
  reference with its own seed stream) per sampler, and the cost of the replicates.

embreex is a development dependency (``pip install aomitsuba[dev]``).
"""

from __future__ import annotations

import math
import platform
import statistics
import time

import numpy as np

from ..motion.retarget import skin
from . import adaptive as ad
from . import ao
from .sampling import DEFAULT_SAMPLER

LIBRARY_FRAMES = 4130  # frames of the default synthetic library (the paper's training set size)


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo)."""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def bench_rays(character, motion, frames, spp, repeats):
    """Rays/s of the bake, of Mitsuba ``ray_test`` and of embreex on the same rays of ``frames``
    (library frame numbers of ``motion``) at ``spp``, current Mitsuba variant."""
    import drjit as dr
    import embreex.mesh_construction as emc  # optional (the dev extra)
    import embreex.rtcore_scene as ers
    import mitsuba as mi

    eps = ao.mesh_epsilon(character.vertices)
    verts, normals = skin(character, motion, frames=frames)
    vs = ao.VertexScene(character.faces, character.n_vertices)
    t_bake, t_trace, t_embree, agree = [], [], [], []
    c_bake, c_trace, c_embree = [], [], []  # process CPU seconds (all threads)
    n_rays = character.n_vertices * spp
    for f, key in enumerate(frames):
        o, d = ao.ray_batch(verts[f], normals[f], spp, seed=0, frame_key=int(key), epsilon=eps)
        es = ers.EmbreeScene()
        emc.TriangleMesh(es, np.ascontiguousarray(verts[f], np.float32),
                         np.ascontiguousarray(character.faces, np.int32))
        vs.set_vertices(verts[f])
        mo = mi.Point3f(*(mi.Float(c) for c in o.T))
        md = mi.Vector3f(*(mi.Float(c) for c in d.T))
        dr.eval(mo, md)
        ao.vertex_ao(verts[f], normals[f], character.faces, spp, frame_key=int(key), epsilon=eps,
                     scene=vs)  # warm-up: compile (cached afterwards)
        for _ in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            ao.vertex_ao(verts[f], normals[f], character.faces, spp, frame_key=int(key),
                         epsilon=eps, scene=vs)
            t_bake.append(time.perf_counter() - t)
            c_bake.append(time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            vis_mi = ~vs.scene.ray_test(mi.Ray3f(mo, md))
            vis_mi = vis_mi.numpy()
            t_trace.append(time.perf_counter() - t)
            c_trace.append(time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            occ = es.run(o, d, query="OCCLUDED")
            t_embree.append(time.perf_counter() - t)
            c_embree.append(time.process_time() - c)
        agree.append(float(np.mean((occ == -1) == vis_mi)))
        del o, d, mo, md
    med = statistics.median
    out = {"frames": [int(k) for k in frames], "spp": spp, "rays_per_frame": n_rays,
           "repeats_per_frame": repeats, "mitsuba_threads": int(dr.thread_count()),
           "embreex_threads": 1, "variant": mi.variant(),
           "bake_rays_per_s": n_rays / med(t_bake), "trace_only_rays_per_s": n_rays / med(t_trace),
           "embreex_rays_per_s": n_rays / med(t_embree),
           "bake_seconds_per_frame_ao_only": med(t_bake),
           "bake_rays_per_cpu_s": n_rays / med(c_bake), "trace_only_rays_per_cpu_s": n_rays / med(c_trace),
           "embreex_rays_per_cpu_s": n_rays / med(c_embree),
           "occlusion_agreement_mitsuba_vs_embreex": min(agree)}
    out["ratio_bake_vs_embreex"] = out["bake_rays_per_s"] / out["embreex_rays_per_s"]
    out["ratio_trace_vs_embreex"] = out["trace_only_rays_per_s"] / out["embreex_rays_per_s"]
    out["ratio_per_cpu_s_bake_vs_embreex"] = out["bake_rays_per_cpu_s"] / out["embreex_rays_per_cpu_s"]
    return out


def bench_noise(character, motion, frames, n_vertices, spps, ref_spp, seeds,
                samplers=("independent", "sobol"), replicate_study=(2, 8, 16)):
    """Mean abs / RMS error against a ``ref_spp`` reference on ``n_vertices`` random vertices
    of ``frames``, for each sampler x spp (K = 4 replicates) and, when ``"sobol"`` is among the
    samplers, at 1024 spp for each K in ``replicate_study``."""
    eps = ao.mesh_epsilon(character.vertices)
    verts, normals = skin(character, motion, frames=frames)
    rng = np.random.default_rng(0)
    sel = np.sort(rng.choice(character.n_vertices, min(n_vertices, character.n_vertices), replace=False))
    vs = ao.VertexScene(character.faces, character.n_vertices)
    rows = {(s, n, 4): {"abs": [], "sq": [], "se": [], "se2": [], "f16_abs": []}
            for s in samplers for n in spps}
    # the cost of the replicates behind the standard error: K nets of 1024/K points
    if "sobol" in samplers:
        rows.update({("sobol", 1024, k): {"abs": [], "sq": [], "se": [], "se2": [], "f16_abs": []}
                     for k in replicate_study})
    ref_se, refs = [], []
    for f, key in enumerate(frames):
        vs.set_vertices(verts[f])
        p, n = verts[f][sel], normals[f][sel]
        # The reference: its own seed stream (seed 1000), never one of the tested seeds.
        ref, rse = ao.point_ao(vs.scene, p, n, ref_spp, seed=1000, frame_key=int(key), epsilon=eps)
        ref_se.append(rse)
        refs.append(ref)
        for (sampler, spp, k), acc in rows.items():
            for seed in seeds:
                a, se = ao.point_ao(vs.scene, p, n, spp, seed=seed, frame_key=int(key),
                                    sampler=sampler, replicates=k, epsilon=eps)
                err = a.astype(np.float64) - ref
                acc["abs"].append(np.abs(err))
                acc["sq"].append(err ** 2)
                acc["se"].append(se)
                acc["se2"].append(se.astype(np.float64) ** 2)
                acc["f16_abs"].append(np.abs(a.astype(np.float16).astype(np.float64) - ref))
    table = []
    for (sampler, spp, k), acc in rows.items():
        table.append({"sampler": sampler, "spp": spp, "replicates": k,
                      "mean_abs_error": float(np.mean(acc["abs"])),
                      "rms_error": float(np.sqrt(np.mean(acc["sq"]))),
                      "mean_reported_std_error": float(np.mean(acc["se"])),
                      "rms_reported_std_error": float(np.sqrt(np.mean(acc["se2"]))),
                      "mean_abs_error_float16": float(np.mean(acc["f16_abs"]))})
    ref_se = np.concatenate(ref_se)
    ref_ms = float(np.mean(ref_se.astype(np.float64) ** 2))
    e1024 = next(r for r in table if r["sampler"] == "sobol" and r["spp"] == 1024
                 and r["replicates"] == 4)["rms_error"] \
        if 1024 in spps and "sobol" in samplers else float("nan")
    inflation = 100 * (e1024 / math.sqrt(max(e1024 ** 2 - ref_ms, 1e-30)) - 1)
    # float16 rounding on its own, over the reference AO values
    ref_all = np.concatenate(refs).astype(np.float32)
    q = ref_all.astype(np.float16).astype(np.float64) - ref_all
    return {"frames": [int(k) for k in frames], "vertices": int(len(sel)), "reference_spp": ref_spp,
            "reference_mean_std_error": float(ref_se.mean()),
            "reference_rms_std_error": float(np.sqrt(np.mean(ref_se.astype(np.float64) ** 2))),
            "reference_inflation_1024_pct": inflation, "seeds": list(seeds), "rows": table,
            "float16_rounding": {"max_abs": float(np.abs(q).max()), "rms": float(np.sqrt(np.mean(q ** 2)))}}


BANDS = (("open (AO >= 0.9)", 0.9, 1.01), ("mid (0.5 <= AO < 0.9)", 0.5, 0.9), ("deep (AO < 0.5)", -0.01, 0.5))


def _error_stats(err: np.ndarray, se: np.ndarray, ref: np.ndarray) -> dict:
    """Error summary of [N] estimate - reference ``err``, reported std errors ``se``, by band."""
    a = np.abs(err)
    bands = []
    for name, lo, hi in BANDS:
        m = (ref >= lo) & (ref < hi)
        e = err[m]
        n = int(m.sum())
        bands.append({"band": name, "vertices": n, "mean_signed_error": float(e.mean()) if n else None,
                      "standard_error_of_mean": float(e.std(ddof=1) / math.sqrt(n)) if n > 1 else None,
                      "rms_error": float(np.sqrt(np.mean(e ** 2))) if n else None,
                      "rms_reported_std_error": float(np.sqrt(np.mean(se[m].astype(np.float64) ** 2))) if n else None})
    return {"mean_abs_error": float(a.mean()), "p95_abs_error": float(np.quantile(a, 0.95)),
            "p99_abs_error": float(np.quantile(a, 0.99)), "rms_error": float(np.sqrt(np.mean(err ** 2))),
            "rms_reported_std_error": float(np.sqrt(np.mean(se.astype(np.float64) ** 2))), "bands": bands}


def bench_adaptive(character, sets: dict, n_vertices: int, fixed_spps, targets, ref_spp: int = 16384,
                   min_spp: int = 64, max_spp: int = 8192) -> dict:
    """Fixed-spp against adaptive bakes (``bake.adaptive``) of the same frames, in one run.

    ``sets``: name -> (motion, frame numbers). Per frame: the whole mesh is baked at each fixed
    spp and each adaptive target (rays counted, wall time; each configuration compiled on the
    set's first frame before anything is timed), and compared on ``n_vertices`` random vertices
    against a ``ref_spp`` reference with its own seed stream (seed 1000). Also, per set, the
    bound no per-vertex allocation can beat: the mean standard error of the fixed bake at
    ``bound_spp`` (1024 if among ``fixed_spps``, else their median) if its rays were split
    between vertices optimally (n_v ~ sigma_v^(1/(1+r)), sigma_v from the
    fixed bake's own per-vertex standard error, r the sampler's rate), as rays for equal error.
    """
    import drjit as dr

    eps = ao.mesh_epsilon(character.vertices)
    V = character.n_vertices
    rng = np.random.default_rng(0)
    sel = np.sort(rng.choice(V, min(n_vertices, V), replace=False))
    vs = ao.VertexScene(character.faces, V)
    avg = ad.ring_average(character.faces, V)
    configs = [("fixed", s) for s in fixed_spps] + [("adaptive", e) for e in targets]
    rate = ad.RATE[DEFAULT_SAMPLER]
    bound_spp = 1024 if 1024 in fixed_spps else sorted(fixed_spps)[len(fixed_spps) // 2]

    def run(kind, x, v, n, key):
        if kind == "fixed":
            a, se = ao.vertex_ao(v, n, character.faces, int(x), frame_key=key, epsilon=eps, scene=vs)
            return a, se, np.full(V, int(x)), V * int(x)
        return ad.adaptive_vertex_ao(v, n, character.faces, ad.Adaptive(float(x), min_spp, max_spp),
                                     frame_key=key, epsilon=eps, scene=vs, average=avg)

    out = {"vertices_compared": int(len(sel)), "reference_spp": ref_spp, "bound_spp": bound_spp, "min_spp": min_spp,
           "max_spp": max_spp, "rate": rate, "threads": int(dr.thread_count()), "sets": {}}
    for name, (motion, frames) in sets.items():
        verts, normals = skin(character, motion, frames=frames)
        acc = {c: {"err": [], "se": [], "ref": [], "rays": [], "t": [], "spp": [], "over": []} for c in configs}
        bound = []
        for f, key in enumerate(frames):
            key = int(key)
            vs.set_vertices(verts[f])
            ref, _ = ao.point_ao(vs.scene, verts[f][sel], normals[f][sel], ref_spp, seed=1000,
                                 frame_key=key, epsilon=eps)
            if f == 0:
                for kind, x in configs:   # compile every configuration's kernels first
                    run(kind, x, verts[f], normals[f], key)
            for kind, x in configs:
                t = time.perf_counter()
                a, se, spp, rays = run(kind, x, verts[f], normals[f], key)
                dt = time.perf_counter() - t
                r = acc[(kind, x)]
                r["err"].append(a[sel].astype(np.float64) - ref)
                r["se"].append(se[sel])
                r["ref"].append(ref)
                r["rays"].append(rays)
                r["t"].append(dt)
                r["spp"].append(spp)
                if kind == "adaptive":
                    r["over"].append(float(np.mean(se > x)))
                if (kind, x) == ("fixed", bound_spp):
                    sig = np.maximum(se.astype(np.float64), 1e-6)   # per-vertex sigma at bound_spp
                    w = sig ** (1 / (1 + rate))
                    share = w / w.mean()                           # optimal n_v / bound_spp
                    bound.append((float(np.mean(sig * share ** -rate)), float(sig.mean())))
        rows = []
        for (kind, x), r in acc.items():
            spp = np.concatenate(r["spp"])
            row = {"kind": kind, "spp" if kind == "fixed" else "target_error": x,
                   "rays_per_frame": float(np.mean(r["rays"])), "seconds_per_frame": statistics.median(r["t"]),
                   "mean_spp": float(spp.mean()),
                   **_error_stats(np.concatenate(r["err"]), np.concatenate(r["se"]), np.concatenate(r["ref"]))}
            if kind == "adaptive":
                levels, counts = np.unique(spp, return_counts=True)
                row["share_by_spp"] = {str(int(k)): round(float(c) / spp.size, 4) for k, c in zip(levels, counts)}
                row["share_std_error_above_target"] = float(np.mean(r["over"]))
            rows.append(row)
        opt, uni = np.mean([b[0] for b in bound]), np.mean([b[1] for b in bound])
        out["sets"][name] = {"source": motion.source, "frames": [int(k) for k in frames], "rows": rows,
                             "optimal_allocation_bound": {
                                 "mean_std_error_fixed": float(uni), "mean_std_error_optimal": float(opt),
                                 "rays_for_equal_error": float((opt / uni) ** (1 / rate))}}
    return out


def equivalent_fixed(rows: list, metric: str, value: float) -> float | None:
    """Rays per frame a fixed-spp bake needs for ``metric`` = ``value``, interpolated log-log
    between the fixed rows (None outside their range)."""
    fx = sorted((r for r in rows if r["kind"] == "fixed"), key=lambda r: r["rays_per_frame"])
    x = np.log([r["rays_per_frame"] for r in fx])
    y = np.log([r[metric] for r in fx])
    v = math.log(value)
    if not (y.min() <= v <= y.max()):
        return None
    return float(np.exp(np.interp(v, y[::-1], x[::-1])))
