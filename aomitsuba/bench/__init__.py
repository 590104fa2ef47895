"""``aomitsuba bench``: every headline figure in one run -> ``bench.json`` and ``bench.md``.

Each figure is measured in this run, and each ratio is taken against a peer measured in the
same run (interleaved where both are timed repeatedly), because the machine may be shared:

- bake rays/s (``vertex_ao`` end to end) against embreex tracing the same rays
  (:func:`aomitsuba.bake.benchmark.bench_rays`);
- GT noise against spp: mean abs error against a high-spp reference with its own seeds
  (:func:`aomitsuba.bake.benchmark.bench_noise`);
- adaptive sampling against fixed spp on the same frames: rays at equal mean abs error
  (:func:`aomitsuba.bake.benchmark.bench_adaptive`; the full study is ``scripts/bench_adaptive.py``);
- fit time of ``ClusteredAO(5, 5)`` (the paper's model) and of ``ProxyAO`` (``aomitsuba fit``'s
  default, the most accurate on unseen motion; its evaluation frames/s and size too, each
  against the paper's model in the same run): on the dataset given (e.g. the 4130-frame training bake),
  else on a small bake made here (frames spread over the synthetic library, low spp; the frame
  count is reported, nothing is replicated to look bigger);
- evaluation frames/s, Dr.Jit and numpy on the same frames, and one GT bake frame at the GT spp
  against one model evaluation frame;
- model bytes per vertex (float32 state and the 8-bit ``.aoz`` file);
- Dask: a 2-worker ``LocalCluster`` bake against a single process
  (:func:`aomitsuba.bake.distributed.distributed_throughput`);
- the cuda variant's bake rays/s when a CUDA device is present (skipped with a note otherwise);
- peak memory (``getrusage`` maximum resident set size; no tracemalloc, which would slow the
  timed code) and the machine (CPU, cores, load average before and after, versions).

:func:`run_bench` (here) runs the sections in that order; the run's sizes are :mod:`.plan`'s,
the bench's own measurements :mod:`.measurements`', and ``bench.md`` is written by :mod:`.report`.
"""


from __future__ import annotations

import importlib.util
import json
import os
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from rich.console import Console

from ..bake import ao
from ..bake.benchmark import LIBRARY_FRAMES, bench_adaptive, bench_noise, bench_rays, equivalent_fixed
from ..character import load_character
from ..errors import AomitsubaError
from ..export.aoz import aoz_bytes, write_atomic
from ..model import ClusteredAO, ProxyAO
from ..model.data import skin_inputs_of
from ..model.io import model_bytes
from ..model.spheres import ProxyRig
from ..motion.features import pose_features
from ..motion.synth import synthesize
from .measurements import bench_cuda, fit_data, machine_info, peak_rss_mib, time_eval
from .plan import FULL, GT_SAMPLER, QUICK
from .report import markdown


def run_bench(out, character: str = "makehuman", dataset=None, quick: bool = False,
              command: str = "aomitsuba bench", console: Console | None = None) -> dict:
    """Measure everything (sizes: :data:`QUICK` or :data:`FULL`), write ``out/bench.json`` and
    ``out/bench.md`` atomically, return the report dict."""
    from ..bake.distributed import distributed_throughput  # loads dask

    console = console or Console(stderr=True)
    plan = QUICK if quick else FULL
    if importlib.util.find_spec("embreex") is None:  # the peer tracer
        raise AomitsubaError("aomitsuba bench needs embreex, the peer tracer "
                             "(pip install 'aomitsuba[dev]')")
    if dataset is not None and not Path(dataset).exists():
        raise AomitsubaError(f"{dataset}: no such dataset")
    out = Path(out)
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    variant = ao.resolve_variant()
    if variant.startswith("cuda"):  # CPU figures first; cuda has its own section
        variant = ao.resolve_variant("llvm_ad_rgb")
    seconds, memory = {}, {}

    def section(name: str, text: str):
        console.rule(f"[bold]{text}[/]  ({time.perf_counter() - t_start:.0f} s)")
        return name, time.perf_counter()

    def done(tag) -> None:
        name, t = tag
        seconds[name] = round(time.perf_counter() - t, 2)
        memory[name] = peak_rss_mib()

    tag = section("setup", "character and motion")
    char = load_character(character)
    motion = synthesize(LIBRARY_FRAMES, seed=0)
    # frames spread over the library (its classes come in blocks)
    spread = lambda k: np.linspace(0, LIBRARY_FRAMES - 1, k + 2)[1:-1].round().astype(int)  # noqa: E731
    console.print(f"{char.name}: {char.n_vertices:,} vertices, {len(char.faces):,} triangles; "
                  f"{'quick' if quick else 'full'} run, variant {variant}")
    done(tag)

    tag = section("rays", f"bake rays/s vs embreex ({plan.gt_spp} spp)")
    rays = bench_rays(char, motion, spread(plan.ray_frames), plan.gt_spp, plan.ray_repeats)
    console.print(f"bake {rays['bake_rays_per_s'] / 1e6:.1f} M rays/s, embreex "
                  f"{rays['embreex_rays_per_s'] / 1e6:.1f} M rays/s: {rays['ratio_bake_vs_embreex']:.2f}x")
    done(tag)

    tag = section("noise", f"GT noise against spp (reference {plan.noise_ref_spp} spp)")
    noise = bench_noise(char, motion, spread(plan.noise_frames), plan.noise_vertices, plan.noise_spps,
                        plan.noise_ref_spp, plan.noise_seeds, samplers=plan.noise_samplers,
                        replicate_study=())
    gt_mae = {s: {str(r["spp"]): r["mean_abs_error"] for r in sorted(noise["rows"], key=lambda r: r["spp"])
                  if r["sampler"] == s} for s in plan.noise_samplers}
    console.print(f"{GT_SAMPLER}: " + ", ".join(f"{k} spp {v:.5f}" for k, v in gt_mae[GT_SAMPLER].items()))
    done(tag)

    tag = section("adaptive", "adaptive sampling against fixed spp")
    adaptive = bench_adaptive(char, {"synthetic": (motion, spread(plan.adaptive_frames))}, plan.noise_vertices,
                              plan.adaptive_spps, plan.adaptive_targets, plan.noise_ref_spp,
                              *plan.adaptive_spp_range)["sets"]["synthetic"]
    for row in adaptive["rows"]:
        if row["kind"] == "adaptive":
            row["fixed_rays_at_equal_mae"] = equivalent_fixed(adaptive["rows"], "mean_abs_error", row["mean_abs_error"])
            eq = row["fixed_rays_at_equal_mae"]
            console.print(f"adaptive E={row['target_error']}: {row['rays_per_frame'] / 1e6:.1f} M rays/frame; "
                          "fixed for its mean abs error: " + ("out of range" if eq is None else f"{eq / 1e6:.1f} M"))
    done(tag)

    tag = section("fit", "fit ClusteredAO(5, 5) (the paper's) and ProxyAO (the default)")
    with tempfile.TemporaryDirectory(prefix="aomitsuba-bench-") as work:
        x, a, seq, data = fit_data(char, motion, dataset, plan, Path(work))
        skin = skin_inputs_of(dataset or Path(work) / "fit")[0]
    t, c = time.perf_counter(), time.process_time()
    model = ClusteredAO(n_clusters=5, n_dims=5).fit(x, a, groups=seq)
    fit_s, fit_cpu = time.perf_counter() - t, time.process_time() - c
    console.print(f"{data['frames']} frames x {a.shape[1]:,} vertices ({data['source']}): {fit_s:.2f} s")
    t, c = time.perf_counter(), time.process_time()
    proxy = ProxyAO(ProxyRig.of(char)).fit(skin, a, groups=seq)
    proxy_fit_s, proxy_fit_cpu = time.perf_counter() - t, time.process_time() - c
    console.print(f"ProxyAO ({proxy.summary()}): {proxy_fit_s:.2f} s")
    del a
    done(tag)

    tag = section("eval", "model evaluation: Dr.Jit vs numpy")
    if dataset is not None:
        feats = x[np.linspace(0, len(x) - 1, min(plan.eval_frames, len(x))).round().astype(int)]
    else:  # poses of the library the model has not necessarily seen, as the bake computes them
        idx = np.linspace(0, LIBRARY_FRAMES - 1, plan.eval_frames).round().astype(int)
        feats = pose_features(motion.subset(idx))
    ev = time_eval(model, np.ascontiguousarray(feats, np.float32), plan.eval_repeats)
    fps, fps_np = ev["frames_per_s"]["drjit"], ev["frames_per_s"]["numpy"]
    gt_frame_s = rays["bake_seconds_per_frame_ao_only"]
    console.print(f"Dr.Jit {fps:,.0f} frames/s, numpy {fps_np:,.0f} frames/s; one GT frame "
                  f"({plan.gt_spp} spp) = {gt_frame_s * fps:,.0f} model frames")
    mb = model_bytes(model)
    u8 = len(aoz_bytes(model, "u8"))
    rows = np.linspace(0, len(skin) - 1, min(plan.eval_frames, len(skin))).round().astype(int)
    pev = time_eval(proxy, np.ascontiguousarray(skin[rows], np.float32), plan.eval_repeats)
    console.print(f"ProxyAO: Dr.Jit {pev['frames_per_s']['drjit']:,.0f} frames/s, numpy "
                  f"{pev['frames_per_s']['numpy']:,.0f} frames/s")
    default = {"model": f"ProxyAO ({proxy.summary()})", "why": "aomitsuba fit's default: the most accurate "
               "model on motion it never saw (reports/accuracy_cmu.md)", "fit_seconds": proxy_fit_s,
               "fit_cpu_seconds": proxy_fit_cpu, "eval": pev,
               "eval_frames_per_s": pev["frames_per_s"]["drjit"], "model_bytes": model_bytes(proxy),
               "aoz_u8_bytes": len(aoz_bytes(proxy, "u8")),
               "fit_vs_clustered": proxy_fit_s / fit_s,
               "eval_vs_clustered": pev["frames_per_s"]["drjit"] / fps}
    done(tag)

    tag = section("dask", f"Dask: {plan.dask_workers}-worker LocalCluster vs one process")
    dask = distributed_throughput(char.name, frames=plan.dask_frames, spp=plan.dask_spp,
                                  workers=plan.dask_workers, chunk_frames=plan.dask_chunk_frames)
    console.print(f"speedup {dask['speedup']:.2f}x, identical datasets: {dask['identical']}")
    done(tag)

    tag = section("cuda", "cuda variant")
    cuda = bench_cuda(char, motion, spread(plan.ray_frames), plan)
    console.print(cuda.get("skipped") or f"cuda bake {cuda['bake_rays_per_s'] / 1e6:.1f} M rays/s")
    done(tag)

    V = char.n_vertices
    report = {
        "command": command, "quick": quick, "plan": asdict(plan),
        "generated_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "character": {"name": char.name, "vertices": V, "faces": int(len(char.faces)),
                      "hash": char.content_hash},
        "bake_rays_per_s": rays["bake_rays_per_s"], "embreex_rays_per_s": rays["embreex_rays_per_s"],
        "bake_vs_embreex": rays["ratio_bake_vs_embreex"], "rays": rays,
        "gt_mae_by_spp": gt_mae,
        "gt_noise": {k: noise[k] for k in ("frames", "vertices", "reference_spp", "reference_mean_std_error",
                                           "reference_rms_std_error", "seeds", "rows")},
        "adaptive": adaptive,
        "fit_seconds": fit_s, "fit_cpu_seconds": fit_cpu,
        "fit": {"model": "ClusteredAO(n_clusters=5, n_dims=5)", "frames": data["frames"], "vertices": V,
                "data": data["source"], "data_spp": data["spp"], "data_bake_seconds": data["bake_seconds"],
                "groups": int(len(np.unique(seq)))},
        "default_model": default,
        "eval_frames_per_s": fps, "eval_frames_per_s_numpy": fps_np, "eval_drjit_vs_numpy": fps / fps_np,
        "eval": ev,
        "gt_frame_seconds": gt_frame_s, "gt_frame_spp": plan.gt_spp,
        "eval_vs_gt_frame": gt_frame_s * fps, "eval_vs_gt_frame_numpy": gt_frame_s * fps_np,
        "model_bytes": mb, "model_bytes_per_vertex": mb / V,
        "aoz_u8_bytes": u8, "aoz_u8_bytes_per_vertex": u8 / V,
        "dask": dask, "dask_speedup": dask["speedup"],
        "cuda": cuda,
        "peak_rss_mib": peak_rss_mib(),
        "peak_rss_mib_after": memory, "section_seconds": seconds,
        "seconds": round(time.perf_counter() - t_start, 1),
        "machine": {**machine_info(), "variant": variant,
                    "load_before": [round(v, 2) for v in load_before],
                    "load_after": [round(v, 2) for v in os.getloadavg()]},
    }
    write_atomic(out / "bench.json", json.dumps(report, indent=1, allow_nan=False).encode())
    write_atomic(out / "bench.md", markdown(report).encode())
    console.print(f"wrote {out / 'bench.json'} and {out / 'bench.md'} ({report['seconds']:.0f} s)")
    return report
